"""Importing official YOLOv5 checkpoints: parity with the YOLOv5 code, and refusing malicious pickles."""

import os
import sys

import pytest
import torch

from transvisdrone.cli import main
from transvisdrone.errors import WeightsError
from transvisdrone.inference.postprocess import decode_predictions
from transvisdrone.inference.raw_decoding import raw_decoder
from transvisdrone.weights.format import model_from_weights
from transvisdrone.weights.yolov5 import convert_yolov5


def _yolov5_checkpoint(tmp_path, yaml_name: str, nc: int):
    """A checkpoint written by the real YOLOv5 code, the way its releases are saved (fp16 model)."""
    yolo = pytest.importorskip("yolov5.models.yolo", reason="the test-only `yolov5` package is not installed")
    import yolov5

    yaml_path = os.path.join(os.path.dirname(yolov5.__file__), "models", yaml_name)
    torch.manual_seed(0)
    model = yolo.Model(yaml_path, nc=nc)
    for m in model.modules():  # give BatchNorm non-trivial statistics
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.1, 0.1)
            m.running_var.uniform_(0.5, 1.5)
    path = tmp_path / "yolov5.pt"
    torch.save({"epoch": -1, "best_fitness": None, "model": model.half(), "ema": None, "updates": None,
                "optimizer": None, "date": "2022-11-22"}, path)
    return path, model.float().eval()


@pytest.mark.parametrize("yaml_name,nc", [("yolov5n.yaml", 1), ("yolov5s.yaml", 3)])
def test_converted_weights_match_yolov5_decoded_predictions(tmp_path, yaml_name, nc):
    path, reference = _yolov5_checkpoint(tmp_path, yaml_name, nc)
    out = tmp_path / "converted.safetensors"
    assert main(["convert-yolov5", str(path), str(out)]) == 0
    model = model_from_weights(out).eval()
    assert sum(p.numel() for p in model.parameters()) == sum(p.numel() for p in reference.parameters())
    x = torch.rand(2, 3, 192, 256)
    with torch.no_grad():
        expected = reference(x)[0]
        ours = decode_predictions(model(x[:, None]), raw_decoder(model.cfg))
    torch.testing.assert_close(ours, expected, atol=1e-4, rtol=1e-4)


def test_converted_weights_seed_a_five_frame_model(tmp_path):
    path, _ = _yolov5_checkpoint(tmp_path, "yolov5n.yaml", 1)
    out = tmp_path / "t5.safetensors"
    assert main(["convert-yolov5", str(path), str(out), "--frames", "5"]) == 0
    model = model_from_weights(out)
    assert model.cfg.num_frames == 5 and model.temporal is not None


class _Exploit:
    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_refuses_a_pickle_that_would_run_code(tmp_path):
    marker = tmp_path / "pwned"
    exploit = _Exploit()
    exploit.marker = marker
    path = tmp_path / "evil.pt"
    torch.save({"model": exploit}, path)
    with pytest.raises(WeightsError, match=r"evil.pt: refusing global (posix|os|nt)\.system"):
        convert_yolov5(path)
    assert not marker.exists()
    assert main(["convert-yolov5", str(path), str(tmp_path / "out.safetensors")]) == 2
    assert not marker.exists()


def test_corrupt_and_foreign_checkpoints_are_named(tmp_path):
    truncated = tmp_path / "trunc.pt"
    torch.save({"model": torch.zeros(1000)}, tmp_path / "full.pt")
    truncated.write_bytes((tmp_path / "full.pt").read_bytes()[:300])
    with pytest.raises(WeightsError, match=r"trunc.pt: not a zip-format PyTorch checkpoint \(corrupt or truncated"):
        convert_yolov5(truncated)
    with pytest.raises(WeightsError, match="full.pt: not a YOLOv5 checkpoint"):
        convert_yolov5(tmp_path / "full.pt")
    with pytest.raises(WeightsError, match="not found"):
        convert_yolov5(tmp_path / "nope.pt")


@pytest.mark.skipif(sys.platform == "win32", reason="posix paths")
def test_convert_cli_reports_missing_file(tmp_path, capsys):
    assert main(["convert-yolov5", str(tmp_path / "none.pt"), str(tmp_path / "o.safetensors")]) == 2
    assert "none.pt: checkpoint not found" in capsys.readouterr().err
