"""The YOLO loss: it falls when fitting a batch, frame weighting, parity with YOLOv5's ComputeLoss."""

import os

import pytest
import torch

from transvisdrone.config import ModelConfig, TemporalConfig
from transvisdrone.loss import LossConfig, YoloLoss
from transvisdrone.models import build_model

TARGETS = torch.tensor([[0, 0, 0.5, 0.5, 0.2, 0.2], [2, 0, 0.3, 0.4, 0.1, 0.15], [5, 0, 0.7, 0.7, 0.3, 0.2]])


def test_a_few_steps_on_one_batch_lower_the_loss():
    torch.manual_seed(0)
    cfg = ModelConfig.preset("n", num_frames=3, width_multiple=0.125, temporal=TemporalConfig(drop_path=0.0))
    model = build_model(cfg).train()
    loss_fn = YoloLoss(model.head.anchors, model.strides, 1, 3, 64)
    clips = torch.rand(2, 3, 3, 64, 64)
    optimizer = torch.optim.Adam(model.parameters(), 1e-2)
    losses = []
    for _ in range(40):
        loss, parts = loss_fn(model(clips), TARGETS)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert parts.shape == (3,) and parts[2] == 0  # one class: no class loss
    assert sum(losses[-3:]) / 3 < 0.8 * sum(losses[:3]) / 3


def test_frames_without_targets_give_only_objectness_and_key_frame_weighting():
    torch.manual_seed(0)
    model = build_model(ModelConfig.preset("n", num_frames=3, width_multiple=0.125)).eval()
    raw = model(torch.rand(2, 3, 3, 64, 64))
    _, parts = YoloLoss(model.head.anchors, model.strides, 1, 3, 64)(raw, torch.zeros(0, 6))
    assert parts[0] == 0 and parts[1] > 0
    only_key = YoloLoss(model.head.anchors, model.strides, 1, 3, 64, LossConfig(key_frame_only=True))
    key_targets = TARGETS[TARGETS[:, 0] % 3 == 2]
    other_targets = TARGETS[TARGETS[:, 0] % 3 != 2]
    assert only_key(raw, other_targets)[1][0] == 0  # box loss ignores targets outside the key frames
    assert only_key(raw, key_targets)[1][0] > 0
    weights = only_key.frame_weights(6, torch.device("cpu"))
    assert weights.tolist() == [0, 0, 3, 0, 0, 3]


def test_matches_yolov5_compute_loss_for_single_frames():
    yolo = pytest.importorskip("yolov5.models.yolo", reason="the test-only `yolov5` package is not installed")
    import yolov5
    from yolov5.utils.loss import ComputeLoss

    torch.manual_seed(0)
    reference = yolo.Model(os.path.join(os.path.dirname(yolov5.__file__), "models", "yolov5n.yaml"), nc=3)
    levels, img = 3, 128
    reference.hyp = {"box": 0.05 * 3 / levels, "cls": 0.5 * 3 / 80 * 3 / levels, "obj": (img / 640) ** 2 * 3 / levels,
                     "cls_pw": 1.0, "obj_pw": 1.0, "fl_gamma": 0.0, "anchor_t": 4.0, "label_smoothing": 0.0}
    ours = YoloLoss(torch.tensor([[10, 13, 16, 30, 33, 23], [30, 61, 62, 45, 59, 119],
                                  [116, 90, 156, 198, 373, 326]], dtype=torch.float32).view(3, 3, 2),
                    (8, 16, 32), num_classes=3, num_frames=1, img_size=img)
    targets = torch.tensor([[0, 1, 0.5, 0.5, 0.2, 0.3], [0, 2, 0.21, 0.33, 0.05, 0.04], [1, 0, 0.8, 0.6, 0.5, 0.4],
                            [3, 2, 0.1, 0.9, 0.15, 0.1]])
    raw = [torch.randn(4, 3, img // s, img // s, 8) for s in (8, 16, 32)]
    expected_total, expected_parts = ComputeLoss(reference)(raw, targets)
    total, parts = ours([r[:, None] for r in raw], targets)
    torch.testing.assert_close(parts, expected_parts, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(total, expected_total.squeeze(), rtol=1e-4, atol=1e-6)
