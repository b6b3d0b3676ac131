"""Copy a run's best weights into the package as the shipped detector, with their provenance.

    python tools/ship_weights.py runs/RUN \
        --result benchmarks/ablation/results/RUN.json \
        --trained-on "..." --recipe "..."

The tensors are copied unchanged; the metadata gains `trained_on`, `recipe` and a `validation`
line written from the run's row of the ablation benchmark (`benchmarks/ablation.py evaluate`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from safetensors.torch import save_file

from transvisdrone.weights import SHIPPED_WEIGHTS, atomic_write, load_weights, read_metadata


def validation_line(result: dict) -> str:
    """One sentence of the validation numbers of an ablation-benchmark row."""
    return (f"Svanström validation split (every {result['every']}th frame: {result['scored_frames']} frames, "
            f"{result['targets']} drone boxes): AP50 (11-point) {result['ap50']:.3f}, COCO AP50 "
            f"{result['ap50_coco']:.3f}, P {result['precision']:.3f} / R {result['recall']:.3f} at best F1, "
            f"{result['fppi_confusers']:.2f} false alarms per confuser frame at conf 0.25")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run", type=Path, help="a training run folder (its best.safetensors is shipped)")
    parser.add_argument("--result", type=Path, required=True, help="the run's JSON row from ablation.py evaluate")
    parser.add_argument("--trained-on", required=True)
    parser.add_argument("--recipe", required=True)
    parser.add_argument("--out", type=Path, default=SHIPPED_WEIGHTS)
    args = parser.parse_args(argv)
    source = args.run / "best.safetensors"
    _, tensors = load_weights(source)
    meta = read_metadata(source)
    meta.update(trained_on=args.trained_on, recipe=args.recipe,
                validation=validation_line(json.loads(args.result.read_text())))
    atomic_write(args.out, lambda tmp: save_file(tensors, tmp, metadata=meta))
    print(f"wrote {args.out} ({args.out.stat().st_size / 2**20:.1f} MiB) from {source}")


if __name__ == "__main__":
    main()
