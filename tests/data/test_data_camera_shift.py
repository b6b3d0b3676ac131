"""The camera shift's per-frame transform: boxes move with the upscaled pixels, the overlay touches only
where it draws, the tone curve is monotone, the noise is seeded and the settings a function of seed and name."""

import cv2
import numpy as np
import pytest

from transvisdrone.data import camera_shift as cs
from transvisdrone.data.cache import is_grey


def test_settings_are_a_function_of_seed_and_name() -> None:
    assert cs.draw_params("ir/a", 3, True) == cs.draw_params("ir/a", 3, True)
    assert cs.draw_params("ir/a", 3, True) != cs.draw_params("ir/b", 3, True)
    assert cs.draw_params("ir/a", 3, True) != cs.draw_params("ir/a", 4, True)
    grey, colour = cs.draw_params("ir/a", 3, True), cs.draw_params("ir/a", 3, False)
    assert grey.gamma == colour.gamma and not colour.invert and grey.scale == 2


def test_scale_boxes_doubles_and_clips_to_the_frame() -> None:
    boxes = np.array([[1, 2, 3, 4], [70, 50, 90, 70]], np.float32)
    np.testing.assert_array_equal(cs.scale_boxes(boxes, 2, (128, 160)), [[2, 4, 6, 8], [140, 100, 160, 128]])
    assert cs.scale_boxes(np.zeros((0, 4)), 2, (128, 160)).shape == (0, 4)


def test_upscale_is_bilinear_at_twice_the_size() -> None:
    frame = np.random.default_rng(0).integers(0, 256, (16, 20, 3), dtype=np.uint8)
    big = cs.upscale(frame, 2)
    assert big.shape == (32, 40, 3)
    np.testing.assert_array_equal(big, cv2.resize(frame, (40, 32), interpolation=cv2.INTER_LINEAR))


@pytest.mark.parametrize("h, w", [(128, 160), (512, 640), (1024, 1280)])
def test_the_overlay_changes_pixels_only_where_it_draws(h: int, w: int) -> None:
    frame = np.full((h, w, 3), 128, np.uint8)
    lines = cs.telemetry(cs.draw_params("ir/a", 0, True), 45, 30.0)
    drawn = cs.draw_overlay(frame, lines)
    changed = (drawn != frame).any(axis=2)
    regions = cs.overlay_regions(frame.shape[:2], lines)
    inside = np.zeros_like(changed)
    for x1, y1, x2, y2 in regions:
        assert changed[max(y1, 0):y2, max(x1, 0):x2].any()  # every line and the crosshair are drawn
        inside[max(y1, 0):y2, max(x1, 0):x2] = True
    assert not (changed & ~inside).any() and inside.mean() < (0.2 if h < 256 else 0.1)
    ring = np.zeros_like(changed)  # each rect's outermost pixels: a mark cut off at its rect would show there
    for x1, y1, x2, y2 in regions:
        ring[max(y1, 0):y2, max(x1, 0):x2] = True
        ring[max(y1 + 1, 0):y2 - 1, max(x1 + 1, 0):x2 - 1] = False
    for x1, y1, x2, y2 in regions:  # less where another rect covers it
        ring[max(y1 + 1, 0):y2 - 1, max(x1 + 1, 0):x2 - 1] = False
    assert ring.any() and not (changed & ring).any()
    assert changed[h // 2, w // 2 + h // 16] and not changed[h // 2, w // 2]  # an arm drawn, the centre clear
    assert not changed[h // 4:h // 3, w // 8:w // 3].any() and is_grey(drawn)


def test_the_telemetry_changes_from_frame_to_frame() -> None:
    params = cs.draw_params("visible/a", 0, False)
    first, later = cs.telemetry(params, 0, 30.0), cs.telemetry(params, 31, 30.0)
    assert first["top_left"][0] != later["top_left"][0] and first["bottom_right"] != later["bottom_right"]
    assert first["top_left"][1].endswith("EO") and first["top_left"][0].endswith(":00")


def test_the_tone_curve_is_monotone_and_within_its_ranges() -> None:
    ramp = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, 2)
    inverted = 0
    for seed in range(40):
        params = cs.draw_params("ir/a", seed, True)
        assert 0.6 <= params.gamma <= 1.6 and 1 <= params.noise_sigma <= 4
        steps = np.diff(cs.tone_curve(params).astype(int))
        assert (steps <= 0).all() if params.invert else (steps >= 0).all()
        out = cs.apply_tone(ramp, params).reshape(-1, 3)[:, 0].astype(int)
        assert (np.diff(out) * (-1 if params.invert else 1) >= 0).all() and out.max() - out.min() > 100
        inverted += params.invert
        assert not cs.draw_params("visible/a", seed, False).invert
    assert 5 < inverted < 35  # about half of the grey videos flip polarity


def test_noise_is_mild_seeded_and_keeps_grey_frames_grey() -> None:
    frame = np.full((64, 80, 3), 100, np.uint8)
    noisy = cs.add_noise(frame, 3.0, 7)
    np.testing.assert_array_equal(noisy, cs.add_noise(frame, 3.0, 7))
    assert not np.array_equal(noisy, cs.add_noise(frame, 3.0, 8))
    assert is_grey(noisy) and 2 < (noisy.astype(float) - 100).std() < 4


@pytest.mark.parametrize("grey", [True, False])
def test_shift_frame_doubles_the_frame_and_moves_a_target_with_its_box(grey: bool) -> None:
    frame = np.full((64, 80, 3), 100, np.uint8)
    frame[10:20, 30:40] = 250  # a target at box (30, 10, 40, 20)
    if not grey:
        frame[..., 0] = 60
    params = cs.draw_params("a", 1, grey)
    out = cs.shift_frame(frame, 5, params, 30.0)
    assert out.shape == (128, 160, 3) and is_grey(out) == grey
    np.testing.assert_array_equal(out, cs.shift_frame(frame, 5, params, 30.0))
    x1, y1, x2, y2 = cs.scale_boxes(np.array([[30, 10, 40, 20]]), 2, (128, 160))[0].astype(int)
    target, around = out[y1 + 2:y2 - 2, x1 + 2:x2 - 2, 1].astype(float), out[y1:y2, x2 + 4:x2 + 14, 1].astype(float)
    assert abs(target.mean() - around.mean()) > 40
