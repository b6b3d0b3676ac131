"""The settings of a synthetic dataset (`synthetic` renders it): light to import, so that the command
line lists the difficulties without loading the renderer."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

DIFFICULTIES = ("easy", "normal", "temporal")


@dataclass
class SynthConfig:
    """Settings of a synthetic dataset.

    Attributes:
        videos: Number of videos.
        frames: Frames per video.
        size: Frame (width, height), px.
        seed: Base seed.
        difficulty: One of `DIFFICULTIES`.
        fps: Frame rate written to the files.
    """

    videos: int = 6
    frames: int = 60
    size: tuple[int, int] = (320, 256)
    seed: int = 0
    difficulty: str = "normal"
    fps: float = 30.0

    def __post_init__(self) -> None:
        if self.difficulty not in DIFFICULTIES:
            raise ConfigError(f"difficulty must be one of {', '.join(DIFFICULTIES)}, got {self.difficulty!r}")
        if self.videos < 1 or self.frames < 1 or min(self.size) < 32:
            raise ConfigError(
                f"need videos >= 1, frames >= 1 and both sides >= 32 px; got {self.videos}, "
                f"{self.frames}, {self.size}"
            )
