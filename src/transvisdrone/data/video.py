"""The video abstraction the clip pipeline works on: frames by index plus their labels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .labels import Labels
from .readers import FrameReader


@dataclass
class Video:
    """One video (file, frame folder, AOT flight or MOT sequence) with its labels.

    Attributes:
        name: Id unique within a dataset (e.g. `ir/IR_DRONE_001`, an AOT flight id).
        reader: Random access to the frames.
        labels: Boxes by frame, validated against the reader.
        span: (start, stop) fractions of the video whose frames are frames of interest (a split may
            use part of a video, e.g. FL-Drones' halves); earlier frames still serve as context.
    """

    name: str
    reader: FrameReader
    labels: Labels
    span: tuple[float, float] = (0.0, 1.0)

    @property
    def num_frames(self) -> int:
        return self.reader.num_frames

    @property
    def frame_size(self) -> tuple[int, int]:
        """(height, width) in pixels."""
        return self.reader.frame_size

    @property
    def fps(self) -> float:
        return self.reader.fps

    def frame(self, index: int) -> np.ndarray:
        """Frame `index` (0-based) as Array[H, W, 3] uint8 BGR."""
        return self.reader.frame(index)

    def boxes(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """(Array[n, 4] float32 xyxy original pixels, Array[n] int64 classes) of frame `index`."""
        return self.labels.get(index)

    def is_labelled(self, index: int) -> bool:
        """Whether the boxes of frame `index` are known (possibly none)."""
        return self.labels.is_labelled(index)

    def frames_of_interest(self) -> range:
        """The frame indices of this video's split (all frames unless `span` says otherwise)."""
        n = self.num_frames
        return range(int(round(self.span[0] * n)), int(round(self.span[1] * n)))
