"""Open the videos of a data-YAML split: readers plus validated labels, per annotation format."""

from __future__ import annotations

import configparser
import fnmatch
import functools
import glob
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import ConfigError, DataError
from ..json_file import read_json
from .dataset_yaml import DatasetSpec, SplitEntry
from .formats.aot import load_groundtruth, read_flight
from .formats.dogfight import dogfight_label_path, read_dogfight
from .formats.mot import mot_paths, read_mot
from .formats.yolo import group_frames, read_yolo_labels
from .issues import Issues
from .labels import Labels, validate_labels
from .readers import IMAGE_SUFFIXES, VIDEO_SUFFIXES, ImageSequenceReader, VideoFileReader
from .video import Video


def _glob(spec: DatasetSpec, entry: SplitEntry, keep: Any) -> list[Path]:
    """Matches of `entry` under the root that `keep(path)` accepts, sorted."""
    matches = sorted(Path(p) for p in glob.glob(str(spec.root / entry.pattern), recursive=True))
    kept = [p for p in matches if keep(p)]
    if not kept:
        raise ConfigError(
            f"{spec.path}: entry {entry.pattern!r} matches no {spec.format} source under {spec.root}"
        )
    return kept


def _name(spec: DatasetSpec, path: Path) -> str:
    rel = path.relative_to(spec.root) if path.is_relative_to(spec.root) else path
    return rel.with_suffix("").as_posix() if path.is_file() else rel.as_posix()


def _missing(label_path: Path, spec: DatasetSpec) -> DataError:
    return DataError(
        f"{label_path}: label file not found (mark the entry `unlabelled: true` in {spec.path} "
        f"if the video has no labels)"
    )


def _dogfight(spec: DatasetSpec, entry: SplitEntry, cache_dir: str | None,
              cache_max_side: int | None) -> Iterator[Any]:
    class_index = 0 if entry.class_name is None else spec.names.index(entry.class_name)
    for path in _glob(spec, entry, lambda p: p.is_dir() or p.suffix.lower() in VIDEO_SUFFIXES):

        def build(path: Path = path) -> Video:
            reader = (
                VideoFileReader(path, cache_dir, cache_max_side=cache_max_side) if path.is_file()
                else ImageSequenceReader.from_folder(path)
            )
            label_path = dogfight_label_path(path, entry.label_suffix)
            if entry.unlabelled:
                labels = Labels.unlabelled(str(label_path))
            elif not label_path.is_file():
                raise _missing(label_path, spec)
            else:
                labels = read_dogfight(label_path, class_index)
            return Video(_name(spec, path), reader, labels, entry.span)

        yield build


def _yolo(spec: DatasetSpec, entry: SplitEntry) -> Iterator[Any]:
    images: list[Path] = []
    for path in _glob(spec, entry, lambda p: p.is_dir() or p.suffix.lower() in IMAGE_SUFFIXES):
        images += (
            sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if path.is_dir()
            else [path]
        )
    for group, frames in group_frames(images).items():

        def build(group: str = group, frames: list[Path] = frames) -> Video:
            name = _name(spec, frames[0].parent / group)
            reader = ImageSequenceReader(name, frames)
            labels = None if entry.unlabelled else read_yolo_labels(name, frames, reader.frame_size)
            if labels is None and not entry.unlabelled:
                raise _missing(frames[0].with_suffix(".txt"), spec)
            return Video(name, reader, labels or Labels.unlabelled(f"{name} (YOLO labels)"), entry.span)

        yield build


@functools.lru_cache(maxsize=2)
def _groundtruth(path: str, mtime_ns: int) -> dict[str, Any]:
    return load_groundtruth(Path(path))


