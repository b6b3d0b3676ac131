"""Every hostile input that ever broke an entry point, generated on the fly (nothing binary is committed).

`regression_cases` returns {case name: (kind, path)}, where kind names the entry points that read
it (`test_hostile_fuzz.KINDS`). The cases are an outside probe's inputs that claimed memory far
beyond their size or ended in a traceback, and the fuzzer's finds; each must now be refused in one
line, within the memory bound.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

from hostile_files import Call, StorageMarker, _StoragePickler, _torch_zip
from hostile_strategies import torch_zip_bytes
from transvisdrone.config import ModelConfig
from transvisdrone.engine.verifier_training import CropSet, save_crops
from transvisdrone.models import build_model
from transvisdrone.models.verifier import ClipVerifier, VerifierConfig
from transvisdrone.weights.format import state_tensors

DEEP = 100_000
DIGITS = "9" * 5000


def _deflated_zeros_checkpoint(path: Path, gigabytes: float) -> Path:
    """A torch zip whose data.pkl is `gigabytes` of zeros, deflated (about a thousandth of that on disk)."""
    chunk = b"\0" * (64 << 20)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        with archive.open("archive/data.pkl", "w", force_zip64=True) as member:
            for _ in range(int(gigabytes * 1024 / 64)):
                member.write(chunk)
        archive.writestr("archive/byteorder", b"little")
    return path


def _corrupt_compressed_checkpoint(path: Path, method: int) -> Path:
    """A torch zip whose data.pkl is compressed with `method` and then corrupted."""
    data = bytearray(torch_zip_bytes(b"\x80\x02}q\x00.", {}, compression=method))
    start = data.index(b"archive/data.pkl") + len("archive/data.pkl")
    data[start + 2:start + 12] = b"\xff" * 10
    path.write_bytes(bytes(data))
    return path


def _pickle_checkpoints(folder: Path) -> dict[str, tuple[str, Path]]:
    memo_bomb = b"\x80\x02N" + b"r" + struct.pack("<I", 2**26) + b"."
    view = Call(torch._utils._rebuild_tensor_v2, StorageMarker(("storage", torch.FloatStorage, "0", "cpu", 1)), 0,
                (10**6,), (0,), False, {})
    size_of_view = _storage_pickle({"model": Call(torch.Size, view)})
    return {
        "zip-data.pkl-deflated-1.2GB": ("checkpoint", _deflated_zeros_checkpoint(folder / "deflated.pt", 1.2)),
        "zip-data.pkl-corrupt-deflate": ("checkpoint", _corrupt_compressed_checkpoint(folder / "bad-deflate.pt",
                                                                                      zipfile.ZIP_DEFLATED)),
        "zip-data.pkl-corrupt-lzma": ("checkpoint", _corrupt_compressed_checkpoint(folder / "bad-lzma.pt",
                                                                                   zipfile.ZIP_LZMA)),
        "pickle-long-binput-2^26": ("checkpoint", _torch_zip(folder / "memo.pt", memo_bomb)),
        "pickle-size-of-stride-0-view": ("checkpoint", _torch_zip(folder / "size-view.pt", size_of_view,
                                                                  {"0": b"\0" * 4})),
    }


def _storage_pickle(obj: object) -> bytes:
    buffer = io.BytesIO()
    _StoragePickler(buffer, protocol=2).dump(obj)
    return buffer.getvalue()


def _yolov5_cases(folder: Path) -> dict[str, tuple[str, Path]]:
    """YOLOv5 checkpoints with stride-0 tensors, a shared module graph, or `nc: .inf` (needs `yolov5`)."""
    try:
        import yolov5
        from yolov5.models import yolo
    except ImportError:
        return {}
    yaml_path = os.path.join(os.path.dirname(yolov5.__file__), "models", "yolov5n.yaml")

    def model() -> torch.nn.Module:
        torch.manual_seed(0)
        return yolo.Model(yaml_path, nc=1).half()

    def saved(name: str, net: torch.nn.Module) -> tuple[str, Path]:
        torch.save({"epoch": -1, "model": net, "ema": None, "optimizer": None}, folder / name)
        return "checkpoint", folder / name

    anchors = model()
    anchors.model[-1].anchors = torch.zeros(1).expand(3, 2 * 10**6, 2)
    every_view = model()
    every_view.yaml["width_multiple"] = 2.0
    for module in every_view.modules():
        for kind in ("_parameters", "_buffers"):
            for key, tensor in getattr(module, kind).items():
                if tensor is not None:
                    view = torch.zeros((), dtype=tensor.dtype).expand(tensor.shape)
                    getattr(module, kind)[key] = torch.nn.Parameter(view, False) if kind == "_parameters" else view
    shared = model()
    node: torch.nn.Module = torch.nn.Identity()
    for _ in range(20):
        parent = torch.nn.Module()
        parent.add_module("a", node)
        parent.add_module("b", node)
        node = parent
    shared.model[0].add_module("graph", node)
    infinite = model()
    infinite.yaml["nc"] = float("inf")
    return {"yolov5-anchors-stride-0": saved("anchors.pt", anchors),
            "yolov5-every-tensor-stride-0": saved("every-view.pt", every_view),
            "yolov5-modules-shared-20-levels": saved("shared.pt", shared),
            "yolov5-nc-inf": saved("nc-inf.pt", infinite)}


def _training_checkpoints(folder: Path, state: dict) -> dict[str, tuple[str, Path]]:
    """`last.ckpt` files whose model, configs, optimizer, scaler or run state are hostile."""
    first_param = next(iter(state["optimizer"]["state"]))
    changes = {
        "model-keys-int-and-str": lambda s: s["model"].update({0: torch.zeros(1)}),
        "model_config-deep": lambda s: s.update(model_config="[" * DEEP + "]" * DEEP),
        "optimizer-exp_avg-wrong-shape": lambda s: s["optimizer"]["state"][first_param].update(exp_avg=torch.zeros(7)),
        "optimizer-group-params-renumbered": lambda s: s["optimizer"]["param_groups"][0].update(params=[10**6]),
        "optimizer-lr-text": lambda s: s["optimizer"]["param_groups"][0].update(lr="0.1"),
        "scaler-scale-text": lambda s: s.update(scaler={"scale": "x"}),
        "rng-wrong-size": lambda s: s["rng"].update(torch=torch.zeros(3, dtype=torch.uint8)),
        "partial-negative-batches": lambda s: s.update(partial={"epoch": 0, "batches": -1, "rng": s["rng"]}),
        "epoch-10^30": lambda s: s.update(epoch=10**30),
        "train_config-batch-10^9": lambda s: s["train_config"].update(batch=10**9),
    }
    cases = {}
    for name, change in changes.items():
        mutated = _copy(state)
        change(mutated)
        (folder / name).mkdir()
        torch.save(mutated, folder / name / "last.ckpt")
        cases[f"last.ckpt-{name}"] = ("checkpoint", folder / name / "last.ckpt")
    return cases


def _copy(state: dict) -> dict:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def _safetensors_cases(folder: Path) -> dict[str, tuple[str, Path]]:
    cfg = ModelConfig.preset("n", num_frames=2, width_multiple=0.0625)
    tensors = state_tensors(build_model(cfg))
    setup = {"version": 1, "img_size": 320, "native_resolution": False, "verifier": None}
    weights = {
        "model_config-100000-brackets": {"model_config": "[" * DEEP + "]" * DEEP},
        "inference-deep": {"model_config": cfg.to_json(), "inference": '{"a":' * DEEP + "1" + "}" * DEEP},
        "inference-5000-digits": {"model_config": cfg.to_json(),
                                  "inference": json.dumps(setup).replace("320", DIGITS)},
    }
    cases = {}
    for name, meta in weights.items():
        save_file(tensors, folder / f"{name}.safetensors", metadata={"format": "transvisdrone-weights", **meta})
        cases[f"weights-{name}"] = ("safetensors", folder / f"{name}.safetensors")
    verifier = ClipVerifier(VerifierConfig(num_frames=2, width=4))
    good = json.dumps(verifier.cfg.to_dict())
    texts = {"deep": "[" * DEEP + "]" * DEEP, "5000-digits": good.replace('"width": 4', f'"width": {DIGITS}')}
    for name, text in texts.items():
        save_file(state_tensors(verifier), folder / f"verifier-{name}.safetensors",
                  metadata={"format": "transvisdrone-verifier", "verifier_config": text})
        cases[f"verifier-config-{name}"] = ("safetensors", folder / f"verifier-{name}.safetensors")
    return cases


def _npy(header: dict, payload: bytes) -> bytes:
    text = repr(header).encode()
    text += b" " * (-(len(text) + 11) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text + payload


def _data_cases(folder: Path) -> dict[str, tuple[str, Path]]:
    """Predictions JSON with a 5000-digit number; `.npz` crop sets that lie about shapes or are corrupt."""
    predictions = {"format": "transvisdrone-predictions", "version": 1,
                   "frames": [{"video": "a", "frame": 0, "boxes_xyxy": [], "scores": [], "classes": [],
                               "gt_boxes_xyxy": [], "gt_classes": []}]}
    (folder / "digits.json").write_text(json.dumps(predictions).replace('"frame": 0', f'"frame": {DIGITS}'))
    with zipfile.ZipFile(folder / "shape-1e13.npz", "w") as archive:
        archive.writestr("crops.npy", _npy({"descr": "|u1", "fortran_order": False, "shape": (10**13,)}, b""))
    with zipfile.ZipFile(folder / "corrupt-deflate.npz", "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("crops.npy", _npy({"descr": "|u1", "fortran_order": False, "shape": (4096,)}, b"\1" * 4096))
    data = bytearray((folder / "corrupt-deflate.npz").read_bytes())
    start = data.index(b"crops.npy") + len("crops.npy")
    data[start + 4:start + 20] = zlib.compress(b"x")[:2] + b"\xff" * 14
    (folder / "corrupt-deflate.npz").write_bytes(bytes(data))
    boxes = [[float(i), float(i), i + 10.0, i + 10.0] for i in range(1001)]  # matching costs 1001 x 1001
    dense = {**predictions, "frames": [{**predictions["frames"][0], "boxes_xyxy": boxes, "scores": [0.5] * 1001,
                                        "classes": [0] * 1001, "gt_boxes_xyxy": boxes, "gt_classes": [0] * 1001}]}
    (folder / "dense.json").write_text(json.dumps(dense))
    empty_crops = CropSet(np.zeros((2, 2, 0, 0, 3), np.uint8), np.zeros(2, np.float32), np.array([True, False]),
                          np.zeros(2, np.float32), np.zeros(2, np.int32), np.array(["a"]))
    save_crops(folder / "crops-0-px.npz", empty_crops)  # consistent arrays, crops too small for the verifier
    return {"predictions-5000-digit-frame": ("json", folder / "digits.json"),
            "npz-crops-of-0-px": ("npz", folder / "crops-0-px.npz"),
            "predictions-1001-boxes-in-a-frame": ("json", folder / "dense.json"),
            "npz-header-shape-1e13": ("npz", folder / "shape-1e13.npz"),
            "npz-corrupt-deflate": ("npz", folder / "corrupt-deflate.npz")}


def regression_cases(folder: Path, training_state: dict) -> dict[str, tuple[str, Path]]:
    """Every regression case: {name: (kind, path)}; `training_state` is a valid checkpoint's state."""
    folder.mkdir(parents=True, exist_ok=True)
    return {**_pickle_checkpoints(folder), **_yolov5_cases(folder), **_training_checkpoints(folder, training_state),
            **_safetensors_cases(folder), **_data_cases(folder)}
