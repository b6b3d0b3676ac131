"""Temporally consistent augmentation: one draw per clip, boxes following pixels, the ablation switch."""

from __future__ import annotations

import numpy as np
import pytest

from transvisdrone.data.clips import Clip
from transvisdrone.data.config import AugmentConfig, DataConfig
from transvisdrone.data.letterbox import letterbox_params
from transvisdrone.data.mosaic import mosaic_frame
from transvisdrone.data.transforms import (
    FrameParams,
    apply_frame_params,
    augment_clip,
    letterbox_clip,
    warp_boxes,
)
from transvisdrone.errors import ConfigError

SIZE = 128
#: Strong geometry, no colour change, so white squares stay white and can be found again.
GEOMETRY = AugmentConfig(
    mosaic=0.0,
    degrees=15.0,
    translate=0.1,
    scale=0.4,
    shear=5.0,
    perspective=0.0005,
    hsv_h=0.0,
    hsv_s=0.0,
    hsv_v=0.0,
    flip_lr=0.5,
    blur=0.0,
    cutout=0.0,
)


def _square_clip(boxes: list[list[float]], size: int = SIZE) -> Clip:
    """Grey frames, each with one white square at its box."""
    frames = []
    for x1, y1, x2, y2 in boxes:
        frame = np.full((size, size, 3), 60, np.uint8)
        frame[int(y1) : int(y2), int(x1) : int(x2)] = 255
        frames.append(frame)
    return Clip(frames, [np.array([b], np.float32) for b in boxes], [np.zeros(1, np.int64) for _ in boxes])


def _bright_box(frame: np.ndarray) -> list[int]:
    ys, xs = np.nonzero(frame[..., 0] > 160)
    return [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]


@pytest.mark.parametrize("seed", range(6))
def test_boxes_follow_the_pixels(seed: int) -> None:
    clip = _square_clip([[40 + 4 * t, 50, 70 + 4 * t, 66 + t] for t in range(4)])
    out, params = augment_clip(clip, GEOMETRY, SIZE, np.random.default_rng(seed))
    assert any(p.flip for p in params) or seed == 0
    for frame, boxes in zip(out.frames, out.boxes, strict=True):
        assert frame.shape == (SIZE, SIZE, 3) and len(boxes) == 1
        assert np.allclose(boxes[0], _bright_box(frame), atol=2.0), (boxes[0], _bright_box(frame))


def test_consistent_draw_is_identical_on_every_frame() -> None:
    cfg = AugmentConfig(
        mosaic=0.0, degrees=10, translate=0.1, shear=3, perspective=0.0003, blur=1.0, cutout=1.0
    )
    clip = _square_clip([[30, 30, 60, 50]] * 5)
    out, params = augment_clip(clip, cfg, SIZE, np.random.default_rng(3))
    assert all(p is params[0] for p in params)
    assert all(np.array_equal(f, out.frames[0]) for f in out.frames)
    assert all(np.array_equal(b, out.boxes[0]) for b in out.boxes)


def test_inconsistent_switch_draws_per_frame() -> None:
    cfg = AugmentConfig(mosaic=0.0, degrees=10, translate=0.1, consistent=False)
    clip = _square_clip([[30, 30, 60, 50]] * 5)
    out, params = augment_clip(clip, cfg, SIZE, np.random.default_rng(3))
    assert len({p.warp.tobytes() for p in params}) == 5 and len({p.hsv_gains for p in params}) == 5
    assert not np.array_equal(out.frames[0], out.frames[1])
    assert len({tuple(b[0].round(3)) for b in out.boxes}) > 1


def _shift(dx: float) -> FrameParams:
    warp = np.eye(3)
    warp[0, 2] = dx
    return FrameParams(warp, (1.0, 1.0, 1.0), 0, False, ())


def test_degenerate_box_dropped_in_its_frame_only() -> None:
    clip = _square_clip([[50, 40, 70, 60], [2, 40, 12, 60]])
    kept = [
        apply_frame_params(f, b, c, _shift(-11.5), SIZE)
        for f, b, c in zip(clip.frames, clip.boxes, clip.classes, strict=True)
    ]
    assert kept[0][1].tolist() == [[38.5, 40, 58.5, 60]]
    assert len(kept[1][1]) == 0 and len(kept[1][2]) == 0  # 0.5 px left: degenerate, dropped here only


def test_flip_blur_cutout_keep_boxes_in_step() -> None:
    clip = _square_clip([[10, 20, 30, 40]])
    flip = FrameParams(np.eye(3), (1.0, 1.0, 1.0), 3, True, ())
    image, boxes, _ = apply_frame_params(clip.frames[0], clip.boxes[0], clip.classes[0], flip, SIZE)
    assert boxes.tolist() == [[98, 20, 118, 40]] and image[30, 108, 0] == 255 and image[30, 20, 0] == 60
    covered = FrameParams(np.eye(3), (1.0, 1.0, 1.0), 0, False, ((5, 15, 35, 45, 100),))
    image, boxes, classes = apply_frame_params(clip.frames[0], clip.boxes[0], clip.classes[0], covered, SIZE)
    assert len(boxes) == 0 and len(classes) == 0 and image[30, 20, 0] == 100


def test_warp_boxes_clips_and_filters() -> None:
    boxes = np.array([[10, 10, 30, 30], [-50, 10, 5, 30], [120, 5, 140, 6]], np.float32)
    out, keep = warp_boxes(boxes, np.eye(3), SIZE)
    assert keep.tolist() == [True, False, False] and out.tolist() == [[10, 10, 30, 30]]
    empty, keep = warp_boxes(np.zeros((0, 4), np.float32), np.eye(3), SIZE)
    assert empty.shape == (0, 4) and keep.shape == (0,)


