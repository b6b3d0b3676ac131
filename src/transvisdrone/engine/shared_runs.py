"""`val` and `verifier harvest` over torchrun's processes: each process evaluates (or harvests) its
share of whole videos into per-video result files (`engine.sharding`), and rank 0 merges them into
exactly what one process computes: the same predictions in the same order, the same counts and
crops. Outside torchrun these are `evaluate_videos` and `harvest_crops` themselves.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from tqdm import tqdm

from ..api import Detector
from ..data.video import Video
from ..errors import DataError
from ..inference.clip_runner import InferenceSettings
from ..metrics.predictions_file import frame_entry, frame_from_entry
from ..models.verifier import VerifierConfig
from .distributed import launched_by_torchrun
from .evaluation import EvalResult, evaluate_videos, scored_frames
from .sharding import PartFolder, parts_folder, run_key, share_videos
from .verifier_training import CropSet, concat_crops, harvest_crops, harvest_video, load_crops, save_crops

__all__ = ["evaluate_shared", "harvest_shared"]

def _parts(out: Path, options: Mapping[str, object], is_file: bool = False) -> PartFolder:
    return PartFolder(parts_folder(out, is_file), run_key(options))


def _count(record: Mapping[str, object], name: str, where: Path) -> int:
    value = record.get(name)
    if not isinstance(value, int) or value < 0:
        raise DataError(f"{where}: {name!r} must be a count, got {str(value)[:40]}")
    return value


def _eval_record(result: EvalResult) -> dict[str, object]:
    """One video's `EvalResult` as the JSON record of its part."""
    return {"frames": [frame_entry(t, p) for t, p in zip(result.truths, result.predictions, strict=True)],
            "fps": result.fps, "frames_processed": result.frames_processed,
            "unlabelled_skipped": result.unlabelled_skipped}


def merge_eval_records(records: Sequence[Mapping[str, object]], parts: PartFolder, seconds: float) -> EvalResult:
    """The `EvalResult` of all videos from their records, in order (`seconds`: the whole run's wall time).

    Raises:
        DataError: A malformed record, naming its file.
    """
    truths, predictions, fps, processed, skipped = [], [], {}, 0, 0
    for index, record in enumerate(records):
        where = parts.path(index)
        frames, rates = record.get("frames"), record.get("fps")
        if not isinstance(frames, list) or not isinstance(rates, dict):
            raise DataError(f"{where}: not a video's evaluation (\"frames\" a list, \"fps\" an object)")
        for n, entry in enumerate(frames):
            truth, pred = frame_from_entry(entry, f"{where}: frames[{n}]")
            truths.append(truth)
            predictions.append(pred)
        try:
            fps.update({str(name): float(rate) for name, rate in rates.items()})
        except (TypeError, ValueError) as err:
            raise DataError(f"{where}: \"fps\": {err}") from None
        processed += _count(record, "frames_processed", where)
        skipped += _count(record, "unlabelled_skipped", where)
    return EvalResult(truths, predictions, fps, seconds, processed, skipped)


def evaluate_shared(detector: Detector, videos: Sequence[Video], every: int, settings: InferenceSettings,
                    out: Path, options: Mapping[str, object], progress: bool = True) -> EvalResult | None:
    """`evaluate_videos`, shared out over torchrun's processes by whole videos.

    Args:
        detector, videos, every, settings, progress: As `evaluate_videos`.
        out: The run's output folder (its `.parts` folder holds the videos' results until rank 0 merges them).
        options: The command's options, for the run key (`engine.sharding.run_key`).

    Returns:
        The result of all videos, equal to one process's but for `seconds` (the run's wall time on rank 0);
        None on the other ranks.
    """
    if not launched_by_torchrun():
        return evaluate_videos(detector, videos, every, settings, progress)
    parts, begin = _parts(out, options), time.perf_counter()

    def compute(index: int) -> dict[str, object]:
        return _eval_record(evaluate_videos(detector, [videos[index]], every, settings, progress))

    records = share_videos([v.name for v in videos], [v.num_frames for v in videos], parts, compute)
    if records is None:
        return None
    result = merge_eval_records(records, parts, time.perf_counter() - begin)
    parts.remove()
    return result


def harvest_shared(detector: Detector, videos: Sequence[Video], cfg: VerifierConfig, every: int, copies: int,
                   conf: float, img_size: int | None, out: Path, options: Mapping[str, object],
                   progress: bool = True) -> CropSet | None:
    """`harvest_crops`, shared out over torchrun's processes by whole videos (each video's crops an `.npz`
    part beside `out`, the crop set's file); the same crop set as one process on rank 0, None on the others."""
    if not launched_by_torchrun():
        return harvest_crops(detector, videos, cfg, every, copies, conf, img_size, progress=progress)
    parts = _parts(out, options, is_file=True)

    def compute(index: int) -> dict[str, object]:
        video = videos[index]
        with tqdm(total=len(scored_frames(video, every)), unit="frame", desc=video.name, disable=not progress) as bar:
            crops = harvest_video(detector, video, index, cfg, every, copies, conf, img_size, on_scored=bar.update)
        save_crops(parts.path(index, ".npz"), crops)
        return {"crops": len(crops.labels)}

    records = share_videos([v.name for v in videos], [v.num_frames for v in videos], parts, compute)
    if records is None:
        return None
    sets = [load_crops(parts.path(i, ".npz")) for i in range(len(videos))]
    for index, (record, crops) in enumerate(zip(records, sets, strict=True)):
        if _count(record, "crops", parts.path(index)) != len(crops.labels):
            raise DataError(f"{parts.path(index, '.npz')}: {len(crops.labels)} crop clips, its marker says "
                            f"{record['crops']}")
    merged = concat_crops(sets)
    parts.remove()
    return merged
