"""Shared fixtures: a small synthetic Dogfight-format dataset, the location of the real data, and a
tiny model that detects something."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from transvisdrone.config import ModelConfig
from transvisdrone.data.synthetic import SynthConfig, write_synthetic
from transvisdrone.models import build_model


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real data shared with the project, `../shared/data` (read in place, never copied)."""
    return Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def synth_yaml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Data YAML of 4 synthetic videos, 24 frames of 128x96 each (train 2, val 1, test 1)."""
    out = tmp_path_factory.mktemp("synth")
    return write_synthetic(out, SynthConfig(videos=4, frames=24, size=(128, 96), seed=7))


@pytest.fixture
def cache_dir(tmp_path: Path) -> str:
    """A fresh decoded-frame cache folder."""
    return str(tmp_path / "cache")


@pytest.fixture
def pos_neg_yaml(synth_yaml: Path, tmp_path: Path) -> Path:
    """Data YAML of two training videos: `pos` (synthetic, 24 boxed frames) and `neg` (its empty
    label file marks all 24 frames drone-free)."""
    (tmp_path / "pos.mp4").symlink_to(synth_yaml.parent / "synth_000.mp4")
    (tmp_path / "pos.txt").symlink_to(synth_yaml.parent / "synth_000.txt")
    (tmp_path / "neg.mp4").symlink_to(synth_yaml.parent / "synth_001.mp4")
    (tmp_path / "neg.txt").write_text("")
    (tmp_path / "data.yaml").write_text("format: dogfight\nroot: .\nnames: [drone]\ntrain: ['*.mp4']\n")
    return tmp_path / "data.yaml"


@pytest.fixture
def confident_model() -> torch.nn.Module:
    """A tiny fresh T = 3 model with its head scaled: a few detections per frame, scores far apart (no
    near-ties for NMS to break differently)."""
    torch.manual_seed(0)
    model = build_model(ModelConfig.preset("n", num_frames=3, width_multiple=0.125)).eval()
    with torch.no_grad():
        for conv in model.head.m:
            conv.weight.mul_(30)
    return model
