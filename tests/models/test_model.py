"""Model shapes, parameter counts, gradients and temporal mixing."""

import pytest
import torch

from transvisdrone.config import ModelConfig, TemporalConfig
from transvisdrone.errors import ConfigError
from transvisdrone.models import build_model

YOLOV5_PARAMS_ONE_CLASS = {"n": 1_765_270, "s": 7_022_326, "m": 20_871_318, "l": 46_138_294, "x": 86_217_814}


def tiny(num_frames: int = 3, **kw) -> ModelConfig:
    return ModelConfig.preset("n", num_frames=num_frames, width_multiple=0.125, **kw)


@pytest.mark.parametrize("scale", list(YOLOV5_PARAMS_ONE_CLASS))
def test_single_frame_model_has_yolov5_parameter_count(scale):
    model = build_model(ModelConfig.preset(scale, num_frames=1))
    assert model.temporal is None
    assert sum(p.numel() for p in model.parameters()) == YOLOV5_PARAMS_ONE_CLASS[scale]


@pytest.mark.parametrize("scale", ["n", "s", "m", "l", "x"])
def test_every_preset_gives_per_frame_outputs(scale):
    model = build_model(ModelConfig.preset(scale, num_frames=2)).eval()
    with torch.no_grad():
        outs = model(torch.rand(1, 2, 3, 64, 96))
    assert [tuple(o.shape) for o in outs] == [(1, 2, 3, 8, 12, 6), (1, 2, 3, 4, 6, 6), (1, 2, 3, 2, 3, 6)]


def test_p2_level_and_classes():
    model = build_model(tiny(num_frames=2, p2=True, num_classes=3)).eval()
    with torch.no_grad():
        outs = model(torch.rand(2, 2, 3, 64, 64))
    assert [tuple(o.shape) for o in outs] == [(2, 2, 3, 16, 16, 8), (2, 2, 3, 8, 8, 8), (2, 2, 3, 4, 4, 8),
                                             (2, 2, 3, 2, 2, 8)]


def test_temporal_block_settings_follow_the_paper():
    model = build_model(ModelConfig.preset("s", num_frames=5))
    assert len(model.temporal) == 3
    layers = model.temporal[0].layers
    assert len(layers) == 2
    w_msa, sw_msa = layers[0].attn, layers[1].attn
    assert w_msa.window_size == [5, 8, 8] and w_msa.shift_size == [0, 0, 0]
    assert sw_msa.shift_size == [0, 4, 4]
    assert [blk.layers[0].attn.num_heads for blk in model.temporal] == [2, 4, 8]  # C // 64 at s
    assert w_msa.qkv.bias is not None
    assert w_msa.relative_position_bias_table.requires_grad


def test_gradients_are_finite_everywhere():
    model = build_model(tiny()).train()
    outs = model(torch.rand(2, 3, 3, 64, 64))
    sum(o.float().square().mean() for o in outs).backward()
    grads = {n: p.grad for n, p in model.named_parameters()}
    assert all(g is not None and torch.isfinite(g).all() for g in grads.values())
    bias_tables = [g for n, g in grads.items() if "relative_position_bias_table" in n]
    assert bias_tables and all(g.abs().sum() > 0 for g in bias_tables)


def _frame_sensitivity(cfg: ModelConfig, changed: int) -> list[bool]:
    """For each frame of a clip, whether its outputs move when only frame `changed` is altered."""
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    clip = torch.rand(1, cfg.num_frames, 3, 64, 64)
    other = clip.clone()
    other[:, changed] = torch.rand_like(other[:, changed])
    with torch.no_grad():
        a, b = model(clip), model(other)
    return [any(not torch.equal(x[:, t], y[:, t]) for x, y in zip(a, b, strict=True)) for t in range(cfg.num_frames)]


def test_changing_one_frame_changes_other_frames_only_with_temporal_model():
    assert _frame_sensitivity(tiny(num_frames=3), changed=1) == [True, True, True]
    assert _frame_sensitivity(tiny(num_frames=1), changed=0) == [True]


def test_causal_model_never_lets_a_frame_see_later_frames():
    cfg = tiny(num_frames=4, temporal=TemporalConfig(causal=True))
    assert _frame_sensitivity(cfg, changed=2) == [False, False, True, True]
    assert _frame_sensitivity(cfg, changed=0) == [True, True, True, True]


def test_reduced_temporal_width_runs_and_is_smaller():
    full = build_model(ModelConfig.preset("n", num_frames=3))
    reduced = build_model(ModelConfig.preset("n", num_frames=3, temporal=TemporalConfig(temporal_dim=32)))
    count = lambda m: sum(p.numel() for p in m.temporal.parameters())  # noqa: E731
    assert count(reduced) < count(full)
    assert _frame_sensitivity(ModelConfig.preset("n", num_frames=3, width_multiple=0.125,
                                                 temporal=TemporalConfig(temporal_dim=16)), 0) == [True] * 3


def test_bad_inputs_and_configs_are_refused_clearly():
    model = build_model(tiny(num_frames=3))
    with pytest.raises(ValueError, match=r"\[B, 3, 3, H, W\]"):
        model(torch.rand(1, 2, 3, 64, 64))
    with pytest.raises(ValueError, match="multiples of 32"):
        model(torch.rand(1, 3, 3, 60, 64))
    with pytest.raises(ConfigError, match="scale"):
        ModelConfig.preset("q")
    with pytest.raises(ConfigError, match="num_frames"):
        ModelConfig.preset("n", num_frames=0)
    with pytest.raises(ConfigError, match="unknown ModelConfig key"):
        ModelConfig.from_json('{"scale": "n", "frames": 3}')
