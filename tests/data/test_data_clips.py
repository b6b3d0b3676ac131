"""Causal clip indices, training frame pools and evaluation walks."""

from __future__ import annotations

import numpy as np
import pytest

from transvisdrone.data.clips import clip_indices, draw_train_frames, eval_frames, frame_pools
from transvisdrone.data.labels import Labels
from transvisdrone.data.video import Video


class _Frames:
    """A stand-in reader with only a frame count."""

    name = "fake"
    frame_size = (8, 8)
    fps = 30.0

    def __init__(self, n: int) -> None:
        self.num_frames = n

    def frame(self, index: int) -> np.ndarray:
        return np.zeros((8, 8, 3), np.uint8)

    def release(self) -> None:
        pass


def _video(
    n: int,
    boxed: list[int],
    empty: list[int] = (),
    rest_labelled: bool = True,
    span: tuple[float, float] = (0.0, 1.0),
) -> Video:
    labels = Labels("fake.txt", rest_labelled=rest_labelled)
    for f in boxed:
        labels.add(f, [[1, 1, 4, 4]], [0])
    for f in empty:
        labels.add(f, np.zeros((0, 4)), [])
    return Video("fake", _Frames(n), labels, span)


def test_clip_indices_causal_with_first_frame_repeated() -> None:
    assert clip_indices(2, 5, 1) == [0, 0, 0, 1, 2]
    assert clip_indices(10, 3, 2) == [6, 8, 10]
    assert clip_indices(0, 3, 4) == [0, 0, 0]
    assert clip_indices(7, 1, 3) == [7]
    assert clip_indices(5, 4, 3) == [0, 0, 2, 5]
    with pytest.raises(ValueError):
        clip_indices(-1, 5, 1)
    with pytest.raises(ValueError):
        clip_indices(3, 5, 0)


def test_frame_pools_sort_frames_by_what_is_known() -> None:
    pools = frame_pools(
        [
            _video(10, boxed=[1, 2, 3], empty=[4], rest_labelled=False),
            _video(6, boxed=[0], rest_labelled=True),
        ]
    )
    assert pools.positive.tolist() == [[0, 1], [0, 2], [0, 3], [1, 0]]
    assert pools.negative.tolist() == [[0, 4]] + [[1, f] for f in range(1, 6)]
    assert pools.unlabelled.tolist() == [[0, f] for f in (0, 5, 6, 7, 8, 9)]


def test_draw_train_frames_shares() -> None:
    pools = frame_pools([_video(400, boxed=list(range(100)), rest_labelled=True)])
    rng = np.random.default_rng(0)
    only = draw_train_frames(pools, 0.0, 0.0, rng)
    assert sorted(only[:, 1].tolist()) == list(range(100))  # reference recipe: boxed frames only
    mixed = draw_train_frames(pools, 0.2, 0.0, rng)
    assert len(mixed) == 125 and (mixed[:, 1] >= 100).sum() == 25  # 20 % negatives
    assert len(np.unique(mixed[100:, 1])) == 25  # drawn without replacement


def test_eval_frames_every_kth_inside_span() -> None:
    assert eval_frames(_video(10, boxed=[]), every=4) == [0, 4, 8]
    assert eval_frames(_video(10, boxed=[], span=(0.5, 1.0)), every=1) == [5, 6, 7, 8, 9]
    assert eval_frames(_video(10, boxed=[], span=(0.5, 1.0)), every=4) == [8]