def test_mosaic_tiles_keep_boxes_on_their_objects() -> None:
    rng = np.random.default_rng(0)
    frames, boxes = [], []
    for k in range(4):
        h, w = (96, 128) if k % 2 else (128, 80)
        x, y = rng.integers(5, 40, 2)
        frame = np.full((h, w, 3), 60, np.uint8)
        frame[y : y + 20, x : x + 15] = 255
        frames.append(frame)
        boxes.append(np.array([[x, y, x + 15, y + 20]], np.float32))
    canvas, out, classes = mosaic_frame(frames, boxes, [np.full(1, k) for k in range(4)], (130, 120), SIZE)
    assert canvas.shape == (2 * SIZE, 2 * SIZE, 3)
    for box in out:
        x1, y1, x2, y2 = box.round().astype(int)
        assert canvas[y1:y2, x1:x2, 0].mean() > 200  # every box lies on its (bright) object
    bright = (canvas[..., 0] > 160).sum()
    covered = sum(((b[2] - b[0]) * (b[3] - b[1])) for b in out)
    assert abs(bright - covered) <= 0.05 * bright + 8  # and no bright object lacks its box


def test_letterbox_clip_maps_back_with_to_original() -> None:
    clip = _square_clip([[30, 10, 50, 40]], size=64)
    clip.frames[0] = clip.frames[0][:, :48]  # 64 x 48 frame
    box = letterbox_params((64, 48), 128)
    out = letterbox_clip(clip, box)
    assert out.frames[0].shape == (128, 128, 3)
    assert np.allclose(box.to_original(out.boxes[0]), [[30, 10, 48, 40]])


def test_defaults_follow_the_reference_recipe_and_are_checked() -> None:
    aug = AugmentConfig()
    assert (aug.hsv_h, aug.hsv_s, aug.hsv_v, aug.degrees, aug.scale, aug.flip_lr, aug.mosaic) == (
        0.4,
        0.3,
        0.5,
        0.2,
        0.4,
        0.5,
        1.0,
    ) and aug.consistent
    assert DataConfig().max_skip == 0 and not hasattr(DataConfig(), "num_frames")  # the model's, not the data's
    with pytest.raises(ConfigError, match="augment.flip_lr is a probability"):
        AugmentConfig(flip_lr=1.5)
    with pytest.raises(ConfigError, match="unknown AugmentConfig key"):
        DataConfig.from_dict({"augment": {"mosiac": 0.5}})
    with pytest.raises(ConfigError, match="multiple of 32"):
        DataConfig(img_size=100)


def test_polarity_inverts_grey_frames_only_and_keeps_the_boxes() -> None:
    clip = _square_clip([[10, 20, 30, 40]])
    inverted = FrameParams(np.eye(3), (1.0, 1.0, 1.0), 0, False, (), invert=True)
    image, boxes, _ = apply_frame_params(clip.frames[0], clip.boxes[0], clip.classes[0], inverted, SIZE)
    assert np.array_equal(image, 255 - clip.frames[0]) and boxes.tolist() == [[10, 20, 30, 40]]
    colour = clip.frames[0].copy()
    colour[..., 2] = 200  # not grey: a visible camera's frame has no polarity to invert
    image, _, _ = apply_frame_params(colour, clip.boxes[0], clip.classes[0], inverted, SIZE)
    assert np.array_equal(image, colour)


def test_gamma_is_a_monotone_curve_that_keeps_black_and_white() -> None:
    ramp = np.repeat(np.arange(256, dtype=np.uint8)[None, :, None], 3, axis=2)[:, :SIZE].repeat(SIZE, axis=0)
    for gamma, darker in ((2.0, True), (0.5, False)):
        params = FrameParams(np.eye(3), (1.0, 1.0, 1.0), 0, False, (), gamma=gamma)
        image, _, _ = apply_frame_params(ramp, np.zeros((0, 4), np.float32), np.zeros(0, np.int64), params, SIZE)
        row = image[0, :, 0].astype(int)
        assert (np.diff(row) >= 0).all() and row[0] == 0
        assert (row[1:-1] < ramp[0, 1:-1, 0]).all() if darker else (row[1:-1] > ramp[0, 1:-1, 0]).all()


def test_sensor_tone_draws_only_when_enabled() -> None:
    """Recipes without gamma or inversion keep the random sequence they had before the options existed."""
    from transvisdrone.data.transforms import draw_frame_params

    plain, rng_plain, rng_tone = AugmentConfig(), np.random.default_rng(3), np.random.default_rng(3)
    first = draw_frame_params(plain, rng_plain, (SIZE, SIZE), SIZE)
    assert (first.gamma, first.invert) == (1.0, False)
    toned = draw_frame_params(AugmentConfig(gamma=0.5, invert=1.0), rng_tone, (SIZE, SIZE), SIZE)
    assert np.array_equal(first.warp, toned.warp) and toned.invert and 2 ** -0.5 <= toned.gamma <= 2 ** 0.5
    assert rng_plain.random() != rng_tone.random()  # the enabled options took draws of their own
    with pytest.raises(ConfigError, match="augment.invert is a probability"):
        AugmentConfig(invert=2.0)
    with pytest.raises(ConfigError, match="augment.gamma must be >= 0"):
        AugmentConfig(gamma=-1.0)
