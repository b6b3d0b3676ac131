"""The anchor-free head as a model option: output shapes, the class prior at initialisation, gradients,
and the config check."""

import json

import pytest
import torch

from transvisdrone.config import ModelConfig
from transvisdrone.errors import ConfigError
from transvisdrone.models import build_model
from transvisdrone.models.anchor_free_head import AnchorFreeHead
from transvisdrone.models.head import DetectHead
from transvisdrone.ops import DFL_BINS


def tiny(num_frames: int = 2, **kw) -> ModelConfig:
    return ModelConfig.preset("n", num_frames=num_frames, width_multiple=0.125, head="anchor_free", **kw)


def test_outputs_one_prediction_per_cell_with_bins_and_classes():
    model = build_model(tiny(num_frames=2, p2=True, num_classes=3)).eval()
    assert isinstance(model.head, AnchorFreeHead)
    with torch.no_grad():
        outs = model(torch.rand(2, 2, 3, 64, 64))
    k = 4 * DFL_BINS + 3
    assert [tuple(o.shape) for o in outs] == [(2, 2, 1, 16, 16, k), (2, 2, 1, 8, 8, k), (2, 2, 1, 4, 4, k),
                                             (2, 2, 1, 2, 2, k)]


def test_single_frame_model_has_no_temporal_blocks_and_the_default_head_stays_yolov5():
    assert build_model(tiny(num_frames=1)).temporal is None
    assert isinstance(build_model(ModelConfig.preset("n", num_frames=1)).head, DetectHead)
    assert ModelConfig.preset("n").head == "yolov5"


def test_class_scores_start_at_the_per_level_prior_and_distributions_uniform():
    model = build_model(tiny(num_frames=1))
    for conv, box, stride in zip(model.head.cls_preds, model.head.box_preds, model.strides, strict=True):
        prior = 8 / (640 / stride) ** 2
        torch.testing.assert_close(conv.bias.sigmoid(), torch.full_like(conv.bias, prior))
        assert box.bias.abs().max() == 0


def test_gradients_are_finite_everywhere():
    model = build_model(tiny()).train()
    outs = model(torch.rand(2, 2, 3, 64, 64))
    sum(o.square().mean() for o in outs).backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.parameters())


@pytest.mark.parametrize("head", ["anchorfree", "", 1, None])
def test_unknown_heads_are_refused(head):
    with pytest.raises(ConfigError, match="head must be one of yolov5, anchor_free"):
        ModelConfig.preset("n", head=head)
    with pytest.raises(ConfigError, match="head must be one of"):
        ModelConfig.from_json(json.dumps({"scale": "n", "head": head}))
