"""The detection verifier: crop geometry, clip padding, the model's shapes, score fusion."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from transvisdrone.verifier import (
    ClipVerifier,
    VerifierConfig,
    box_log_sides,
    crop_windows,
    crops_to_tensor,
    drone_probabilities,
    fuse_scores,
)


def frame_with_square(x1: int, y1: int, x2: int, y2: int, value: int = 255) -> np.ndarray:
    frame = np.zeros((120, 160, 3), np.uint8)
    frame[y1:y2, x1:x2] = value
    return frame


def test_crop_is_centred_on_the_box_and_scaled_by_context() -> None:
    cfg = VerifierConfig(num_frames=1, size=40, context=2.0, min_side=8)
    crop = crop_windows([frame_with_square(60, 40, 80, 60)], np.array([[60, 40, 80, 60]], np.float32), cfg)
    assert crop.shape == (1, 1, 40, 40, 3)
    lit = np.argwhere(crop[0, 0, :, :, 0] > 127)
    # a 20 px box in a 40 px window resized to 40 px fills the middle half
    assert lit.min(0).tolist() == [10, 10] and lit.max(0).tolist() == [29, 29]


def test_small_boxes_get_the_minimum_side_and_border_pixels_are_black() -> None:
    cfg = VerifierConfig(num_frames=1, size=32, context=2.0, min_side=32)
    frame = np.full((120, 160, 3), 200, np.uint8)
    crop = crop_windows([frame], np.array([[0, 0, 4, 4]], np.float32), cfg)[0, 0]
    # a 32 px window centred on (2, 2): its upper-left 14 px lie outside the frame
    assert crop[:13, :13].max() == 0 and crop[20:, 20:].min() == 200


def test_short_clips_repeat_their_oldest_frame_and_grey_frames_are_accepted() -> None:
    cfg = VerifierConfig(num_frames=3, size=16)
    first, last = frame_with_square(60, 40, 80, 60, 100), frame_with_square(60, 40, 80, 60, 200)
    crops = crop_windows([first[:, :, 0], last[:, :, 0]], np.array([[60, 40, 80, 60]], np.float32), cfg)
    assert crops.shape == (1, 3, 16, 16, 3)
    assert [int(crops[0, t, 8, 8, 0]) for t in range(3)] == [100, 100, 200]


def test_model_scores_each_crop_clip() -> None:
    cfg = VerifierConfig(num_frames=5, size=40, width=8)
    model = ClipVerifier(cfg)
    crops = crops_to_tensor(np.zeros((3, 5, 40, 40, 3), np.uint8))
    assert crops.shape == (3, 5, 3, 40, 40)
    assert model(crops, torch.zeros(3)).shape == (3,)
    frames = [frame_with_square(60, 40, 80, 60)] * 5
    probabilities = drone_probabilities(model, frames, np.array([[60, 40, 80, 60], [0, 0, 10, 10]], np.float32))
    assert probabilities.shape == (2,) and ((probabilities > 0) & (probabilities < 1)).all()
    assert drone_probabilities(model, frames, np.zeros((0, 4), np.float32)).shape == (0,)


def test_box_log_sides_reads_the_longer_side() -> None:
    assert box_log_sides(np.array([[0, 0, 16, 4], [5, 5, 7, 13]])).tolist() == [4.0, 3.0]


def test_fuse_scores_is_a_weighted_geometric_mean() -> None:
    scores, probabilities = np.array([0.64, 0.5]), np.array([0.25, 0.5])
    assert fuse_scores(scores, probabilities, 0.5) == pytest.approx([0.4, 0.5])
    assert fuse_scores(scores, probabilities, 0.0) == pytest.approx(scores)
    with pytest.raises(ValueError, match="weight"):
        fuse_scores(scores, probabilities, 1.5)
