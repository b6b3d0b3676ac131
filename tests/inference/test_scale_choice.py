"""Scale-aware defaults (`inference.scale_choice`, `weights.setup`): weights record the scale they saw each
kind of camera at, a video's first frame tells its kind, and every entry point tiles at that scale unless an
input size is asked for; a frame that fits one tile at it runs exactly as before."""

from __future__ import annotations

import json

import numpy as np
import pytest

from transvisdrone.api import Detector
from transvisdrone.errors import WeightsError
from transvisdrone.inference.scale_choice import AUTO, choose_tile_scale, frame_kind, tile_option, trained_scales
from transvisdrone.weights.setup import InferenceSetup

SCALES = {"grey": 1.0, "colour": 2.0}


def _frames(count: int, size: tuple[int, int], grey: bool, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 255, (*size, 1 if grey else 3), dtype=np.uint8)
    base = np.repeat(base, 3, axis=2) if grey else base
    return [np.roll(base, 3 * k, axis=1) for k in range(count)]


def test_frame_kind_tells_grey_from_colour():
    grey, colour = _frames(1, (60, 80), True)[0], _frames(1, (60, 80), False)[0]
    assert frame_kind(grey) == "grey" and frame_kind(grey[:, :, 0]) == "grey" and frame_kind(colour) == "colour"
    tinted = grey.astype(np.int16)
    tinted[:, :, 2] += 6  # a faint colour cast is colour
    assert frame_kind(np.clip(tinted, 0, 255).astype(np.uint8)) == "colour"


def test_the_setup_records_scales_and_reads_older_files():
    setup = InferenceSetup(320, scales=SCALES)
    back = InferenceSetup.from_metadata(setup.to_metadata())
    assert back == setup and back.scale_for("grey") == 1.0 and back.scale_for("colour") == 2.0
    assert InferenceSetup(320, scales={"grey": 1.5}).scale_for("colour") == 1.5  # a kind not trained on
    old = {"inference": json.dumps({"version": 1, "img_size": 320, "native_resolution": False, "verifier": None})}
    assert InferenceSetup.from_metadata(old).scales is None
    assert InferenceSetup.from_metadata(old).scale_for("grey") is None
    for bad in ({"grey": 0}, {"grey": float("inf")}, {"infrared": 1.0}, {}, {"grey": True}, [1.0]):
        with pytest.raises(WeightsError, match="inference scales"):
            InferenceSetup(320, scales=bad)
    v1_with_scales = {"inference": json.dumps({"version": 1, "img_size": 320, "scales": SCALES})}
    with pytest.raises(WeightsError, match="unknown inference metadata key"):
        InferenceSetup.from_metadata(v1_with_scales)


def test_auto_takes_the_kinds_scale_unless_a_size_is_asked_for():
    setup = InferenceSetup(320, scales=SCALES)
    grey, colour = _frames(1, (60, 80), True)[0], _frames(1, (60, 80), False)[0]
    assert choose_tile_scale(AUTO, setup, grey) == 1.0 and choose_tile_scale(AUTO, setup, colour) == 2.0
    assert choose_tile_scale(AUTO, InferenceSetup(320), grey) is None  # weights that record no scales
    assert choose_tile_scale(AUTO, InferenceSetup(320, True, scales=SCALES), grey) is None  # native resolution
    assert choose_tile_scale(1.5, setup, grey) == 1.5 and choose_tile_scale(None, setup, grey) is None
    assert tile_option(AUTO, 640) is None and tile_option(AUTO, None) == AUTO and tile_option(2.0, 640) == 2.0


def test_trained_scales_are_per_kind_medians():
    class FakeVideo:
        def __init__(self, size: tuple[int, int], grey: bool) -> None:
            self.frame_size, self.grey = size, grey

        def frame(self, index: int) -> np.ndarray:
            return _frames(1, self.frame_size, self.grey)[0]

    videos = [FakeVideo((256, 320), True), FakeVideo((512, 640), False), FakeVideo((1024, 1280), False),
              FakeVideo((512, 640), False)]
    assert trained_scales(videos, 320, False) == {"colour": 2.0, "grey": 1.0}
    assert trained_scales(videos, 320, True) == {"colour": 1.0, "grey": 1.0}
    assert trained_scales([], 320, False) is None


@pytest.fixture()
def scaled_detector(confident_model) -> Detector:
    """The tiny model at a 64 px input, recording grey frames at scale 1 and colour ones at 2."""
    return Detector(confident_model, setup=InferenceSetup(64, scales=SCALES))


def test_predict_and_stream_tile_by_default_at_the_kinds_scale(scaled_detector):
    grey = _frames(5, (64, 160), True)  # at scale 1: 3x1 tiles of 64 px
    auto = scaled_detector.predict(grey, conf=0.25)
    explicit = scaled_detector.predict(grey, conf=0.25, tile_scale=1.0)
    whole = scaled_detector.predict(grey, conf=0.25, tile_scale=None)
    forced = scaled_detector.predict(grey, img_size=64, conf=0.25)  # an asked-for size runs frames whole
    for a, e, w, f in zip(auto, explicit, whole, forced, strict=True):
        np.testing.assert_array_equal(a.boxes_xyxy, e.boxes_xyxy)
        np.testing.assert_array_equal(f.boxes_xyxy, w.boxes_xyxy)
    assert any(len(a) != len(w) or not np.allclose(a.scores, w.scores) for a, w in zip(auto, whole, strict=True))
    engine, _ = scaled_detector.stream_engine(conf=0.25)
    streamed = [engine(frame) for frame in grey]
    assert engine.grid.grid == (3, 1) and engine.tiling == "tiles 3x1 at scale 1 (+ the whole frame)"
    for s, e in zip(streamed, explicit, strict=True):
        assert len(s) == len(e)
        np.testing.assert_allclose(np.sort(s.scores), np.sort(e.scores), atol=1e-4)


def test_a_frame_that_fits_one_tile_at_its_scale_runs_as_before(scaled_detector):
    colour = _frames(5, (64, 128), False)  # at scale 2: 32x64, one tile
    plain = scaled_detector.predict(colour, conf=0.25, tile_scale=None)
    auto = scaled_detector.predict(colour, conf=0.25)
    assert sum(len(d) for d in plain) > 0
    for p, a in zip(plain, auto, strict=True):
        np.testing.assert_array_equal(p.boxes_xyxy, a.boxes_xyxy)
        np.testing.assert_array_equal(p.scores, a.scores)
    engine, _ = scaled_detector.stream_engine(conf=0.25)
    for frame, p in zip(colour, plain, strict=True):
        np.testing.assert_allclose(engine(frame).scores, p.scores, atol=1e-5)
    assert engine.tiles is None and engine.tiling == "tiling at scale 2: frames fit one tile"
