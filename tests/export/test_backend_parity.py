"""Every deployment backend gives PyTorch's detections on a real clip, verifier included, through the whole
`detect` path (source, letterbox, streaming parts, decode, verifier, writer), or refuses frames it cannot run.

Tolerance: detections are matched one to one by class; a matched pair's fused scores differ by at most
`SCORE_TOL` and its boxes by at most `BOX_TOL` source pixels. A detection within `SCORE_TOL` of the threshold
may be missing from the other run (a difference of 1e-5 in the raw outputs can move it across).

OpenVINO runs the same ONNX export as onnxruntime, compiled with f32 inference precision, and holds the same
tolerance: its raw outputs differ from PyTorch's by about 1e-6, as onnxruntime's do.

To add a backend, add an entry to `EXPORTS`: its `detect --backend` name and a function writing its export of
the shipped weights for frames of a given size.
"""

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from transvisdrone.cli import main

SCORE_TOL = 1e-4
BOX_TOL = 0.05
CONF = 0.05
FRAMES = 8
CLIP = Path("svanstrom") / "visible" / "V_DRONE_001.mp4"  # 640x512: PyTorch runs it at 320x256, not 320x320
TILE_SCALE = 1  # the clip at scale 1: 3x2 tiles of 320x320, whose parts the export also writes


def _onnx_export(out: Path, frame_size: str) -> Path:
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    assert main(["export", "--frame-size", frame_size, "--tile-scale", str(TILE_SCALE), "--out", str(out)]) == 0
    return out


def _openvino_export(out: Path, frame_size: str) -> Path:
    pytest.importorskip("openvino")
    return _onnx_export(out, frame_size)


EXPORTS: dict[str, Callable[[Path, str], Path]] = {"onnxruntime": _onnx_export, "openvino": _openvino_export}


@pytest.fixture(scope="module")
def clip(shared_data: Path) -> Path:
    video = shared_data / CLIP
    if not video.exists():
        pytest.skip(f"real data not found: {video}")
    return video


@pytest.fixture(scope="module", params=sorted(EXPORTS))
def export(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """(backend name, its export of the shipped weights and verifier for 640x512 frames, with tile parts for
    those frames at `TILE_SCALE`)."""
    return request.param, EXPORTS[request.param](tmp_path_factory.mktemp(request.param), "640x512")


def _detect(video: Path, out: Path, *extra: str) -> list[dict]:
    assert main(["detect", str(video), "--conf", str(CONF), "--max-frames", str(FRAMES), "--out", str(out),
                 "--no-progress", *extra]) == 0
    return [json.loads(line) for line in (out / f"{video.stem}.jsonl").read_text().splitlines()]


def _assert_same_detections(got: list[dict], ref: list[dict]) -> int:
    """Every detection clear of the threshold has a twin (class, score, box) in the other run; returns the
    number of matched detections."""
    assert [e["frame"] for e in got] == [e["frame"] for e in ref]
    matched = 0
    for g, r in zip(got, ref, strict=True):
        for a, b in ((g, r), (r, g)):
            for box, score, cls in zip(a["boxes_xyxy"], a["scores"], a["classes"], strict=True):
                twins = [abs(score - s) <= SCORE_TOL and np.abs(np.subtract(box, bb)).max() <= BOX_TOL
                         for bb, s, c in zip(b["boxes_xyxy"], b["scores"], b["classes"], strict=True) if c == cls]
                assert any(twins) or score < CONF + SCORE_TOL, f"frame {a['frame']}: {score} {box} has no twin"
                matched += any(twins)
    return matched // 2


def test_backend_gives_pytorchs_detections_on_a_real_clip_with_and_without_the_verifier(export, clip, tmp_path,
                                                                                          capsys):
    name, folder = export
    checked = _detect(clip, tmp_path / "torch")
    assert ("backend torch, input 320x256 (320 px), tiling at scale 2: frames fit one tile, verifier "
            "transvisdrone-n-t5-svanstrom-verifier") in capsys.readouterr().out  # colour 640x512 at scale 2: whole
    got = _detect(clip, tmp_path / name, "--backend", name, "--weights", str(folder))
    assert (f"backend {name}, input 320x256 (320 px), tiling at scale 2: frames fit one tile, verifier "
            "transvisdrone-n-t5-svanstrom-verifier") in capsys.readouterr().out  # the export records the scales
    assert _assert_same_detections(got, checked) >= FRAMES  # the clip has a drone scored in most frames
    alone = _detect(clip, tmp_path / f"{name}-alone", "--backend", name, "--weights", str(folder), "--no-verifier")
    assert "no verifier" in capsys.readouterr().out
    _assert_same_detections(alone, _detect(clip, tmp_path / "torch-alone", "--no-verifier"))
    # the verifier ran: it lowered scores
    assert sum(map(len, (e["scores"] for e in alone))) > 0
    assert max(s for e in checked for s in e["scores"]) < max(s for e in alone for s in e["scores"])


def test_backend_tiles_as_pytorch_does_on_the_tile_parts_it_was_exported_with(export, clip, tmp_path, capsys):
    name, folder = export
    checked = _detect(clip, tmp_path / "torch", "--tile-scale", str(TILE_SCALE))
    assert "tiles 3x2 at scale 1 (+ the whole frame)" in capsys.readouterr().out
    got = _detect(clip, tmp_path / name, "--backend", name, "--weights", str(folder), "--tile-scale", str(TILE_SCALE))
    assert f"backend {name}, input 320x256 (320 px), tiles 3x2 at scale 1 (+ the whole frame)" \
        in capsys.readouterr().out
    assert _assert_same_detections(got, checked) >= FRAMES
    # tiles of a shape the export has no parts for: refused at the first frame, saying which export to run
    assert main(["detect", str(clip), "--backend", name, "--weights", str(folder), "--tile-scale", "1.8",
                 "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "at scale 1.8, 640x512 frames run as 2x1 tiles of 320x284" in err
    assert "export with --frame-size 640x512 --tile-scale 1.8" in err
    assert not (tmp_path / "o" / f"{clip.stem}.jsonl").exists()


def test_backend_refuses_frames_its_export_was_not_made_for_before_writing(export, clip, tmp_path, capsys):
    import cv2

    name, folder = export
    square = tmp_path / "square"
    square.mkdir()
    cv2.imwrite(str(square / "0001.png"), np.zeros((320, 320, 3), np.uint8))
    assert main(["detect", str(square), "--backend", name, "--weights", str(folder), "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "320x320 frames run at a 320x320 input" in err and "export with --frame-size 320x320" in err
    assert not (tmp_path / "o").exists()
    for flag in (["--cache-layers"], ["--augment"]):
        assert main(["detect", str(clip), "--backend", name, "--weights", str(folder), *flag]) == 2
        assert f"{flag[0]} runs on --backend torch only" in capsys.readouterr().err
    assert main(["detect", str(clip), "--backend", name, "--weights", str(folder), "--img", "640"]) == 2
    assert "this export runs at 320 px; --img 640 needs an export at that size" in capsys.readouterr().err
