"""Hypothesis strategies that build hostile files from grammars, for the fuzzer (`test_hostile_fuzz`).

Each strategy draws the bytes of one file of a kind the entry points read:

- `pickle_programs`: opcode streams from a grammar of stack, memo, container, global, call and
  persistent-id opcodes, with arguments at the edges (huge memo indices, long numbers, frames);
- `object_pickles`: object trees pickled for real: nested containers with shared subtrees, tensors
  of any geometry on storages of any size, calls of allowed and forbidden globals;
- `zip_mutations`: a valid `torch.save` file with members compressed, duplicated, renamed,
  truncated or overwritten;
- `safetensors_files`: headers with hostile metadata (configs, inference setups) and tensor tables;
- `json_documents`: predictions-shaped documents and raw texts at the parser's edges;
- `npz_archives`: `.npy` members whose headers lie about shape and dtype, stored or deflated.

Every payload that could run code would create the `sentinel` file.
"""

from __future__ import annotations

import collections
import io
import json
import os
import pickle
import struct
import zipfile
from pathlib import Path

import hypothesis.strategies as st
import torch

from hostile_files import Call, StorageMarker, _StoragePickler

#: Globals a generated pickle may name: what the unpickler allows, what it stubs, what it refuses.
GLOBALS = [("torch._utils", "_rebuild_tensor_v2"), ("torch._utils", "_rebuild_parameter"), ("torch", "FloatStorage"),
           ("torch", "HalfStorage"), ("torch", "Size"), ("torch", "device"), ("torch", "float32"),
           ("collections", "OrderedDict"), ("builtins", "set"), ("builtins", "frozenset"), ("builtins", "slice"),
           ("models.yolo", "DetectionModel"), ("torch.nn.modules.conv", "Conv2d"), ("numpy", "ndarray"),
           ("os", "system"), ("builtins", "eval"), ("builtins", "getattr"), ("torch", "load"), ("posix", "system")]
EDGE_INTS = st.sampled_from([0, 1, 2, 255, 256, 2**16, 2**26, 2**31 - 1, 2**32, 2**62, -1, -(2**31)])
SMALL_INTS = st.integers(-3, 300) | EDGE_INTS


def _opcode(draw, sentinel: Path) -> bytes:
    """One opcode (with its argument) of the pickle grammar."""
    kind = draw(st.sampled_from(["int", "long", "str", "bytes", "float", "none", "mark", "list", "dict", "tuple",
                                 "append", "appends", "setitem", "setitems", "tuple1", "tuple2", "tuple3", "tuple",
                                 "memoize", "binput", "long_binput", "put", "binget", "long_binget", "global",
                                 "stack_global", "reduce", "build", "newobj", "newobj_ex", "persid", "frame", "pop",
                                 "dup", "ext1", "emptyset", "additems", "bytes8"]))
    value = draw(SMALL_INTS)
    simple = {"none": b"N", "mark": b"(", "list": b"]", "dict": b"}", "tuple": b")", "append": b"a", "appends": b"e",
              "setitem": b"s", "setitems": b"u", "tuple1": b"\x85", "tuple2": b"\x86", "tuple3": b"\x87",
              "memoize": b"\x94", "reduce": b"R", "build": b"b", "newobj": b"\x81", "newobj_ex": b"\x92",
              "persid": b"Q", "pop": b"0", "dup": b"2", "emptyset": b"\x8f", "additems": b"\x90",
              "stack_global": b"\x93"}
    if kind in simple:
        return simple[kind]
    if kind == "int":
        return b"J" + struct.pack("<i", max(-(2**31), min(2**31 - 1, value)))
    if kind == "long":
        digits = draw(st.integers(1, 6000))
        return b"L" + b"9" * digits + b"L\n"
    if kind == "str":
        text = draw(st.sampled_from(["storage", "0", "cpu", "model", "_modules", "yaml", f"touch {sentinel}",
                                     "models.yolo", "DetectionModel", "x" * 300])).encode()
        return b"X" + struct.pack("<I", len(text)) + text
    if kind in ("bytes", "bytes8"):
        claimed, real = draw(st.integers(0, 2**40)), draw(st.integers(0, 64))
        size = struct.pack("<Q", claimed) if kind == "bytes8" else struct.pack("<I", claimed % 2**32)
        return (b"\x8e" if kind == "bytes8" else b"B") + size + b"\0" * real
    if kind == "float":
        return b"G" + struct.pack(">d", draw(st.floats(allow_nan=True)))
    if kind in ("binput", "binget"):
        return (b"q" if kind == "binput" else b"h") + bytes([value % 256])
    if kind in ("long_binput", "long_binget"):
        return (b"r" if kind == "long_binput" else b"j") + struct.pack("<I", value % 2**32)
    if kind == "put":
        return b"p" + str(value).encode() + b"\n"
    if kind == "global":
        module, name = draw(st.sampled_from(GLOBALS))
        return b"c" + module.encode() + b"\n" + name.encode() + b"\n"
    if kind == "frame":
        return b"\x95" + struct.pack("<Q", draw(st.integers(0, 2**63)))
    return b"\x82" + bytes([value % 256])  # ext1


