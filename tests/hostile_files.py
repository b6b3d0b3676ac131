"""A corpus of hostile files, generated on the fly (nothing binary is committed).

Every file that could run code does so by creating the `sentinel` path when it is loaded by an
unrestricted unpickler, so a test can tell that no code ran. `pickle_corpus`, `safetensors_corpus`
and `json_corpus` each return {case name: path}.
"""

from __future__ import annotations

import builtins
import collections
import copyreg
import functools
import gzip
import importlib
import io
import json
import os
import pathlib
import pickle
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

from transvisdrone.config import ModelConfig
from transvisdrone.models import build_model
from transvisdrone.models.verifier import ClipVerifier, VerifierConfig
from transvisdrone.weights.format import state_tensors
from transvisdrone.weights.verifier_file import save_verifier

PROTOCOLS = range(pickle.HIGHEST_PROTOCOL + 1)


class Call:
    """Pickles as `func(*args)`: unpickling it calls `func` (which may itself be a `Call`)."""

    def __init__(self, func: object, *args: object) -> None:
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args

    def __call__(self, *args: object) -> None:  # pickle requires reduce callables to be callable
        raise RuntimeError("a Call stands for a call made while unpickling")


class StorageMarker:
    """Pickled as a persistent id (a tensor storage) by `_StoragePickler`."""

    def __init__(self, pid: tuple) -> None:
        self.pid = pid


class _StoragePickler(pickle.Pickler):
    def persistent_id(self, obj: object):
        return obj.pid if isinstance(obj, StorageMarker) else None


def payloads(sentinel: Path, scratch: Path) -> dict[str, object]:
    """Objects whose unpickling creates `sentinel`, one per way of reaching code."""
    s = str(sentinel)
    inner = scratch / "inner.pkl"  # what torch.load(weights_only=False) would run, if it were reachable
    inner.write_bytes(pickle.dumps(Call(os.system, f"touch {s}")))
    touch = f"open({s!r}, 'w').close()"
    return {
        "os.system": Call(os.system, f"touch {s}"),
        "builtins.eval": Call(builtins.eval, touch),
        "builtins.exec": Call(builtins.exec, touch),
        "builtins.getattr": Call(Call(builtins.getattr, pathlib.Path(s), "touch")),
        "subprocess.Popen": Call(subprocess.Popen, ["touch", s]),
        "importlib.import_module": Call(Call(builtins.getattr, Call(importlib.import_module, "os"), "system"),
                                        f"touch {s}"),
        "torch.load": Call(functools.partial(torch.load, weights_only=False), str(inner)),
        "nested-container": {"layers": [1, (2, {"deep": [Call(os.system, f"touch {s}")]})]},
        "numpy-stub-prefix": Call(np.savetxt, s, [1.0]),
        "pathlib-stub-write": Call(pathlib.Path.write_text, pathlib.Path(s), "x"),
    }


