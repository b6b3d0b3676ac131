"""Camera-motion estimation and the tracker's compensation: a known shift is recovered, a frame of sky gives
no estimate, and a drone on a shaking camera keeps one track only with compensation."""

import cv2
import numpy as np
import pytest

from transvisdrone.cli import main
from transvisdrone.inference.postprocess import Detections
from transvisdrone.stream.camera_motion import CameraMotion
from transvisdrone.stream.tracker import ByteTracker


def _scene(height: int, width: int, seed: int = 0) -> np.ndarray:
    """A textured grey scene (blurred noise), larger than the frames cut from it."""
    noise = np.random.default_rng(seed).integers(0, 255, (height, width), dtype=np.uint8)
    return cv2.GaussianBlur(noise, (0, 0), 2.0)


def _shifted(scene: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """The scene as a camera panned by (-dx, -dy) sees it: its content moved by (dx, dy)."""
    h, w = scene.shape
    return cv2.warpAffine(scene, np.array([[1.0, 0, dx], [0, 1.0, dy]]), (w, h), borderMode=cv2.BORDER_REFLECT)


@pytest.mark.parametrize("size,shift", [((256, 320), (7.0, -4.0)), ((512, 640), (12.0, 6.0))])
def test_a_known_pan_is_recovered_at_the_frames_own_pixels(size, shift):
    scene = _scene(*size)
    motion = CameraMotion()
    assert motion(cv2.cvtColor(scene, cv2.COLOR_GRAY2BGR)) is None  # the first frame: nothing to compare
    warp = motion(cv2.cvtColor(_shifted(scene, *shift), cv2.COLOR_GRAY2BGR))
    assert warp is not None and warp.shape == (2, 3)
    np.testing.assert_allclose(warp[:, :2], np.eye(2), atol=0.01)
    np.testing.assert_allclose(warp[:, 2], shift, atol=0.5)  # 640x512 is estimated at 320x256, shift scaled back


def test_sky_gives_no_estimate_and_a_new_size_starts_over():
    motion = CameraMotion()
    sky = np.full((256, 320), 140, np.uint8)
    assert motion(sky) is None and motion(sky) is None  # no corners to follow: no compensation
    scene = _scene(256, 320)
    motion(scene)
    assert motion(_scene(512, 640)) is None  # another size: another video


def _drone(x: float) -> Detections:
    return Detections(np.array([[x, 100.0, x + 6, 106]], np.float32), np.array([0.9], np.float32),
                      np.zeros(1, np.int64))


def test_a_drone_on_a_shaking_camera_keeps_one_track_only_with_compensation():
    offsets = [0, 25, -5, 30, 0, 28, -3, 27]  # the camera shakes: a still 6 px drone jumps 25-35 px a frame
    ids = {}
    for compensated in (False, True):
        tracker = ByteTracker.for_threshold(0.5)
        ids[compensated] = []
        for k, offset in enumerate(offsets):
            warp = np.array([[1.0, 0, offset - offsets[k - 1]], [0, 1.0, 0]]) if k and compensated else None
            _, track_ids = tracker.update(_drone(200.0 + offset), k, warp=warp)
            ids[compensated].extend(track_ids.tolist())
    assert ids[True] == [1] * len(offsets)
    assert ids[False].count(1) < len(offsets) - 2  # uncompensated, each jump leaves the track behind


def test_the_tracker_estimates_the_motion_from_the_frames_it_is_given():
    scene = _scene(256, 320, seed=1)
    tracker = ByteTracker.for_threshold(0.5, camera_motion=True)
    seen = []
    for k, offset in enumerate([0, 25, -5, 30, 0, 28]):
        _, track_ids = tracker.update(_drone(150.0 + offset), k, image=_shifted(scene, offset, 0))
        seen.extend(track_ids.tolist())
    assert seen == [1] * 6


def test_detect_refuses_camera_motion_without_tracking(tmp_path, capsys):
    assert main(["detect", str(tmp_path), "--camera-motion"]) == 2
    assert "--camera-motion compensates tracks: it needs --track" in capsys.readouterr().err
