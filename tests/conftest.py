"""Shared fixtures: a small synthetic Dogfight-format dataset and the location of the real data."""

from __future__ import annotations

from pathlib import Path

import pytest

from transvisdrone.data.synthetic import SynthConfig, write_synthetic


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
