"""`transvisdrone export`: ONNX graphs of the clip model and of the two streaming parts."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .options import frame_size, img_size, positive_float, positive_int
from .verifier_args import add_verifier_arguments, verifier_choice


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="export the model to ONNX (clip model + streaming parts), checked with "
                                         "onnxruntime")
    p.add_argument("--weights", help="weights file (.safetensors; default: the weights shipped with the package)")
    p.add_argument("--format", choices=("onnx",), default="onnx", help="export format (default onnx)")
    p.add_argument("--img", type=img_size,
                   help="square network input size (default: the size the weights were trained at)")
    p.add_argument("--frame-size", type=frame_size, metavar="WxH",
                   help="width x height of the frames you will run (e.g. 1920x1080): the input is then the "
                        "letterbox PyTorch gives them (1920x1080 at 320 px: 320x192), so the export detects what "
                        "PyTorch does; default a square --img input, for square frames. Where the weights' scale "
                        "for a kind of camera cuts such frames into tiles, the parts for those tiles are written too "
                        "(detect tiles by default)")
    p.add_argument("--tile-scale", type=positive_float, action="append", default=[], metavar="S",
                   help="with --frame-size, also write tile parts for the tiles of those frames at scale S (for "
                        "detect --tile-scale S); repeatable")
    add_verifier_arguments(p)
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
    from ..weights.verifier_file import chosen_verifier, load_verifier

    weights = weights_or_shipped(args.weights)
    beside = weights.parent if args.weights is not None else Path("runs/export")  # never inside the package
    out = Path(args.out) if args.out else beside / f"{weights.stem}-onnx"
    setup = inference_setup(weights)
    if setup.native_resolution and args.img is None:
        raise ConfigError(f"{weights}: trained on native-resolution windows, these weights run each video at its own "
                          f"size, but an export has one fixed input: give --img (your frames' longer side)")
    img = setup.input_size(args.img)
    if args.tile_scale and args.frame_size is None:
        raise ConfigError("--tile-scale needs --frame-size: tiles are cut from frames of one size")
    verifier = chosen_verifier(weights, setup, verifier_choice(args))
    if verifier is not None:
        load_verifier(verifier)  # a bad file stops the export before any graph is written
    manifest = export_onnx(model_from_weights(weights), out, name=weights.stem, img_size=img, half=args.half,
                           dynamic_batch=args.dynamic_batch, opset=args.opset,
                           frame_size=None if args.frame_size is None else args.frame_size[::-1],
                           verifier=verifier, scales=None if setup.native_resolution else setup.scales,
                           tile_scales=args.tile_scale)
    info = json.loads(manifest.read_text())
    for label, parts in [("", info), *((f" ({key} tiles)", tiles) for key, tiles in info["tiles"].items())]:
        for part, file in parts["files"].items():
            print(f"{part + label:>8}: {out / file}  (max |onnxruntime - PyTorch| = "
                  f"{parts['max_abs_error'][part]:.2e})")
    height, width = info["input_size"]
    frames = "square frames" if args.frame_size is None else f"{args.frame_size[0]}x{args.frame_size[1]} frames"
    print(f"input {width}x{height} (for {frames} at {img} px); verifier: "
          f"{verifier.name + ' (runs in PyTorch)' if verifier else 'none'}")
    print(f"manifest: {manifest}  (run with: transvisdrone detect SOURCE --backend onnxruntime --weights {manifest}; "
          f"or --backend openvino)")
    return 0
