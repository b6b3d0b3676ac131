"""ByteTrack-style tracking: stable ids, low-score continuation, re-finding lost tracks, bounded state."""

import numpy as np

from transvisdrone.inference.postprocess import Detections
from transvisdrone.metrics.match import pairwise_iou
from transvisdrone.stream.tracker import ByteTracker


def dets(boxes, scores) -> Detections:
    boxes = np.array(boxes, np.float32).reshape(-1, 4)
    return Detections(boxes, np.array(scores, np.float32), np.zeros(len(boxes), np.int64))


def box(x: float, y: float, size: float = 20.0) -> list[float]:
    return [x, y, x + size, y + size]


def test_two_moving_objects_keep_their_ids():
    tracker = ByteTracker(high_threshold=0.5)
    ids = []
    for f in range(15):
        kept, track_ids = tracker.update(dets([box(10 + 4 * f, 50), box(300 - 5 * f, 200)], [0.9, 0.8]), f)
        ids.append(track_ids.tolist())
    assert ids[0] == [1, 2]  # the stream's first frame starts confirmed tracks
    assert all(i == [1, 2] for i in ids)


def test_a_low_score_detection_continues_its_track():
    tracker = ByteTracker(high_threshold=0.5, low_threshold=0.1)
    for f in range(5):
        tracker.update(dets([box(10 + 3 * f, 10)], [0.9]), f)
    kept, ids = tracker.update(dets([box(25, 10), box(400, 400)], [0.2, 0.3]), 5)
    assert ids.tolist() == [1]  # the dip is kept with its id; the unrelated low box is dropped
    np.testing.assert_allclose(kept.boxes_xyxy[0], box(25, 10))


def test_a_missed_object_is_found_again_with_its_id():
    tracker = ByteTracker(high_threshold=0.5)
    for f in range(6):
        tracker.update(dets([box(100 + 5 * f, 100)], [0.9]), f)
    for f in range(6, 9):
        tracker.update(dets([], []), f)
    _, ids = tracker.update(dets([box(145, 100)], [0.9]), 9)
    assert ids.tolist() == [1]


def test_new_objects_are_tentative_until_seen_twice():
    tracker = ByteTracker(high_threshold=0.5, new_track_threshold=0.6)
    tracker.update(dets([box(0, 0)], [0.9]), 0)
    _, ids1 = tracker.update(dets([box(1, 0), box(200, 200)], [0.9, 0.9]), 1)
    _, ids2 = tracker.update(dets([box(2, 0), box(201, 200)], [0.9, 0.9]), 2)
    assert ids1.tolist() == [1, -1] and ids2.tolist() == [1, 2]


def test_tracks_are_dropped_after_max_lost_frames():
    tracker = ByteTracker(high_threshold=0.5, max_lost=5)
    for f in range(200):  # a new object every frame, each seen twice: state must not grow
        tracker.update(dets([box(10 * (f % 40), 5 * (f // 40)), box(10 * ((f - 1) % 40), 5 * ((f - 1) // 40))],
                            [0.9, 0.9]), f)
    assert len(tracker.tracks) <= 2 * 7


def test_pairwise_iou():
    iou = pairwise_iou(np.array([box(0, 0, 10)]), np.array([box(0, 0, 10), box(5, 0, 10), box(50, 50)]))
    np.testing.assert_allclose(iou, [[1.0, 50 / 150, 0.0]])


class _ScriptedEngine:
    """Stands in for a `StreamingDetector`: returns the given detections frame by frame."""

    def __init__(self, frames: list[Detections]) -> None:
        self.frames = iter(frames)

    def reset(self) -> None:
        pass

    def __call__(self, image: np.ndarray) -> Detections:
        return next(self.frames)


def test_stream_yields_only_detections_at_or_above_conf_and_a_dip_keeps_its_track():
    from transvisdrone.stream.engine import stream_frames
    from transvisdrone.stream.sources import ArraySource

    scores = [0.9, 0.9, 0.9, 0.15, 0.9, 0.9]  # frame 3 dips below conf: a low-score continuation
    script = [dets([box(10 + 3 * f, 10), box(300, 300)], [s, 0.12]) for f, s in enumerate(scores)]
    images = [np.zeros((8, 8, 3), np.uint8)] * len(scores)
    tracker = ByteTracker.for_threshold(0.25)
    results = list(stream_frames(_ScriptedEngine(script), ArraySource(images), tracker))
    assert all((r.detections.scores >= 0.25).all() for r in results)
    assert [r.track_ids.tolist() for r in results] == [[1], [1], [1], [], [1], [1]]  # the same id after the dip
    low = list(stream_frames(_ScriptedEngine(script), ArraySource(images), ByteTracker.for_threshold(0.25), 0.1))
    assert low[3].track_ids.tolist() == [1] and low[3].detections.scores.tolist() == [np.float32(0.15)]
    assert all(len(r.detections) == 1 for r in low)  # the unrelated low box never continued a track
