"""`transvisdrone export`: ONNX graphs of the clip model and of the two streaming parts."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .options import img_size, positive_int


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="export the model to ONNX (clip model + streaming parts), checked with "
                                         "onnxruntime")
    p.add_argument("--weights", help="weights file (.safetensors; default: the weights shipped with the package)")
    p.add_argument("--format", choices=("onnx",), default="onnx", help="export format (default onnx)")
    p.add_argument("--img", type=img_size,
                   help="square network input size (default: the size the weights were trained at)")
    p.add_argument("--half", action="store_true", help="fp16 graphs (GPU / TensorRT)")
    p.add_argument("--dynamic-batch", action="store_true", help="dynamic batch dimension (several streams)")
    p.add_argument("--opset", type=positive_int, default=17, help="ONNX opset (default 17)")
    p.add_argument("--out", default=None,
                   help="output folder (default: <weights stem>-onnx beside the weights; for the shipped weights, "
                        "in runs/export)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..export.onnx import export_onnx
    from ..weights.format import inference_setup, model_from_weights, weights_or_shipped

    weights = weights_or_shipped(args.weights)
    beside = weights.parent if args.weights is not None else Path("runs/export")  # never inside the package
    out = Path(args.out) if args.out else beside / f"{weights.stem}-onnx"
    setup = inference_setup(weights)
    if setup.native_resolution and args.img is None:
        raise ConfigError(f"{weights}: trained on native-resolution windows, these weights run each video at its own "
                          f"size, but an export has one fixed input: give --img (your frames' longer side)")
    img = setup.input_size(args.img)
    manifest = export_onnx(model_from_weights(weights), out, name=weights.stem, img_size=img, half=args.half,
                           dynamic_batch=args.dynamic_batch, opset=args.opset)
    info = json.loads(manifest.read_text())
    for part, file in info["files"].items():
        print(f"{part:>8}: {out / file}  (max |onnxruntime - PyTorch| = {info['max_abs_error'][part]:.2e})")
    print(f"manifest: {manifest}  (run with: transvisdrone detect SOURCE --backend onnxruntime --weights {manifest})")
    return 0