def _zip(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return path


def _torch_zip(path: Path, pickle_bytes: bytes, storages: dict[str, bytes] | None = None) -> Path:
    """A file in PyTorch's zip layout with the given data.pkl and storages."""
    members = {"archive/data.pkl": pickle_bytes, "archive/byteorder": b"little", "archive/version": b"3\n"}
    members.update({f"archive/data/{key}": data for key, data in (storages or {}).items()})
    return _zip(path, members)


def _storage_pickle(pid: tuple, size: tuple, stride: tuple) -> bytes:
    """data.pkl of {"model": tensor} whose storage has persistent id `pid`."""
    tensor = Call(torch._utils._rebuild_tensor_v2, StorageMarker(pid), 0, size, stride, False,
                  collections.OrderedDict())
    buffer = io.BytesIO()
    _StoragePickler(buffer, protocol=2).dump({"model": tensor})
    return buffer.getvalue()


def pickle_corpus(folder: Path, sentinel: Path, suffix: str = ".pt") -> dict[str, Path]:
    """Pickles and PyTorch checkpoints that run code or are malformed."""
    folder.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    for name, payload in payloads(sentinel, folder).items():
        document = {"epoch": -1, "model": payload}
        for protocol in PROTOCOLS:
            data = pickle.dumps(document, protocol=protocol)
            files[f"bare-p{protocol}-{name}"] = folder / f"bare-p{protocol}-{name}{suffix}"
            files[f"bare-p{protocol}-{name}"].write_bytes(data)
            files[f"zip-p{protocol}-{name}"] = _torch_zip(folder / f"zip-p{protocol}-{name}{suffix}", data)
        files[f"torch-legacy-{name}"] = folder / f"torch-legacy-{name}{suffix}"
        torch.save(document, files[f"torch-legacy-{name}"], _use_new_zipfile_serialization=False)
        files[f"torch-zip-{name}"] = folder / f"torch-zip-{name}{suffix}"
        torch.save(document, files[f"torch-zip-{name}"])
    copyreg.add_extension("posix", "system", 0xF1)
    try:
        extension = pickle.dumps({"model": Call(os.system, f"touch {sentinel}")}, protocol=2)
    finally:
        copyreg.remove_extension("posix", "system", 0xF1)
    files["zip-extension-opcode"] = _torch_zip(folder / f"ext{suffix}", extension)
    evil_pid = ("storage", Call(os.system, f"touch {sentinel}"), "0", "cpu", 1)
    files["zip-reduce-in-storage-tuple"] = _torch_zip(folder / f"storage-reduce{suffix}",
                                                      _storage_pickle(evil_pid, (1,), (1,)), {"0": b"\0" * 4})
    huge_pid = ("storage", torch.FloatStorage, "0", "cpu", 10**12)
    files["zip-storage-claims-1e12-elements"] = _torch_zip(folder / f"storage-huge{suffix}",
                                                           _storage_pickle(huge_pid, (10**12,), (1,)),
                                                           {"0": b"\0" * 4})
    small_pid = ("storage", torch.FloatStorage, "0", "cpu", 1)
    files["zip-view-outside-storage"] = _torch_zip(folder / f"view-outside{suffix}",
                                                   _storage_pickle(small_pid, (10**6,), (1,)), {"0": b"\0" * 4})
    files["zip-missing-storage"] = _torch_zip(folder / f"storage-missing{suffix}",
                                              _storage_pickle(small_pid, (1,), (1,)))
    benign = pickle.dumps({"epoch": 1}, protocol=2)
    files["zip-path-traversal"] = _zip(folder / f"traversal{suffix}", {"archive/data.pkl": benign,
                                                                        "archive/../../evil.txt": b"x"})
    files["zip-absolute-member"] = _zip(folder / f"absolute{suffix}", {"archive/data.pkl": benign,
                                                                        "/tmp/evil.txt": b"x"})
    files["zip-no-data-pkl"] = _zip(folder / f"no-data-pkl{suffix}", {"archive/other": b"x"})
    whole = folder / f"whole{suffix}"
    torch.save({"epoch": 1, "model": {"w": torch.zeros(4096)}}, whole)
    files["zip-truncated"] = folder / f"truncated{suffix}"
    files["zip-truncated"].write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    whole.unlink()
    files["empty"] = folder / f"empty{suffix}"
    files["empty"].write_bytes(b"")
    return files


def _tiny_model_config() -> ModelConfig:
    return ModelConfig.preset("n", num_frames=2, width_multiple=0.0625)


def _raw_safetensors(path: Path, header: bytes, body: bytes = b"") -> Path:
    path.write_bytes(struct.pack("<Q", len(header)) + header + body)
    return path


def safetensors_corpus(folder: Path) -> dict[str, Path]:
    """Safetensors files with bombs in their headers, hostile configs, or tensors that do not match."""
    folder.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    files["header-claims-2^62-bytes"] = folder / "bomb.safetensors"
    files["header-claims-2^62-bytes"].write_bytes(struct.pack("<Q", 2**62) + b"{}")
    files["header-longer-than-file"] = folder / "long-header.safetensors"
    files["header-longer-than-file"].write_bytes(struct.pack("<Q", 50_000_000) + b'{"__metadata__": {}}')
    files["header-not-json"] = _raw_safetensors(folder / "not-json.safetensors", b"not json")
    huge = {"x": {"dtype": "F32", "shape": [10**12], "data_offsets": [0, 4]}}
    files["tensor-claims-1e12-elements"] = _raw_safetensors(folder / "huge-tensor.safetensors",
                                                            json.dumps(huge).encode(), b"\0" * 4)
    cfg = _tiny_model_config()
    tensors = state_tensors(build_model(cfg))
    good = json.loads(cfg.to_json())
    configs = {
        "num_frames-1e6": {**good, "num_frames": 10**6},
        "width_multiple-1000": {**good, "width_multiple": 1000.0},
        "depth_multiple-1e6": {**good, "depth_multiple": 10**6},
        "num_classes-1e8": {**good, "num_classes": 10**8, "names": None},
        "num_frames-wrong-type": {**good, "num_frames": "five"},
        "names-wrong-type": {**good, "names": 7},
        "temporal-wrong-type": {**good, "temporal": "x"},
        "anchors-wrong-type": {**good, "anchors": "x"},
        "unknown-key": {**good, "evil": 1},
        "config-is-a-list": [1, 2],
        "tensors-of-another-scale": {**good, "scale": "s", "width_multiple": 0.5},
    }
    for name, config in configs.items():
        files[f"weights-{name}"] = folder / f"weights-{name}.safetensors"
        save_file(tensors, files[f"weights-{name}"], metadata={"format": "transvisdrone-weights",
                                                               "model_config": json.dumps(config)})
    files["weights-config-not-json"] = folder / "weights-config-not-json.safetensors"
    save_file(tensors, files["weights-config-not-json"], metadata={"format": "transvisdrone-weights",
                                                                   "model_config": "{"})
    setups = {"verifier-path-traversal": {"verifier": "../../evil.safetensors"}, "img_size-1e9": {"img_size": 10**9},
              "unknown-key": {"evil": 1}, "wrong-version": {"version": 99}}
    for name, change in setups.items():
        files[f"inference-{name}"] = folder / f"inference-{name}.safetensors"
        setup = {"version": 1, "img_size": 320, "native_resolution": False, "verifier": None, **change}
        save_file(tensors, files[f"inference-{name}"], metadata={"format": "transvisdrone-weights",
                                                                 "model_config": cfg.to_json(),
                                                                 "inference": json.dumps(setup)})
    for name, changed in (("missing-tensor", dict(list(tensors.items())[1:])),
                          ("extra-tensor", {**tensors, "evil": torch.zeros(1)})):
        files[f"weights-{name}"] = folder / f"weights-{name}.safetensors"
        save_file(changed, files[f"weights-{name}"], metadata={"format": "transvisdrone-weights",
                                                               "model_config": cfg.to_json()})
    verifier = ClipVerifier(VerifierConfig(num_frames=2, width=4))
    good_verifier = verifier.cfg.to_dict()
    verifier_configs = {"width-1e6": {**good_verifier, "width": 10**6}, "size-1e6": {**good_verifier, "size": 10**6},
                        "num_frames-1e6": {**good_verifier, "num_frames": 10**6},
                        "width-wrong-type": {**good_verifier, "width": "x"}, "unknown-key": {**good_verifier, "e": 1},
                        "tensors-of-another-width": {**good_verifier, "width": 8}}
    for name, config in verifier_configs.items():
        files[f"verifier-{name}"] = folder / f"verifier-{name}.safetensors"
        save_file(state_tensors(verifier), files[f"verifier-{name}"],
                  metadata={"format": "transvisdrone-verifier", "verifier_config": json.dumps(config)})
    files["no-format-metadata"] = folder / "no-format.safetensors"
    save_file(tensors, files["no-format-metadata"])
    return files


def valid_verifier(path: Path) -> Path:
    """A small verifier file that loads (for commands that need one beside a hostile file)."""
    save_verifier(ClipVerifier(VerifierConfig(num_frames=2, width=4)), path)
    return path


def json_corpus(folder: Path, sentinel: Path) -> dict[str, Path]:
    """JSON inputs (predictions, AOT ground truth and results) that are bombs, pickles or malformed."""
    folder.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    member = gzip.compress(b" " * (16 << 20), compresslevel=9)  # 16 MB of spaces in about 16 kB
    files["gzip-bomb-1GB"] = folder / "bomb.json.gz"
    with open(files["gzip-bomb-1GB"], "wb") as f:
        for _ in range(64):
            f.write(member)
    files["gzip-truncated"] = folder / "truncated.json.gz"
    files["gzip-truncated"].write_bytes(gzip.compress(b'{"frames": []}' * 1000)[:100])
    files["nested-1e6-deep"] = folder / "deep.json"
    files["nested-1e6-deep"].write_text("[" * 10**6 + "]" * 10**6)
    files["not-utf8"] = folder / "latin1.json"
    files["not-utf8"].write_bytes(b'{"name": "\xe9"}')
    files["top-level-list"] = folder / "list.json"
    files["top-level-list"].write_text("[1, 2, 3]")
    files["empty"] = folder / "empty.json"
    files["empty"].write_text("")
    pickled = pickle.dumps({"frames": Call(os.system, f"touch {sentinel}")}, protocol=2)
    files["pickle-named-json"] = folder / "pickle.json"
    files["pickle-named-json"].write_bytes(pickled)
    return files
