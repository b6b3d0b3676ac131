"""Whole videos shared out over torchrun's processes, with a result file per video.

`torchrun --nproc_per_node N -m transvisdrone val | detect | verifier harvest` runs one process per
rank. Each takes whole videos (`assign_videos`: longest first, to the least loaded rank), writes
each finished video's result into the run's parts folder (`PartFolder`: `<out>/.parts/`, or
`.<name>.parts/` beside an output file; each file written atomically, its JSON marker last), and
waits for the others at a gloo barrier. Rank 0 then reads every video's result, in the videos'
order, and merges them into what a single process writes; the parts folder is removed. Results are
exchanged through these files (plain JSON and `.npz`, read back with the bounded readers), never
pickled. A rerun after a lost process skips every video whose marker is there with the same run
key (`run_key`: the options that fix the results), whatever rank finished it.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from datetime import timedelta
from pathlib import Path

import torch.distributed as dist

from ..errors import DataError
from ..json_file import read_json
from ..weights.format import atomic_write
from .distributed import cleanup_distributed, launched_by_torchrun, setup_distributed

__all__ = ["PartFolder", "assign_videos", "parts_folder", "process_device", "run_key", "share_videos"]

MARKER_FORMAT = "transvisdrone-video-part"
#: Options that do not change a run's results: a rerun with other values still reuses its finished videos.
RESULT_NEUTRAL = ("out", "json_out", "no_progress", "threads", "device")
#: How long a process waits at the barrier for the slowest rank (a rank that fails ends the group sooner:
#: torchrun stops every process when one exits with an error).
BARRIER_TIMEOUT = timedelta(days=7)


def assign_videos(frame_counts: Sequence[int], world_size: int) -> list[list[int]]:
    """Video indices per rank, balanced by frame count: longest video first, each to the rank with the
    fewest frames so far (the lowest rank on a tie), each rank's list in the videos' order.

    Args:
        frame_counts: Frames of each video (its work).
        world_size: Number of ranks, >= 1.

    Returns:
        `world_size` lists of indices into `frame_counts`, together each index exactly once.
    """
    if world_size < 1:
        raise ValueError(f"world_size must be >= 1, got {world_size}")
    loads, shares = [0] * world_size, [[] for _ in range(world_size)]
    for index in sorted(range(len(frame_counts)), key=lambda i: (-frame_counts[i], i)):
        rank = min(range(world_size), key=lambda r: (loads[r], r))
        loads[rank] += frame_counts[index]
        shares[rank].append(index)
    return [sorted(share) for share in shares]


def run_key(options: Mapping[str, object]) -> str:
    """A digest of the options that fix a run's results, so a rerun reuses only parts of a run with the
    same options: values as text, a file named by its size and modification time as well (weights
    retrained in place are new weights); callables and `RESULT_NEUTRAL` left out."""
    kept = {k: [v, _stamp(v)] for k, v in sorted(options.items()) if not callable(v) and k not in RESULT_NEUTRAL}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _stamp(value: object) -> list[int] | None:
    """(size, modification time in ns) of the file `value` names, else None."""
    if not isinstance(value, str | Path) or not value or not Path(value).is_file():
        return None
    stat = Path(value).stat()
    return [stat.st_size, stat.st_mtime_ns]


def parts_folder(out: Path, is_file: bool = False) -> Path:
    """The parts folder of a run writing `out`: `<out>/.parts` for a folder, `.<name>.parts` beside a file."""
    return out.parent / f".{out.name}.parts" if is_file else out / ".parts"


def process_device(spec: str) -> str:
    """The device this process runs on: `spec`, or under torchrun this rank's (`cuda:LOCAL_RANK`, or cpu),
    once it has joined the process group (nccl on GPU, gloo on CPU)."""
    return str(setup_distributed(spec).device) if launched_by_torchrun() else spec


class PartFolder:
    """Per-video results of one run: `NNNNN.json` markers (and data files beside them) in `folder`.

    A marker holds the run key, the video's name and a JSON record; it is written last, atomically,
    so a video is done exactly when its marker is readable and its key and name match.
    """

    def __init__(self, folder: Path, key: str) -> None:
        self.folder, self.key = Path(folder), key

    def path(self, index: int, suffix: str = ".json") -> Path:
        """The file of video `index` with `suffix` (`.json` is its marker)."""
        return self.folder / f"{index:05d}{suffix}"

    def record(self, index: int, name: str) -> dict | None:
        """The record of video `index` if this run (same key) finished it, else None."""
        marker = self.path(index)
        if not marker.is_file():
            return None
        try:
            document = read_json(marker, "video part")
        except DataError:
            return None  # unreadable: the video is done again
        done = (isinstance(document, dict) and document.get("format") == MARKER_FORMAT
                and document.get("key") == self.key and document.get("video") == name
                and isinstance(document.get("record"), dict))
        return document["record"] if done else None

    def finish(self, index: int, name: str, record: Mapping[str, object]) -> None:
        """Mark video `index` done with its `record` (its data files must be written already)."""
        text = json.dumps({"format": MARKER_FORMAT, "key": self.key, "video": name, "record": dict(record)})
        atomic_write(self.path(index), lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


def share_videos(names: Sequence[str], frame_counts: Sequence[int], parts: PartFolder,
                 compute: Callable[[int], Mapping[str, object]]) -> list[dict] | None:
    """Run this process's share of the videos under torchrun, and on rank 0 collect every video's record.

    Args:
        names: The videos' names, in order.
        frame_counts: Their frame counts (for `assign_videos`).
        parts: Where the per-video results go.
        compute: Does video `index` (writing any data files under `parts.path(index, suffix)`) and
            returns its JSON record.

    Returns:
        On rank 0, one record per video in `names`' order; None on the other ranks.

    Raises:
        DataError: On rank 0, a video without a result after every rank finished (its marker was removed).
    """
    info = setup_distributed("cpu")
    try:
        share = assign_videos(frame_counts, info.world_size)[info.rank]
        todo = [i for i in share if parts.record(i, names[i]) is None]
        print(f"rank {info.rank}/{info.world_size}: {len(share)} videos, {len(share) - len(todo)} done earlier "
              f"({parts.folder})", file=sys.stderr)
        for index in todo:
            parts.finish(index, names[index], compute(index))
        dist.barrier(group=dist.new_group(backend="gloo", timeout=BARRIER_TIMEOUT))
    finally:
        cleanup_distributed()
    if not info.is_main:
        return None
    records = [parts.record(i, name) for i, name in enumerate(names)]
    missing = [name for name, record in zip(names, records, strict=True) if record is None]
    if missing:
        raise DataError(f"{parts.folder}: no result for {len(missing)} videos ({', '.join(missing[:3])}) after "
                        f"every process finished; rerun to do them")
    return records
