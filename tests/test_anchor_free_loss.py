"""The anchor-free head's loss: distribution focal loss values, target padding, empty frames and frame
weighting, and a tiny model that fits one synthetic clip and finds its box."""

import math

import pytest
import torch

from transvisdrone.anchor_free_loss import AnchorFreeLoss, distribution_focal_loss, pad_targets
from transvisdrone.config import ModelConfig, TemporalConfig
from transvisdrone.loss import LossConfig
from transvisdrone.models import build_model
from transvisdrone.ops import DFL_BINS, box_iou, cxcywh_to_xyxy, decode_anchor_free


def test_distribution_focal_loss_is_the_cross_entropy_with_the_two_nearest_bins():
    logits = torch.full((DFL_BINS,), -30.0)
    logits[2], logits[3] = math.log(0.7), math.log(0.3)
    loss = distribution_focal_loss(logits, torch.tensor(2.3))
    assert abs(float(loss) - -(0.7 * math.log(0.7) + 0.3 * math.log(0.3))) < 1e-5
    assert distribution_focal_loss(logits, torch.tensor(2.6)) > loss  # lowest where the split matches
    sharp = torch.full((DFL_BINS,), -30.0)
    sharp[5] = 0.0
    assert float(distribution_focal_loss(sharp, torch.tensor(5.0))) < 1e-6


def test_targets_are_grouped_per_image_in_pixels():
    targets = torch.tensor([[2, 0, 0.5, 0.5, 0.25, 0.5], [0, 1, 0.25, 0.25, 0.5, 0.5], [2, 1, 0.75, 0.5, 0.1, 0.1]])
    labels, boxes, valid = pad_targets(targets, 3, width=64, height=32)
    assert valid.tolist() == [[True, False], [False, False], [True, True]]
    assert labels[2].tolist() == [0, 1] and labels[0, 0] == 1
    torch.testing.assert_close(boxes[2, 0], torch.tensor([24.0, 8.0, 40.0, 24.0]))
    torch.testing.assert_close(boxes[0, 0], torch.tensor([0.0, 0.0, 32.0, 16.0]))


def tiny_model(num_frames: int) -> torch.nn.Module:
    torch.manual_seed(0)
    cfg = ModelConfig.preset("n", num_frames=num_frames, width_multiple=0.125, head="anchor_free",
                             temporal=TemporalConfig(drop_path=0.0))
    return build_model(cfg)


def test_frames_without_targets_give_only_class_loss_and_key_frames_weigh_as_configured():
    model = tiny_model(3).eval()
    raw = model(torch.rand(2, 3, 3, 64, 64))
    total, parts = AnchorFreeLoss(model.strides, 1, 3)(raw, torch.zeros(0, 6))
    assert parts[0] == 0 and parts[2] == 0 and parts[1] > 0 and torch.isfinite(total)
    only_key = AnchorFreeLoss(model.strides, 1, 3, LossConfig(key_frame_only=True))
    on_key = torch.tensor([[2, 0, 0.5, 0.5, 0.3, 0.3]])
    assert only_key(raw, on_key)[1][0] > 0
    assert only_key(raw, on_key + torch.tensor([[-1, 0, 0, 0, 0, 0]]))[1][0] == 0  # a box on frame 1 is ignored


@pytest.mark.parametrize("num_frames", [1, 2])
def test_a_tiny_model_fits_one_clip_and_finds_its_box(num_frames):
    model = tiny_model(num_frames).train()
    clip = torch.full((1, num_frames, 3, 64, 64), 0.3)
    clip[..., 20:40, 24:48] = 0.9  # a bright box, x 24..48, y 20..40 on every frame
    targets = torch.tensor([[t, 0, 36 / 64, 30 / 64, 24 / 64, 20 / 64] for t in range(num_frames)])
    loss_fn = AnchorFreeLoss(model.strides, 1, num_frames)
    optimizer = torch.optim.Adam(model.parameters(), 3e-3)
    losses = []
    for _ in range(40):
        loss, _ = loss_fn(model(clip), targets)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    # the class targets (the alignment metric) grow with the boxes' IoU, so the loss first rises
    assert sum(losses[-3:]) / 3 < 0.5 * max(losses)
    with torch.no_grad():  # the batch statistics of training: 40 steps leave BatchNorm's running ones behind
        pred = decode_anchor_free([r.flatten(0, 1) for r in model(clip)], model.strides)[-1]  # the last frame
    best = pred[pred[:, 5].argmax()]
    assert best[5] > 0.5
    assert box_iou(cxcywh_to_xyxy(best[None, :4]), torch.tensor([[24.0, 20.0, 48.0, 40.0]])) > 0.8