def _flight_ids(spec: DatasetSpec, entry: SplitEntry, samples: dict[str, Any]) -> list[str]:
    listing = spec.root / entry.pattern
    if listing.suffix in (".txt", ".json") and listing.is_file():
        listed = read_json(listing, "flight-id listing") if listing.suffix == ".json" else listing.read_text().split()
        if not isinstance(listed, list):
            raise DataError(f"{listing}: a flight-id listing must be a JSON list of ids")
        ids = [str(i) for i in listed]
        unknown = [i for i in ids if i not in samples]
        if unknown:
            raise DataError(f"{listing}: flight(s) {', '.join(unknown[:5])} are not in {spec.annotations}")
        return ids
    ids = sorted(fnmatch.filter(samples, entry.pattern))
    if not ids:
        raise ConfigError(f"{spec.path}: entry {entry.pattern!r} matches no flight id in {spec.annotations}")
    return ids


def _aot(spec: DatasetSpec, entry: SplitEntry) -> Iterator[Any]:
    assert spec.annotations is not None
    if not spec.annotations.is_file():
        raise DataError(f"{spec.annotations}: AOT groundtruth file not found")
    samples = _groundtruth(str(spec.annotations), spec.annotations.stat().st_mtime_ns)
    for flight_id in _flight_ids(spec, entry, samples):

        def build(flight_id: str = flight_id) -> Video:
            flight = read_flight(
                spec.annotations, flight_id, samples[flight_id], spec.root / "Images", spec.names
            )
            labels = Labels.unlabelled(flight.labels.source) if entry.unlabelled else flight.labels
            return Video(
                flight_id, ImageSequenceReader(flight_id, flight.images, flight.fps), labels, entry.span
            )

        yield build


def _mot_fps(sequence: Path) -> float:
    info = configparser.ConfigParser()
    info.read(sequence / "seqinfo.ini")
    return float(info.get("Sequence", "frameRate", fallback="30"))


def _mot(spec: DatasetSpec, entry: SplitEntry) -> Iterator[Any]:
    for sequence in _glob(spec, entry, lambda p: p.is_dir()):

        def build(sequence: Path = sequence) -> Video:
            frames, gt = mot_paths(sequence)
            reader = ImageSequenceReader.from_folder(frames, _mot_fps(sequence))
            reader.name = _name(spec, sequence)
            if entry.unlabelled:
                labels = Labels.unlabelled(str(gt))
            elif not gt.is_file():
                raise _missing(gt, spec)
            else:
                labels = read_mot(gt, len(spec.names))
            return Video(reader.name, reader, labels, entry.span)

        yield build


def _builders(spec: DatasetSpec, entry: SplitEntry, cache_dir: str | None,
              cache_max_side: int | None) -> Iterator[Any]:
    if spec.format == "dogfight":
        return _dogfight(spec, entry, cache_dir, cache_max_side)
    if spec.format == "yolo":
        return _yolo(spec, entry)
    if spec.format == "aot":
        return _aot(spec, entry)
    return _mot(spec, entry)


def load_split(
    spec: DatasetSpec, split: str, cache_dir: str | None = None, issues: Issues | None = None,
    cache_max_side: int | None = None,
) -> list[Video]:
    """Open every video of `split`, validating its labels against the frames (which, for video
    files with a `cache_dir`, builds the decoded-frame cache).

    Args:
        spec: The parsed data YAML.
        split: `train`, `val` or `test`.
        cache_dir: Decoded-frame cache folder for video files; None decodes on the fly.
        cache_max_side: Shrink cached frames to this longer side (see `VideoFileReader`).
        issues: Raises at the first bad video or box (default), or skips and counts it.

    Raises:
        ConfigError: Unknown split, or an entry matching nothing.
        DataError: A bad video or label file (when not skipping), naming the file, line or frame.
    """
    if split not in spec.splits:
        raise ConfigError(f"{spec.path}: unknown split {split!r}; known: {', '.join(spec.splits)}")
    issues = Issues() if issues is None else issues
    videos: list[Video] = []
    for entry in spec.splits[split]:
        for build in _builders(spec, entry, cache_dir, cache_max_side):
            try:
                video = build()
                validate_labels(video.labels, video.num_frames, video.frame_size, len(spec.names), issues)
            except DataError as err:
                issues.report(err)
                continue
            videos.append(video)
    return videos
