"""Shared fixtures: a small synthetic Dogfight-format dataset, the location of the real data, and a
tiny model that detects something."""

from __future__ import annotations

import os
import signal

# As the command line does (transvisdrone.threads): idle OpenMP threads sleep rather than spin, so the
# suite slows in proportion when other work shares the cores instead of stalling. Set before torch loads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from collections.abc import Callable, Iterator  # noqa: E402
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from transvisdrone.config import ModelConfig
from transvisdrone.data.synthetic import SynthConfig, write_synthetic
from transvisdrone.models import build_model


@pytest.fixture(autouse=True, scope="module")
def _default_sigchld() -> Iterator[None]:
    """Each test module starts and ends with SIGCHLD's default action. A multi-worker DataLoader leaves
    PyTorch's SIGCHLD handler installed for the life of the process (it checks its workers whenever any
    child exits); after the data tests had left it and the export tests had run onnxruntime and OpenVINO
    in the same process, the next child process's exit crashed the test process (SIGSEGV)."""
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    yield
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)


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


def _write_still_scene(root: Path, size: tuple[int, int] = (96, 128), box: tuple[int, int, int, int] = (40, 30, 70, 50),
                       name: str = "still", frames: int = 6) -> Path:
    """A frame folder `root/name` of identical grey frames of `size` (h, w), each with one bright
    box (x1, y1, x2, y2) labelled on every frame (a still scene), and its data YAML `root/data.yaml`."""
    folder = root / name
    folder.mkdir(parents=True)
    frame = np.full((*size, 3), 80, np.uint8)
    x1, y1, x2, y2 = box
    frame[y1:y2, x1:x2] = 250
    for i in range(frames):
        cv2.imwrite(str(folder / f"{i:04d}.png"), frame)
    (root / f"{name}.txt").write_text("".join(f"{i},1,{x1},{y1},{x2},{y2}\n" for i in range(frames)))
    (root / "data.yaml").write_text(f"format: dogfight\nroot: .\nnames: [drone]\ntrain: [{name}]\n")
    return root / "data.yaml"


@pytest.fixture
def still_scene() -> Callable[..., Path]:
    """Writes a still-scene dataset: `still_scene(root, size=(h, w), box=(x1, y1, x2, y2), name=...)`."""
    return _write_still_scene
