"""The bounds every reader of a user's file applies: JSON nesting, number length and object density,
the expanded size of shared references (pickles, YAML aliases), `.npz` member checks, and the boxes
one frame of a predictions or AOT file may hold."""

from __future__ import annotations

import io
import json
import math
import zipfile

import numpy as np
import pytest

from transvisdrone.airborne.io import parse_groundtruth, parse_results
from transvisdrone.config import load_yaml
from transvisdrone.errors import ConfigError, DataError, InputLimitError
from transvisdrone.json_file import MAX_DEPTH, MAX_NUMBER_CHARS, parse_json
from transvisdrone.metrics.match import MAX_BOXES_PER_FRAME
from transvisdrone.npz_file import read_npz
from transvisdrone.object_bounds import check_expanded_size


def test_parse_json_keeps_documents_within_depth_and_number_length():
    assert len(json.dumps(parse_json("[" * MAX_DEPTH + "]" * MAX_DEPTH))) == 2 * MAX_DEPTH
    with pytest.raises(InputLimitError, match="nested more than"):
        parse_json("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))
    with pytest.raises(InputLimitError, match="nested more than"):
        parse_json("[" * 100_000 + "]" * 100_000)
    assert parse_json("1" * MAX_NUMBER_CHARS) == int("1" * MAX_NUMBER_CHARS)
    with pytest.raises(InputLimitError, match=f"a number of {MAX_NUMBER_CHARS + 1} characters"):
        parse_json("1" * (MAX_NUMBER_CHARS + 1))
    with pytest.raises(InputLimitError, match="a number of 5001 characters"):
        parse_json("[0." + "3" * 4999 + "]")


def test_parse_json_reads_nan_as_python_writes_it_and_names_the_place_of_a_syntax_error():
    assert math.isnan(parse_json('{"range": NaN}')["range"])
    with pytest.raises(InputLimitError, match=r"not valid JSON \(line 2, column 1"):
        parse_json('{"a": 1,\n}')


def test_parse_json_refuses_texts_that_would_parse_into_far_more_objects_than_their_size():
    frames = [{"video": "V", "frame": i, "boxes_xyxy": [], "scores": [], "classes": [], "gt_boxes_xyxy": [],
               "gt_classes": []} for i in range(50_000)]  # a predictions file of empty frames: legitimately dense
    assert len(parse_json(json.dumps({"frames": frames}))["frames"]) == 50_000
    with pytest.raises(InputLimitError, match="over 24 times the text"):
        parse_json("[" + ",".join(["{}"] * 10_000_000) + "]")


def test_shared_references_are_measured_as_the_tree_they_expand_to():
    leaf: list = [1, 2]
    for _ in range(30):  # 2**30 leaves when walked as a tree, 31 lists in memory
        leaf = [leaf, leaf]
    with pytest.raises(InputLimitError, match="expand to more than 1000 items"):
        check_expanded_size(leaf, 1000)
    betas = (0.9, 0.99)
    check_expanded_size({"param_groups": [{"betas": betas}, {"betas": betas}]}, 1000)  # light sharing is fine
    cycle: list = []
    cycle.append(cycle)
    with pytest.raises(InputLimitError, match="cycle"):
        check_expanded_size(cycle, 1000)


def test_yaml_aliases_that_multiply_are_refused(tmp_path):
    lines = ["a: &a [x, x, x, x, x, x, x, x, x]"]
    for previous, name in zip("abcdef", "bcdefg", strict=True):
        lines.append(f"{name}: &{name} [{', '.join([f'*{previous}'] * 9)}]")
    path = tmp_path / "laughs.yaml"
    path.write_text("\n".join([*lines, "names: *g"]))
    with pytest.raises(ConfigError, match="laughs.yaml: the file's objects expand to more than"):
        load_yaml(path)


def _npz(path, members: dict[str, bytes], method: int = zipfile.ZIP_STORED):
    with zipfile.ZipFile(path, "w", method) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return path


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=True)
    return buffer.getvalue()


def test_read_npz_checks_every_member_before_numpy_reads_it(tmp_path):
    good = _npz(tmp_path / "good.npz", {"a.npy": _npy(np.arange(6, dtype=np.int32))}, zipfile.ZIP_DEFLATED)
    np.testing.assert_array_equal(read_npz(good, ["a"], "test set")["a"], np.arange(6))
    objects = _npz(tmp_path / "objects.npz", {"a.npy": _npy(np.array([{"x": 1}], dtype=object))})
    with pytest.raises(DataError, match="objects.npz: array 'a.npy' has dtype object"):
        read_npz(objects, ["a"], "test set")
    short = _npz(tmp_path / "short.npz", {"a.npy": _npy(np.arange(6, dtype=np.int32))[:-8]})
    with pytest.raises(DataError, match=r"short.npz: array 'a.npy' claims shape \(6,\) of int32, which does not fit"):
        read_npz(short, ["a"], "test set")
    with pytest.raises(DataError, match="good.npz: not a test set \\(no array 'b'\\)"):
        read_npz(good, ["b"], "test set")
    many = _npz(tmp_path / "many.npz", {f"m{i}.npy": b"" for i in range(65)})
    with pytest.raises(DataError, match="over 64 members"):
        read_npz(many, ["m0"], "test set")


def test_aot_files_hold_at_most_max_boxes_per_frame_per_image():
    entity = {"time": 0, "img_name": "f1_0000.png", "bb": [100, 100, 30, 30], "blob": {"frame": 0},
              "labels": {"is_above_horizon": -1}}
    entities = [{**entity, "id": f"Airplane{i}"} for i in range(MAX_BOXES_PER_FRAME + 1)]
    with pytest.raises(DataError, match=f"image 'f1_0000.png' has over {MAX_BOXES_PER_FRAME} objects"):
        parse_groundtruth({"samples": {"f1": {"entities": entities}}})
    truth = parse_groundtruth({"samples": {"f1": {"entities": entities[:1]}}})
    detections = [{"x": 1, "y": 1, "w": 2, "h": 2, "s": 0.5, "track_id": i} for i in range(MAX_BOXES_PER_FRAME + 1)]
    with pytest.raises(DataError, match=f"has over {MAX_BOXES_PER_FRAME} detections"):
        parse_results([{"img_name": "f1_0000.png", "detections": detections}], truth)
