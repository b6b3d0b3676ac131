"""tools/make_high_resolution.py: each mosaic holds its videos side by side at their own size, losslessly,
with every tile's boxes moved by the tile's offset, and loads as a data YAML."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
from test_make_camera_shift import FRAMES, H, W, source  # noqa: F401 - `source` is the shared fixture

from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.sources import load_split

TOOLS = Path(__file__).resolve().parents[2] / "tools"


def load_script():
    sys.path.insert(0, str(TOOLS))  # the script imports its sibling make_camera_shift
    try:
        spec = importlib.util.spec_from_file_location("make_high_resolution", TOOLS / "make_high_resolution.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(TOOLS))


hires = load_script()


def test_mosaics_hold_every_video_at_its_own_size_losslessly_with_its_boxes(source, tmp_path):  # noqa: F811
    out = tmp_path / "hires"
    assert hires.main(["--data", str(source), "--split", "test", "--out", str(out), "--size", "160x64"]) == 0
    before = {v.name: v for v in load_split(load_dataset_spec(source), "test")}
    after = {v.name: v for v in load_split(load_dataset_spec(out / "data.yaml"), "test")}
    record = json.loads((out / "mosaics.json").read_text())["mosaics"]
    assert sorted(after) == sorted(record) == ["mosaic-160x64-2x1-000", "mosaic-160x64-2x1-001"]
    assert [record[name]["tiles"] for name in sorted(record)] == [["ir/thermal", "visible/colour"],
                                                                   ["visible/negative", "ir/thermal"]]
    for name, video in after.items():
        tiles = record[name]["tiles"]
        assert video.frame_size == (H, 2 * W) and video.num_frames == FRAMES
        for k in range(FRAMES):
            frame = video.frame(k)
            for i, tile in enumerate(tiles):
                np.testing.assert_array_equal(frame[:, i * W:(i + 1) * W], before[tile].frame(k))
            expected = [box + [i * W, 0, i * W, 0] for i, tile in enumerate(tiles) for box in before[tile].boxes(k)[0]]
            got = video.boxes(k)[0]
            assert sorted(map(tuple, got.tolist())) == sorted(map(tuple, np.array(expected).reshape(-1, 4).tolist()))
    assert after["mosaic-160x64-2x1-000"].boxes(3)[0].tolist()[1] == [70, 30, 80, 40]  # clipped to its tile


def test_two_cameras_whose_mosaics_have_one_size_get_names_of_their_own():
    thermal, visible = hires.mosaic_name((256, 320), (6, 4), 0), hires.mosaic_name((512, 640), (3, 2), 0)
    assert thermal == "mosaic-1920x1024-6x4-000" and visible == "mosaic-1920x1024-3x2-000"


def test_a_split_with_spans_is_refused_in_one_line(tmp_path, capsys):
    data = tmp_path / "data.yaml"
    data.write_text("format: dogfight\nroot: .\nnames: [drone]\ntest: [{path: a.mp4, span: [0.0, 0.5]}]\n")
    assert hires.main(["--data", str(data), "--split", "test", "--out", str(tmp_path / "out")]) == 2
    assert "must list whole labelled videos" in capsys.readouterr().err
