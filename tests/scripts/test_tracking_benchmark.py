"""benchmarks/tracking.py: py-motmetrics scores a recorded video's tracks, and compensation shows on a shaking
camera as fewer ID switches and misses."""

from pathlib import Path

import numpy as np
import pytest
from test_svanstrom_benchmark import load_script

from transvisdrone.inference.postprocess import Detections

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def tracking():
    pytest.importorskip("motmetrics")
    return load_script(ROOT / "benchmarks" / "tracking.py")


def _recorded(offsets: list[float]) -> list:
    """(detections, warp, truth) per frame: a still 6 px drone seen by a camera shaking by `offsets` px."""
    frames = []
    for k, offset in enumerate(offsets):
        box = np.array([[200.0 + offset, 100, 206 + offset, 106]])
        warp = np.array([[1.0, 0, offset - offsets[k - 1]], [0, 1.0, 0]]) if k else None
        frames.append((Detections(box.astype(np.float32), np.array([0.9], np.float32), np.zeros(1, np.int64)),
                       warp, box))
    return frames


def test_compensation_keeps_the_shaken_drones_track_and_the_metrics_say_so(tracking):
    import motmetrics as mm

    frames = _recorded([0, 25, -5, 30, 0, 28, -3, 27, 1, 26])
    scores = {}
    for compensated in (False, True):
        acc = tracking.track(frames, compensated)
        summary = mm.metrics.create().compute(acc, metrics=tracking.METRICS, name="shaken")
        scores[compensated] = {m: float(summary[m].iloc[0]) for m in tracking.METRICS}
    assert scores[True]["idf1"] == 1.0 and scores[True]["num_switches"] == 0 and scores[True]["num_misses"] == 0
    assert scores[False]["num_misses"] > 0 and scores[False]["idf1"] < 1.0
    assert scores[True]["num_objects"] == scores[False]["num_objects"] == 10
