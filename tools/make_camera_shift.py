"""Build a camera-shift copy of one split of a data YAML: the same videos as another camera would show them.

Every frame is upscaled 2x (bilinear, so drones double in size), its tone changed per video (flipped
polarity for some grey, i.e. thermal, videos; gamma, contrast and brightness), given mild sensor noise
and a burnt-in sensor overlay (changing telemetry text in the corners, an open crosshair at the
centre), and the video is written lossy (OpenCV `mp4v`, about 0.1 bit per pixel). Boxes are scaled with
the frames and clipped to them. All is drawn from `--seed` and the video's name: a rebuild gives the
same labels and settings. The overlay is drawn where a sensor draws it, whatever lies beneath. The
per-frame transform is `transvisdrone.data.camera_shift`; this script reads and writes the videos.

Usage: python tools/make_camera_shift.py --data configs/svanstrom-3way.yaml --split test --out DIR
           [--seed 0] [--limit N]

Writes `DIR/NAME.mp4` with its Dogfight label files under each video's relative name, `DIR/data.yaml`
(root `.`, that split only; score it with `transvisdrone val --data DIR/data.yaml --split test`) and
`DIR/shift.json` (each video's settings).
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import yaml

from transvisdrone.data.cache import is_grey
from transvisdrone.data.camera_shift import ShiftParams, draw_params, scale_boxes, shift_frame
from transvisdrone.data.dataset_yaml import DatasetSpec, SplitEntry, load_dataset_spec
from transvisdrone.data.formats.dogfight import DOGFIGHT_LABEL_SUFFIX, write_dogfight
from transvisdrone.data.readers import VIDEO_SUFFIXES
from transvisdrone.data.sources import load_split
from transvisdrone.data.video import Video
from transvisdrone.errors import ConfigError, DataError, TransVisDroneError

SCALE = 2
BITS_PER_PIXEL = 0.1  # mp4v bitrate per pixel and frame: 1280x1024 at 30 fps gets 3.9 Mbit/s


def write_video(video: Video, path: Path, params: ShiftParams) -> None:
    """Write every frame of `video`, shifted, to `path` (mp4v; replaced only once complete). Grey videos are
    written as grey, so that they decode grey again (one channel in the decoded-frame cache)."""
    h, w = video.frame_size
    size = (w * params.scale, h * params.scale)
    options = [cv2.VIDEOWRITER_PROP_IS_COLOR, int(not params.grey)]
    if hasattr(cv2, "VIDEOWRITER_PROP_BITRATE"):  # OpenCV < 4.10 keeps the encoder's default quality
        options += [cv2.VIDEOWRITER_PROP_BITRATE, int(BITS_PER_PIXEL * size[0] * size[1] * video.fps)]
    part = path.with_name(f"{path.stem}.part.mp4")
    writer = cv2.VideoWriter(str(part), cv2.VideoWriter_fourcc(*"mp4v"), video.fps, size, options)
    if not writer.isOpened():
        raise DataError(f"{part}: OpenCV cannot write mp4v video here (no encoder in this build, or no access)")
    try:
        for index in range(video.num_frames):
            frame = shift_frame(video.frame(index), index, params, video.fps)
            writer.write(frame[..., 0] if params.grey else frame)
    finally:
        writer.release()
    written = int(cv2.VideoCapture(str(part)).get(cv2.CAP_PROP_FRAME_COUNT))
    if written != video.num_frames:
        raise DataError(f"{part}: holds {written} frames, the source {video.num_frames} (disk full?)")
    os.replace(part, path)


def _entry(entry: SplitEntry, pattern: str) -> str | dict:
    """The output YAML's entry for one video: `pattern` with the source entry's non-default options."""
    options = {"unlabelled": entry.unlabelled or None, "span": list(entry.span) if entry.span != (0.0, 1.0) else None,
               "label_suffix": None if entry.label_suffix == DOGFIGHT_LABEL_SUFFIX else entry.label_suffix,
               "class": entry.class_name}
    options = {k: v for k, v in options.items() if v is not None}
    return {"path": pattern, **options} if options else pattern


def ensure_writable(out: Path) -> None:
    """Create `out` and check that files can be written there (ConfigError otherwise)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise ConfigError(f"{out}: cannot write the output folder ({err.strerror or err})") from None


def _count(spec: DatasetSpec, entries: list[SplitEntry]) -> int:
    """How many videos the entries match (for the progress line)."""
    paths = {p for e in entries for p in glob.glob(str(spec.root / e.pattern), recursive=True)}
    return sum(Path(p).is_dir() or Path(p).suffix.lower() in VIDEO_SUFFIXES for p in paths)


