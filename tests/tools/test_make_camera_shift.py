"""tools/make_camera_shift.py: the shifted split is twice the size, its boxes twice the source's inside the
frame, it loads as a data YAML, and the same seed gives the same labels and settings."""

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest

from transvisdrone.data.cache import is_grey
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.sources import load_split

SCRIPT = Path(__file__).resolve().parents[2] / "tools" / "make_camera_shift.py"
W, H, FRAMES = 80, 64, 8


def load_script():
    spec = importlib.util.spec_from_file_location("make_camera_shift", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


shift = load_script()


def _write_video(path: Path, grey: bool) -> None:
    """FRAMES frames of a W x H gradient with a bright square moving right (grey or coloured)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, (W, H),
                             [cv2.VIDEOWRITER_PROP_IS_COLOR, int(not grey)])
    for k in range(FRAMES):
        frame = np.tile(np.linspace(40, 160, W, dtype=np.uint8), (H, 1))[..., None].repeat(3, 2)
        frame[10:20, 5 + 2 * k:15 + 2 * k] = 250
        if not grey:
            frame[..., 2] //= 2
        writer.write(frame[..., 0] if grey else frame)
    writer.release()


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Data YAML of a grey and a colour video with boxes (one reaching past the right border) and a negative."""
    root = tmp_path_factory.mktemp("source")
    _write_video(root / "ir" / "thermal.mp4", grey=True)
    _write_video(root / "visible" / "colour.mp4", grey=False)
    _write_video(root / "visible" / "negative.mp4", grey=False)
    lines = [f"{k},1,{5 + 2 * k},10,{15 + 2 * k},20" for k in range(0, FRAMES, 2)] + ["3,2,6,10,16,20,70,30,85,40"]
    for name in ("ir/thermal.txt", "visible/colour.txt"):
        (root / name).write_text("\n".join(lines) + "\n")
    (root / "visible" / "negative.txt").write_text("")
    (root / "data.yaml").write_text("format: dogfight\nroot: .\nnames: [drone]\ntrain: [visible/colour.mp4]\n"
                                    "test: [ir/thermal.mp4, 'visible/*.mp4']\n")
    return root / "data.yaml"


@pytest.fixture(scope="module")
def built(source: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("shifted")
    assert shift.main(["--data", str(source), "--split", "test", "--out", str(out), "--seed", "3"]) == 0
    return out


def test_the_shifted_split_loads_with_frames_and_boxes_twice_the_source(source: Path, built: Path) -> None:
    before = {v.name: v for v in load_split(load_dataset_spec(source), "test")}
    spec = load_dataset_spec(built / "data.yaml")
    assert spec.root == built.resolve() and spec.names == ["drone"]
    after = {v.name: v for v in load_split(spec, "test")}
    assert sorted(after) == sorted(before) == ["ir/thermal", "visible/colour", "visible/negative"]
    for name, video in after.items():
        assert video.frame_size == (2 * H, 2 * W) and video.num_frames == before[name].num_frames == FRAMES
        assert video.frame(0).shape == (2 * H, 2 * W, 3)
        assert video.labels.num_clipped == 0  # written inside the frame already
        assert sorted(video.labels.boxes) == sorted(f for f, b in before[name].labels.boxes.items() if len(b))
        for k in range(FRAMES):
            boxes = video.boxes(k)[0]
            np.testing.assert_array_equal(boxes, 2 * before[name].boxes(k)[0])
            assert (boxes[:, [0, 2]] <= 2 * W).all() and (boxes[:, [1, 3]] <= 2 * H).all() and (boxes >= 0).all()
    assert after["ir/thermal"].boxes(3)[0][1].tolist() == [140, 60, 160, 80]  # clipped at the right border
    assert after["visible/negative"].labels.num_boxes == 0 and after["visible/negative"].labels.rest_labelled
    assert is_grey(after["ir/thermal"].frame(2)) and not is_grey(after["visible/colour"].frame(2))


def test_the_same_seed_gives_the_same_labels_and_settings(source: Path, built: Path, tmp_path: Path) -> None:
    again, other = tmp_path / "again", tmp_path / "other"
    assert shift.main(["--data", str(source), "--split", "test", "--out", str(again), "--seed", "3"]) == 0
    assert shift.main(["--data", str(source), "--split", "test", "--out", str(other), "--seed", "4"]) == 0
    for name in ("ir/thermal.txt", "visible/colour.txt", "visible/negative.txt", "shift.json", "data.yaml"):
        assert (again / name).read_bytes() == (built / name).read_bytes(), name
    assert (other / "ir/thermal.txt").read_bytes() == (built / "ir/thermal.txt").read_bytes()
    assert (other / "shift.json").read_text() != (built / "shift.json").read_text()


def test_limit_builds_the_first_videos_and_prints_progress(source: Path, tmp_path: Path, capsys) -> None:
    assert shift.main(["--data", str(source), "--split", "test", "--out", str(tmp_path), "--limit", "1"]) == 0
    assert "[1/1] ir/thermal: 8 frames" in capsys.readouterr().out
    assert [v.name for v in load_split(load_dataset_spec(tmp_path / "data.yaml"), "test")] == ["ir/thermal"]
    assert not (tmp_path / "visible").exists()


@pytest.mark.parametrize("problem", ["missing yaml", "no such split", "unwritable out"])
def test_bad_input_is_one_line_and_exit_code_2(problem: str, source: Path, tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    data, split, out = str(source), "test", str(tmp_path / "out")
    if problem == "missing yaml":
        data = str(tmp_path / "nothing.yaml")
    elif problem == "no such split":
        split = "val"
    else:
        out = str(blocker / "out")
    assert shift.main(["--data", data, "--split", split, "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.startswith("make_camera_shift: error: ") and err.count("\n") == 1
    assert {"missing yaml": "file not found", "no such split": "lists no videos",
            "unwritable out": "cannot write the output folder"}[problem] in err