@st.composite
def pickle_programs(draw, sentinel: Path) -> bytes:
    """A protocol-4 opcode stream of up to 60 grammar opcodes, ending in STOP."""
    body = b"".join(_opcode(draw, sentinel) for _ in range(draw(st.integers(0, 60))))
    return b"\x80\x04" + body + b"."


def _tensor_call(draw) -> Call:
    """A `_rebuild_tensor_v2` call on storage '0' (or another key) with any geometry."""
    dims = draw(st.integers(0, 4))
    size = tuple(draw(st.lists(st.sampled_from([0, 1, 2, 3, 10**6, 2**31]), min_size=dims, max_size=dims)))
    stride = tuple(draw(st.lists(st.sampled_from([0, 1, 2, 10**6]), min_size=dims, max_size=dims)))
    numel = draw(st.sampled_from([1, 4, 16, 10**6, 10**12, -1]))
    storage = StorageMarker(("storage", draw(st.sampled_from([torch.FloatStorage, torch.HalfStorage])),
                             draw(st.sampled_from(["0", "1", "../0"])), "cpu", numel))
    return Call(torch._utils._rebuild_tensor_v2, storage, draw(st.sampled_from([0, 1, 2**40])), size, stride, False,
                collections.OrderedDict())


def _leaf(draw, sentinel: Path) -> object:
    choice = draw(st.integers(0, 9))
    if choice == 0:
        return _tensor_call(draw)
    if choice == 1:
        return Call(os.system, f"touch {sentinel}")
    if choice == 2:
        return Call(torch.Size, _tensor_call(draw))
    if choice == 3:
        return Call(set, _tensor_call(draw))
    if choice == 4:
        return Call(collections.OrderedDict, draw(st.lists(st.integers(), max_size=3)))
    if choice == 5:
        return draw(st.integers(min_value=-(10**30), max_value=10**30))
    if choice == 6:
        return draw(st.floats(allow_nan=True))
    return draw(st.sampled_from(["model", "epoch", "optimizer", "", None, True, b"\0" * 8]))


@st.composite
def object_pickles(draw, sentinel: Path) -> tuple[bytes, dict[str, bytes]]:
    """(data.pkl, storages) of a generated object tree with shared subtrees and checkpoint-like keys."""
    nodes: list[object] = [_leaf(draw, sentinel) for _ in range(draw(st.integers(1, 6)))]
    for _ in range(draw(st.integers(0, 25))):
        picks = draw(st.lists(st.integers(0, len(nodes) - 1), min_size=0, max_size=4))
        children = [nodes[i] for i in picks]  # shared: the same object under several parents
        shape = draw(st.sampled_from(["list", "tuple", "dict"]))
        if shape == "dict":
            keys = draw(st.lists(st.sampled_from(["model", "ema", "epoch", "optimizer", "state", "param_groups",
                                                  "rng", "yaml", "_modules", "_parameters", 0, 1]),
                                 min_size=len(children), max_size=len(children)))
            nodes.append(dict(zip(keys, children, strict=True)))
        else:
            nodes.append(children if shape == "list" else tuple(children))
    root = {"model": nodes[-1], "epoch": draw(st.integers(-2, 3))} if draw(st.booleans()) else nodes[-1]
    buffer = io.BytesIO()
    _StoragePickler(buffer, protocol=draw(st.integers(2, pickle.HIGHEST_PROTOCOL))).dump(root)
    keys = draw(st.sets(st.sampled_from(["0", "1"])))
    storages = {key: b"\0" * draw(st.sampled_from([0, 2, 4, 16, 64])) for key in keys}
    return buffer.getvalue(), storages


