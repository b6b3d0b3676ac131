"""`transvisdrone export`: ONNX graphs of the clip model and of the two streaming parts."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="export the model to ONNX (clip model + streaming parts), checked with "
                                         "onnxruntime")
    p.add_argument("--weights", required=True, help="weights file (.safetensors)")
    p.add_argument("--format", choices=("onnx",), default="onnx", help="export format (default onnx)")
    p.add_argument("--img", type=int, default=640, help="square network input size (default 640)")
    p.add_argument("--half", action="store_true", help="fp16 graphs (GPU / TensorRT)")
    p.add_argument("--dynamic-batch", action="store_true", help="dynamic batch dimension (several streams)")
    p.add_argument("--opset", type=int, default=17, help="ONNX opset (default 17)")
    p.add_argument("--out", default=None, help="output folder (default: <weights stem>-onnx beside the weights)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..export import export_onnx
    from ..weights import model_from_weights

    weights = Path(args.weights)
    out = Path(args.out) if args.out else weights.with_name(f"{weights.stem}-onnx")
    manifest = export_onnx(model_from_weights(weights), out, name=weights.stem, img_size=args.img, half=args.half,
                           dynamic_batch=args.dynamic_batch, opset=args.opset)
    info = json.loads(manifest.read_text())
    for part, file in info["files"].items():
        print(f"{part:>8}: {out / file}  (max |onnxruntime - PyTorch| = {info['max_abs_error'][part]:.2e})")
    print(f"manifest: {manifest}  (run with: transvisdrone detect SOURCE --backend onnxruntime --weights {manifest})")
    return 0