def _write_labels(video: Video, path: Path) -> None:
    """The boxes of `video` scaled with its frames, in the Dogfight format (an empty file for a negative)."""
    h, w = video.frame_size
    write_dogfight(path, {f: scale_boxes(b, SCALE, (h * SCALE, w * SCALE)) for f, b in video.labels.boxes.items()})


def write_split_yaml(out: Path, header: str, names: list[str], split: str, entries: list[str | dict]) -> Path:
    """`out/data.yaml`: a dogfight data YAML rooted at `out` listing `entries` as `split`, under a comment."""
    path = out / "data.yaml"
    spec = {"format": "dogfight", "root": ".", "names": names, split: entries}
    path.write_text(f"# {header}\n" + yaml.safe_dump(spec, sort_keys=False))
    return path


def build(data: Path, split: str, out: Path, seed: int = 0, limit: int | None = None) -> Path:
    """Write the camera-shift copy of `split` of data YAML `data` into `out`; returns `out/data.yaml`.

    Raises:
        ConfigError: Missing or bad data YAML, a split with no video, an output folder that cannot be written.
        DataError: A bad source video or label file, or a video that cannot be written.
    """
    spec = load_dataset_spec(data)
    if spec.format != "dogfight":
        raise ConfigError(f"{data}: format {spec.format!r}; camera shifts are built from dogfight data YAMLs")
    if not spec.splits.get(split):
        raise ConfigError(f"{data}: split {split!r} lists no videos (known: train, val, test)")
    ensure_writable(out)
    total = min(limit or 10**9, _count(spec, spec.splits[split]))
    entries: list[str | dict] = []
    settings: dict[str, ShiftParams] = {}
    labelled, start = set(), time.monotonic()
    for entry in spec.splits[split]:
        for video in load_split(dataclasses.replace(spec, splits={split: [entry]}), split):
            name = video.name
            if Path(name).is_absolute() or ".." in Path(name).parts:
                raise DataError(f"{data}: video {name} lies outside the data root {spec.root}")
            if name not in settings:
                if limit is not None and len(settings) == limit:
                    break
                settings[name] = draw_params(name, seed, is_grey(video.frame(0)), SCALE)
                target = out / f"{name}.mp4"
                target.parent.mkdir(parents=True, exist_ok=True)
                write_video(video, target, settings[name])
                print(f"[{len(settings)}/{total}] {name}: {video.num_frames} frames -> {target} "
                      f"({target.stat().st_size / 1e6:.1f} MB, {time.monotonic() - start:.0f} s)", flush=True)
            if not entry.unlabelled and (name, entry.label_suffix) not in labelled:
                _write_labels(video, out / f"{name}{entry.label_suffix}")
                labelled.add((name, entry.label_suffix))
            entries.append(_entry(entry, glob.escape(name) + ".mp4"))
        if limit is not None and len(settings) == limit:
            break
    record = {"source": str(Path(data).resolve()), "split": split, "seed": seed, "scale": SCALE, "codec": "mp4v",
              "bits_per_pixel": BITS_PER_PIXEL, "videos": {k: dataclasses.asdict(v) for k, v in settings.items()}}
    (out / "shift.json").write_text(json.dumps(record, indent=1) + "\n")
    header = f"Generated by tools/make_camera_shift.py --data {data} --split {split} --seed {seed}"
    return write_split_yaml(out, header + (f" --limit {limit}" if limit else ""), spec.names, split, entries)


def main(argv: list[str] | None = None) -> int:
    """Run the tool; returns the exit code (0 done, 2 bad input, printed as one line)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="source data YAML (format dogfight)")
    parser.add_argument("--split", required=True, help="split to copy: train, val or test")
    parser.add_argument("--out", type=Path, required=True, help="output folder (gets data.yaml)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every per-video draw (default 0)")
    parser.add_argument("--limit", type=int, help="build only the first N videos of the split")
    args = parser.parse_args(argv)
    if args.limit is not None and args.limit < 1:
        parser.error("--limit must be at least 1")
    return run_build("make_camera_shift", lambda: build(args.data, args.split, args.out, args.seed, args.limit))


def run_build(tool: str, build_copy: Callable[[], Path]) -> int:
    """Call `build_copy()` and say where it wrote, or its error in one line; returns the exit code (0 or 2)."""
    try:
        path = build_copy()
    except (TransVisDroneError, OSError) as err:
        print(f"{tool}: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