def torch_zip_bytes(pickle_bytes: bytes, storages: dict[str, bytes], compression: int = zipfile.ZIP_STORED) -> bytes:
    """A file in PyTorch's zip layout holding `pickle_bytes` as data.pkl and the given storages."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression) as archive:
        archive.writestr("archive/data.pkl", pickle_bytes)
        archive.writestr("archive/byteorder", b"little")
        for key, data in storages.items():
            archive.writestr(f"archive/data/{key}", data)
    return buffer.getvalue()


@st.composite
def zip_mutations(draw, base: bytes) -> bytes:
    """`base` (a valid `torch.save` file) rebuilt with one structural change or overwritten bytes."""
    kind = draw(st.sampled_from(["compress", "duplicate", "rename", "truncate", "overwrite", "many-members"]))
    if kind in ("truncate", "overwrite"):
        data = bytearray(base)
        if kind == "truncate":
            return bytes(data[: draw(st.integers(0, len(data) - 1))])
        for _ in range(draw(st.integers(1, 8))):
            at = draw(st.integers(0, len(data) - 1))
            data[at] = draw(st.integers(0, 255))
        return bytes(data)
    with zipfile.ZipFile(io.BytesIO(base)) as source:
        members = [(info.filename, source.read(info)) for info in source.infolist()]
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        target = draw(st.integers(0, len(members) - 1))
        for index, (name, data) in enumerate(members):
            if index == target and kind == "compress":
                method = draw(st.sampled_from([zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA]))
                archive.writestr(name, data, compress_type=method)
                continue
            if index == target and kind == "rename":
                name = draw(st.sampled_from(["../evil", "/abs/data.pkl", "other/data.pkl", "archive\\data.pkl"]))
            archive.writestr(name, data)
            if index == target and kind == "duplicate":
                archive.writestr(name, data[: len(data) // 2])
        if kind == "many-members":
            for i in range(draw(st.integers(1, 2000))):
                archive.writestr(f"archive/data/extra{i}", b"")
    return buffer.getvalue()


def json_values(max_leaves: int = 20) -> st.SearchStrategy:
    """JSON-like values with numbers at the edges (long integers, huge and non-finite floats)."""
    leaves = (st.none() | st.booleans() | st.integers(min_value=-(10**50), max_value=10**50)
              | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8)
              | st.sampled_from(["transvisdrone-predictions", "transvisdrone-weights", "Clip_041"]))
    return st.recursive(leaves, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.sampled_from(["format", "version", "frames", "video", "frame", "boxes_xyxy", "scores", "classes",
                         "gt_boxes_xyxy", "gt_classes", "fps", "img_size", "num_frames", "scale", "width"]),
        inner, max_size=5), max_leaves=max_leaves)


def _edge_text(draw) -> str:
    """A JSON text at the parser's edges: deep nesting, a long number, a non-number, or a generated value."""
    kind = draw(st.sampled_from(["deep", "digits", "float-digits", "constant", "value", "value", "value"]))
    if kind == "deep":
        depth = draw(st.sampled_from([65, 1000, 100_000]))
        return "[" * depth + "]" * depth if draw(st.booleans()) else '{"a":' * depth + "1" + "}" * depth
    if kind == "digits":
        return "[" + "7" * draw(st.integers(41, 6000)) + "]"
    if kind == "float-digits":
        return "[0." + "3" * draw(st.integers(41, 6000)) + "]"
    if kind == "constant":
        return draw(st.sampled_from(["NaN", "[Infinity]", '{"x": -Infinity}']))
    return json.dumps(draw(json_values()), allow_nan=True)


@st.composite
def json_documents(draw) -> bytes:
    """A predictions-shaped document with generated fields, or a raw text at the parser's edges."""
    if draw(st.booleans()):
        frames = draw(st.lists(json_values(8), max_size=3))
        document = {"format": "transvisdrone-predictions", "version": draw(st.sampled_from([1, 2, "1", None])),
                    "frames": frames}
        text = json.dumps(document, allow_nan=True)
        if draw(st.booleans()):  # splice an edge text into the frames
            text = text.replace('"frames": [', '"frames": [' + _edge_text(draw) + ", ", 1)
        return text.encode()
    return _edge_text(draw).encode(errors="surrogatepass")


def _metadata_value(draw, valid: str) -> str:
    """A metadata string: the valid one with a key replaced by a generated value, or an edge text."""
    if draw(st.booleans()):
        return _edge_text(draw)
    values = json.loads(valid)
    if isinstance(values, dict) and values:
        key = draw(st.sampled_from(sorted(values)))
        values[key] = draw(json_values(6))
    return json.dumps(values, allow_nan=True)


