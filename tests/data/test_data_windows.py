"""Native-scale training windows, letterbox and mosaic without upscaling, and evaluation at each
video's own resolution."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from transvisdrone.api import Detector
from transvisdrone.config import ModelConfig
from transvisdrone.data.clips import Clip
from transvisdrone.data.config import AugmentConfig, DataConfig
from transvisdrone.data.dataset import build_dataset
from transvisdrone.data.letterbox import letterbox_params
from transvisdrone.data.mosaic import mosaic_frame
from transvisdrone.data.windows import draw_window, window_clip
from transvisdrone.engine.evaluation import eval_settings, evaluate_videos
from transvisdrone.models import build_model


def test_a_window_holds_the_box_wherever_it_is_drawn() -> None:
    box = np.array([[400, 300, 420, 315]], np.float32)
    windows = {draw_window((512, 640), box, 320, np.random.default_rng(seed)) for seed in range(40)}
    for x1, y1, x2, y2 in windows:
        assert (x2 - x1, y2 - y1) == (320, 320)
        assert x1 <= 400 and 420 <= x2 and y1 <= 300 and 315 <= y2
    assert len({w[0] for w in windows}) > 5 and len({w[1] for w in windows}) > 5  # placed at random
    assert min(w[0] for w in windows) >= 100 and max(w[0] for w in windows) <= 320


def test_without_boxes_a_window_goes_anywhere_and_a_small_frame_is_used_whole() -> None:
    empty = np.zeros((0, 4), np.float32)
    starts = [draw_window((512, 640), empty, 320, np.random.default_rng(s))[0] for s in range(60)]
    assert min(starts) < 60 and max(starts) > 260
    assert draw_window((256, 320), np.array([[5, 5, 9, 9]], np.float32), 320,
                       np.random.default_rng(0)) == (0, 0, 320, 256)
    # a box wider than the window: any window, still inside the frame
    x1, _, x2, _ = draw_window((100, 640), np.array([[10, 10, 600, 20]], np.float32), 320, np.random.default_rng(1))
    assert 0 <= x1 and x2 <= 640 and x2 - x1 == 320


def test_window_clip_moves_clips_and_drops_boxes() -> None:
    frame = np.arange(100 * 200 * 3, dtype=np.uint32).reshape(100, 200, 3).astype(np.uint8)
    boxes = np.array([[60, 20, 80, 40], [95, 50, 130, 60], [0, 0, 10, 10]], np.float32)
    clip = Clip([frame, frame], [boxes, boxes[:1]], [np.array([0, 0, 0]), np.array([0])])
    out = window_clip(clip, (50, 10, 100, 90))
    assert out.frames[0].shape == (80, 50, 3) and np.array_equal(out.frames[1], frame[10:90, 50:100])
    assert np.allclose(out.boxes[0], [[10, 10, 30, 30], [45, 40, 50, 50]])  # the third lies outside
    assert np.allclose(out.boxes[1], [[10, 10, 30, 30]]) and out.classes[0].tolist() == [0, 0]


def test_letterbox_and_mosaic_without_scaleup_keep_a_small_frame_at_its_size() -> None:
    box = letterbox_params((256, 320), 640, square=False, scaleup=False)
    assert box.scale == 1.0 and box.input_size == (256, 320)
    assert letterbox_params((512, 640), 320, scaleup=False).scale == 0.5  # shrinking still happens
    assert letterbox_params((256, 320), 640, square=False).scale == 2.0
    frame = np.full((40, 60, 3), 200, np.uint8)
    frames = [frame] * 4
    boxes = [np.array([[10, 10, 30, 20]], np.float32)] * 4
    classes = [np.array([0])] * 4
    _, up, _ = mosaic_frame(frames, boxes, classes, (64, 64), 64)
    _, kept, _ = mosaic_frame(frames, boxes, classes, (64, 64), 64, scaleup=False)
    assert np.allclose(kept[:, 2] - kept[:, 0], 20) and np.allclose(up[:, 2] - up[:, 0], 20 * 64 / 60)


def _large_still(still_scene, root: Path) -> Path:
    """Identical 192x256 frames with one 30x20 px box."""
    return still_scene(root, size=(192, 256), box=(180, 130, 210, 150), name="large")


def test_native_windows_show_the_drone_at_its_own_size(tmp_path: Path, still_scene) -> None:
    data = _large_still(still_scene, tmp_path)
    sizes = {}
    for native in (False, True):
        cfg = DataConfig(img_size=128, cache_dir=str(tmp_path / "cache"), native_windows=native,
                         augment=AugmentConfig.off())
        sample = build_dataset(data, "train", cfg, train=True, num_frames=3)[0]
        assert sample.clip.shape == (3, 3, 128, 128)
        last = sample.targets[sample.targets[:, 0] == 2]
        sizes[native] = (last[0, 4:] * 128).tolist()
        x, y = (last[0, 2:4] * 128).round().int().tolist()
        assert sample.clip[2, :, y, x].tolist() == [250, 250, 250]  # the box lies on the drone
    assert np.allclose(sizes[True], [30, 20]) and np.allclose(sizes[False], [15, 10])


class _InputSizes(torch.nn.Module):
    """Wraps a model's `extract`, recording the input sizes it sees."""

    def __init__(self, model: torch.nn.Module) -> None:
        super().__init__()
        self.model, self.seen = model, set()

    def __getattr__(self, name: str) -> object:
        try:
            return super().__getattr__(name)
        except AttributeError:
            return getattr(self.model, name)

    def extract(self, batch: torch.Tensor) -> list[torch.Tensor]:
        self.seen.add(tuple(batch.shape[-2:]))
        return self.model.extract(batch)


def test_native_evaluation_runs_each_video_at_its_own_resolution(tmp_path: Path, still_scene) -> None:
    data = _large_still(still_scene, tmp_path)
    videos = build_dataset(data, "train", DataConfig(img_size=64, cache_dir=None), train=False, num_frames=2).videos
    model = build_model(ModelConfig.preset("n", num_frames=2, width_multiple=0.125)).eval()
    for native, expected in ((False, (64, 64)), (True, (192, 256))):
        spy = _InputSizes(model)
        detector = Detector(model, torch.device("cpu"))
        detector.model = spy
        result = evaluate_videos(detector, videos, 3, eval_settings(img_size=None if native else 64), progress=False)
        assert spy.seen == {expected} and len(result.truths) == 2
