"""`transvisdrone val` on an AOT dataset: aot_results.json and the `airborne` metrics."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from transvisdrone.cli import main
from transvisdrone.config import ModelConfig
from transvisdrone.models import build_model
from transvisdrone.weights.format import save_weights

AOT_KEYS = ("fppi", "hfar", "afdr", "edr", "edr_detection", "false_positives", "false_tracks", "encounters",
            "by_horizon", "min_score", "images", "flights", "sweep", "track_ids")
FRAMES = 4


def _entity(flight: str, frame: int, img: str, box: list[float] | None) -> dict[str, object]:
    entity: dict[str, object] = {"time": frame * 100_000_000, "flight_id": flight, "img_name": img,
                                 "blob": {"frame": frame, "range_distance_m": 120.0 if box else None}}
    if box is not None:
        entity.update({"id": "Airplane1", "bb": box, "labels": {"is_above_horizon": 1}})
    return entity


def _aot_dataset(root: Path) -> Path:
    """One flight of FRAMES 64x48 frames (frame numbers 1..4, the last without objects) + data YAML."""
    flight, entities = "flightA", []
    folder = root / "Images" / flight
    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for k in range(FRAMES):
        img = f"{1000 + k}{flight}.png"
        cv2.imwrite(str(folder / img), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
        entities.append(_entity(flight, k + 1, img, [10.0 + k, 12.0, 8.0, 6.0] if k < FRAMES - 1 else None))
    meta = {"fps": 10.0, "number_of_frames": FRAMES, "resolution": {"height": 48, "width": 64}}
    gt = {"metadata": {}, "samples": {flight: {"metadata": meta, "entities": entities},
                                      "flightB": {"metadata": meta, "entities": []}}}
    (root / "groundtruth.json").write_text(json.dumps(gt))
    yaml = root / "aot.yaml"
    yaml.write_text(f"format: aot\nroot: .\nnames: [airborne]\ntest: [{flight}]\n")
    return yaml


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("weights") / "tiny.safetensors"
    save_weights(build_model(ModelConfig.preset("n", num_frames=2, width_multiple=0.125)), path)
    return path


def _val(weights: Path, data: Path, out: Path, every: int = 1) -> dict:
    argv = ["val", "--weights", str(weights), "--data", str(data), "--img", "64", "--every", str(every),
            "--out", str(out), "--no-progress", "--cache-dir", str(out / "cache")]
    assert main(argv) == 0
    return json.loads((out / "metrics.json").read_text())


def test_val_aot_writes_results_and_airborne_metrics(tmp_path: Path, weights: Path) -> None:
    data = _aot_dataset(tmp_path / "aot")
    report = _val(weights, data, tmp_path / "run")
    results = json.loads((tmp_path / "run" / "aot_results.json").read_text())
    assert [r["img_name"] for r in results] == [f"{1000 + k}flightA.png" for k in range(FRAMES)]
    detections = [d for r in results for d in r["detections"]]
    assert detections, "a random tiny model at conf 0.001 still yields boxes"
    for d in detections:
        assert set(d) == {"n", "x", "y", "w", "h", "s", "track_id"} and d["n"] == "airborne"
        assert isinstance(d["track_id"], int)
    predictions = json.loads((tmp_path / "run" / "predictions.json").read_text())["frames"]
    first = next(p for p in predictions if p["frame"] == 0)
    x1, y1, x2, y2 = first["boxes_xyxy"][0]
    top = results[0]["detections"][0]
    assert top["x"] == pytest.approx((x1 + x2) / 2, abs=0.01) and top["y"] == pytest.approx((y1 + y2) / 2, abs=0.01)
    assert top["w"] == pytest.approx(x2 - x1, abs=0.01)
    airborne = report["airborne"]
    assert all(k in airborne for k in AOT_KEYS)
    assert airborne["images"] == FRAMES and airborne["flights"] == 1  # restricted to the scored images
    assert set(airborne["by_horizon"]) == {"below", "mixed", "above"}
    assert len(airborne["sweep"]) == 5 and "note" not in airborne
    assert airborne["detections"] >= 1  # the best-F1 threshold keeps its own detection


def test_val_without_aot_has_no_airborne(tmp_path: Path, weights: Path, synth_yaml: Path) -> None:
    report = _val(weights, synth_yaml, tmp_path / "run", every=8)
    assert "airborne" not in report
    assert not (tmp_path / "run" / "aot_results.json").exists()