@st.composite
def safetensors_files(draw, valid_header: dict, body: bytes) -> bytes:
    """A safetensors file: the valid header of a small file with mutated metadata or tensor entries."""
    header = json.loads(json.dumps(valid_header))
    meta = header.setdefault("__metadata__", {})
    for key in draw(st.sets(st.sampled_from(sorted(meta)), min_size=1)):
        meta[key] = _metadata_value(draw, meta[key]) if key != "format" else draw(
            st.sampled_from(["transvisdrone-weights", "transvisdrone-verifier", "", "x" * 1000]))
    if draw(st.integers(0, 3)) == 0:
        name = draw(st.sampled_from(sorted(k for k in header if k != "__metadata__")))
        header[name] = {"dtype": draw(st.sampled_from(["F32", "F16", "I64", "BOOL", "F8_E4M3", "Q"])),
                        "shape": draw(st.lists(st.sampled_from([0, 1, 3, 10**6, 2**40]), max_size=4)),
                        "data_offsets": draw(st.lists(st.sampled_from([0, 4, len(body), 2**62]), min_size=2,
                                                      max_size=2))}
    text = json.dumps(header, allow_nan=True).encode()
    claimed = len(text) if draw(st.integers(0, 5)) else draw(st.sampled_from([0, 7, len(text) + 1, 2**40, 2**63]))
    return struct.pack("<Q", claimed) + text + body


def _npy_member(draw, name: str) -> tuple[str, bytes]:
    descr = draw(st.sampled_from(["<f4", "|u1", "|b1", "<i4", "<U5", "|O", "V8", ">f8", "<f4"]))
    shape = tuple(draw(st.lists(st.sampled_from([0, 1, 2, 3, 32, 10**13]), max_size=5)))
    header = repr({"descr": descr, "fortran_order": draw(st.booleans()), "shape": shape}).encode()
    header += b" " * (-(len(header) + 11) % 64) + b"\n"
    payload = b"\0" * draw(st.sampled_from([0, 3, 32, 1024]))
    return f"{name}.npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + payload


@st.composite
def npz_archives(draw, valid: bytes) -> bytes:
    """A crop-set `.npz`: the valid one with members replaced by lying `.npy` members, compressed or not."""
    with zipfile.ZipFile(io.BytesIO(valid)) as source:
        members = {info.filename: source.read(info) for info in source.infolist()}
    for name in draw(st.sets(st.sampled_from(sorted(members)), min_size=1)):
        new_name, data = _npy_member(draw, name.removesuffix(".npy"))
        members[new_name] = data
    method = draw(st.sampled_from([zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED]))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", method) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def _replacement(draw) -> object:
    """A value to put where a checkpoint entry was: plain values, tensors of other shapes, mixed-key maps."""
    kind = draw(st.integers(0, 4))
    if kind == 0:
        shape = tuple(draw(st.lists(st.integers(0, 3), max_size=3)))
        dtype = draw(st.sampled_from([torch.float32, torch.float16, torch.uint8, torch.int64, torch.bool]))
        return torch.zeros(shape, dtype=dtype)
    if kind == 1:
        return {0: torch.zeros(1), "weight": torch.zeros(1)}
    if kind == 2:
        return torch.zeros(1).expand(draw(st.sampled_from([(2,), (1000, 3), (3, 10**6, 2)])))
    return draw(json_values(6))


def _entry_paths(state: dict) -> list[tuple]:
    """Paths (tuples of keys) to the entries of a training checkpoint a mutation may replace."""
    paths: list[tuple] = [(key,) for key in state if key != "data_yaml"]  # a path the user may also name
    paths += [("optimizer", "param_groups"), ("optimizer", "state"), ("rng", "torch"), ("train_config", "batch"),
              ("train_config", "model"), ("train_config", "betas")]
    groups = state["optimizer"]["param_groups"]
    paths += [("optimizer", "param_groups", 0, key) for key in groups[0]]
    first = next(iter(state["optimizer"]["state"]))
    paths += [("optimizer", "state", first, key) for key in state["optimizer"]["state"][first]]
    paths += [("model", next(iter(state["model"])))]
    return paths


def _parent(root: dict, path: tuple) -> dict | None:
    """The container holding the entry at `path`, or None where an earlier mutation removed the way there."""
    node = root
    for key in path[:-1]:
        if isinstance(node, dict) and key in node or isinstance(node, list) and type(key) is int and key < len(node):
            node = node[key]
        else:
            return None
    return node if isinstance(node, dict) else None


@st.composite
def checkpoint_entry_mutations(draw, state: dict) -> bytes:
    """A valid training checkpoint `state` with one to three entries replaced, saved with `torch.save`."""
    mutated = pickle.loads(pickle.dumps(state))  # a deep copy that keeps tensors as they are
    for path in draw(st.lists(st.sampled_from(_entry_paths(state)), min_size=1, max_size=3)):
        parent = _parent(mutated, path)
        if parent is not None:
            parent[path[-1]] = _replacement(draw)
    buffer = io.BytesIO()
    torch.save(mutated, buffer)
    return buffer.getvalue()
