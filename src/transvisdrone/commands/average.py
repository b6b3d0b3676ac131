"""`transvisdrone average-weights`: the uniform average ("model soup") of several weights files."""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction, name: str) -> None:
    p = subparsers.add_parser(name, help="average weights files of one architecture into one (a model soup)")
    p.add_argument("weights", nargs="+", help="two or more .safetensors files, e.g. fine-tunes of one start")
    p.add_argument("--out", required=True, help="output .safetensors file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..weights.averaging import average_weights

    average_weights(args.weights, args.out)
    print(f"averaged {len(args.weights)} weights files -> {args.out}")
    return 0
