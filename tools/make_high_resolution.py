"""Build a high-resolution copy of one split of a data YAML: its videos of one camera played side by side.

The split's labelled videos are grouped by frame size (one camera each) and sorted by name; each run
of COLS x ROWS of them becomes one mosaic video, every tile a source video at its own pixel size, so
that every drone keeps its size while the frame grows (at the default 1920x1080 target, Svanström's
640x512 visible videos tile 3x2 into 1920x1024 and its 320x256 thermal videos 6x4 into 1920x1024).
A mosaic lasts as long as its shortest video; the last group of a camera is completed with that
camera's first videos. Written losslessly (FFV1 in Matroska): lossy re-encoding changes AP.

Usage: python tools/make_high_resolution.py --data configs/svanstrom-3way.yaml --split test --out DIR
           [--size 1920x1080]

Writes `DIR/NAME.mkv` with its Dogfight label file, `DIR/data.yaml` (root `.`, that split only; score
it with `transvisdrone val --data DIR/data.yaml --split test`) and `DIR/mosaics.json` (which video
lies where in each mosaic).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from make_camera_shift import ensure_writable, run_build, write_split_yaml

from transvisdrone.data.cache import is_grey
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.formats.dogfight import DOGFIGHT_LABEL_SUFFIX, write_dogfight
from transvisdrone.data.sources import load_split
from transvisdrone.data.video import Video
from transvisdrone.errors import ConfigError, DataError


def grid_for(frame_size: tuple[int, int], target: tuple[int, int]) -> tuple[int, int]:
    """(cols, rows) of `frame_size` (height, width) tiles that fit in `target` (width, height), at least 1x1."""
    (h, w), (target_w, target_h) = frame_size, target
    return max(1, target_w // w), max(1, target_h // h)


def groups(videos: Sequence[Video], tiles: int) -> list[list[Video]]:
    """Consecutive runs of `tiles` videos (sorted by name); the last run is completed from the first videos."""
    ordered = sorted(videos, key=lambda v: v.name)
    runs = [ordered[i:i + tiles] for i in range(0, len(ordered), tiles)]
    if runs and len(runs[-1]) < tiles:
        runs[-1] += [ordered[i % len(ordered)] for i in range(tiles - len(runs[-1]))]
    return runs


def mosaic_boxes(tiles: Sequence[Video], grid: tuple[int, int], num_frames: int) -> dict[int, np.ndarray]:
    """Array[n, 4] xyxy boxes by mosaic frame: every tile's boxes, clipped to the tile, moved by its offset."""
    cols, _ = grid
    boxes: dict[int, list[np.ndarray]] = defaultdict(list)
    for index, video in enumerate(tiles):
        h, w = video.frame_size
        offset = np.array([index % cols * w, index // cols * h] * 2, np.float32)
        for frame, frame_boxes in video.labels.boxes.items():
            if frame < num_frames and len(frame_boxes):
                inside = np.clip(np.asarray(frame_boxes, np.float32).reshape(-1, 4), 0, [w, h, w, h])
                boxes[frame].append(inside + offset)
    return {frame: np.concatenate(parts) for frame, parts in boxes.items()}


def write_mosaic(tiles: Sequence[Video], grid: tuple[int, int], path: Path) -> int:
    """Write the tiles' frames side by side to `path` (FFV1, lossless; replaced only once complete).
    Returns the number of frames, that of the shortest tile."""
    (h, w), (cols, rows) = tiles[0].frame_size, grid
    num_frames = min(v.num_frames for v in tiles)
    grey = all(is_grey(v.frame(0)) for v in tiles)
    part = path.with_name(f"{path.stem}.part.mkv")
    writer = cv2.VideoWriter(str(part), cv2.VideoWriter_fourcc(*"FFV1"), tiles[0].fps, (cols * w, rows * h),
                             [cv2.VIDEOWRITER_PROP_IS_COLOR, int(not grey)])
    if not writer.isOpened():
        raise DataError(f"{part}: OpenCV cannot write FFV1 video here (no encoder in this build, or no access)")
    canvas = np.zeros((rows * h, cols * w, 3), np.uint8)
    try:
        for index in range(num_frames):
            for tile, video in enumerate(tiles):
                frame = video.frame(index)
                canvas[tile // cols * h:(tile // cols + 1) * h, tile % cols * w:(tile % cols + 1) * w] = \
                    frame if frame.ndim == 3 else frame[..., None]
            writer.write(canvas[..., 0] if grey else canvas)
    finally:
        writer.release()
    os.replace(part, path)
    return num_frames


def build(data: Path, split: str, out: Path, size: tuple[int, int] = (1920, 1080)) -> Path:
    """Write the high-resolution copy of `split` of data YAML `data` into `out`; returns `out/data.yaml`.

    Raises:
        ConfigError: Missing or bad data YAML, a split with no whole labelled video, an unwritable folder.
        DataError: A bad source video or label file, or a video that cannot be written.
    """
    spec = load_dataset_spec(data)
    if spec.format != "dogfight":
        raise ConfigError(f"{data}: format {spec.format!r}; high-resolution copies are built from dogfight YAMLs")
    entries = spec.splits.get(split) or []
    if not entries or any(e.unlabelled or e.span != (0.0, 1.0) or e.label_suffix != DOGFIGHT_LABEL_SUFFIX
                          for e in entries):
        raise ConfigError(f"{data}: split {split!r} must list whole labelled videos (no span, unlabelled or "
                          f"other label suffix) to build a high-resolution copy")
    ensure_writable(out)
    by_camera: dict[tuple[int, int], list[Video]] = defaultdict(list)
    for video in load_split(spec, split):
        by_camera[video.frame_size].append(video)
    record, names = {}, []
    for frame_size, videos in sorted(by_camera.items()):
        grid = grid_for(frame_size, size)
        for number, tiles in enumerate(groups(videos, grid[0] * grid[1])):
            name = mosaic_name(frame_size, grid, number)
            frames = write_mosaic(tiles, grid, out / f"{name}.mkv")
            write_dogfight(out / f"{name}{DOGFIGHT_LABEL_SUFFIX}", mosaic_boxes(tiles, grid, frames))
            record[name] = {"grid": list(grid), "tile_size": list(frame_size[::-1]), "frames": frames,
                            "tiles": [v.name for v in tiles]}
            names.append(f"{name}.mkv")
            print(f"{name}: {grid[0]}x{grid[1]} tiles of {frame_size[1]}x{frame_size[0]}, {frames} frames", flush=True)
    summary = {"source": str(Path(data).resolve()), "split": split, "target_size": list(size), "codec": "FFV1",
               "mosaics": record}
    (out / "mosaics.json").write_text(json.dumps(summary, indent=1) + "\n")
    header = f"Generated by tools/make_high_resolution.py --data {data} --split {split} --size {size[0]}x{size[1]}"
    return write_split_yaml(out, header, spec.names, split, names)


def mosaic_name(frame_size: tuple[int, int], grid: tuple[int, int], number: int) -> str:
    """`mosaic-WxH-CxR-NNN`: the mosaic's size and its grid of (H, W) source frames, so that two cameras whose
    mosaics have one size (Svanström's thermal 6x4 and visible 3x2, both 1920x1024) get names of their own."""
    return f"mosaic-{grid[0] * frame_size[1]}x{grid[1] * frame_size[0]}-{grid[0]}x{grid[1]}-{number:03d}"


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if min(width, height) < 32:
        raise argparse.ArgumentTypeError(f"a target of at least 32x32 pixels, got {text!r}")
    return width, height


def main(argv: list[str] | None = None) -> int:
    """Run the tool; returns the exit code (0 done, 2 bad input, printed as one line)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="source data YAML (format dogfight)")
    parser.add_argument("--split", required=True, help="split to copy: train, val or test")
    parser.add_argument("--out", type=Path, required=True, help="output folder (gets data.yaml)")
    parser.add_argument("--size", type=_size, default=(1920, 1080), help="target frame size (default 1920x1080)")
    args = parser.parse_args(argv)
    return run_build("make_high_resolution", lambda: build(args.data, args.split, args.out, args.size))


if __name__ == "__main__":
    sys.exit(main())
