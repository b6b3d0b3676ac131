"""Copy a run's best weights into the package as the shipped detector, with their provenance.

    python tools/ship_weights.py runs/RUN \
        --result benchmarks/ablation/results/RUN.json \
        --trained-on "..." --recipe "..."

The tensors are copied unchanged; the metadata gains `trained_on`, `recipe`, a `scores` line written
from a row of the ablation or protocol benchmark (`benchmarks/ablation.py evaluate`, `benchmarks/protocol.py
score`; it names the row's split), and an inference setup that names the verifier shipped beside the
weights (`--verifier`). With `--verifier-file` a trained verifier (`transvisdrone verifier train`) is
copied there too, its tensors unchanged and its metadata gaining `trained_on` (`--verifier-trained-on`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from safetensors.torch import save_file

from transvisdrone.weights.format import SHIPPED_WEIGHTS, atomic_write, inference_setup, load_weights, read_metadata
from transvisdrone.weights.setup import InferenceSetup
from transvisdrone.weights.verifier_file import SHIPPED_VERIFIER, copy_verifier


def scores_line(result: dict) -> str:
    """One sentence of the numbers of a benchmark row (an ablation row scores the validation split)."""
    split = {"val": "validation"}.get(result.get("split", "val"), result.get("split"))
    return (f"Svanström {split} split (every {result['every']}th frame: {result['scored_frames']} frames, "
            f"{result['targets']} drone boxes): AP50 (11-point) {result['ap50']:.3f}, COCO AP50 "
            f"{result['ap50_coco']:.3f}, P {result['precision']:.3f} / R {result['recall']:.3f} at best F1, "
            f"{result['fppi_confusers']:.2f} false alarms per confuser frame at conf 0.25")


def ship_verifier(source: Path, out: Path, trained_on: str) -> None:
    """Copy the verifier file `source` to `out` (checked on loading), adding `trained_on` to its metadata."""
    copy_verifier(source, out, {"trained_on": trained_on})
    print(f"wrote {out} ({out.stat().st_size / 2**20:.1f} MiB) from {source}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run", type=Path, help="a training run folder (its best.safetensors is shipped)")
    parser.add_argument("--result", type=Path, required=True,
                        help="the run's JSON row from ablation.py evaluate or protocol.py score")
    parser.add_argument("--trained-on", required=True)
    parser.add_argument("--recipe", required=True)
    parser.add_argument("--out", type=Path, default=SHIPPED_WEIGHTS)
    parser.add_argument("--verifier", default=SHIPPED_VERIFIER.name,
                        help="file name of the verifier shipped beside the weights (default: the shipped one)")
    parser.add_argument("--verifier-file", type=Path,
                        help="a verifier trained on this run's detections, copied beside the weights as --verifier")
    parser.add_argument("--verifier-trained-on", help="with --verifier-file: what its crops came from")
    args = parser.parse_args(argv)
    if args.verifier_file is not None and not args.verifier_trained_on:
        parser.error("--verifier-file needs --verifier-trained-on")
    source = args.run / "best.safetensors"
    _, tensors = load_weights(source)
    meta = {k: v for k, v in read_metadata(source).items() if k not in ("img_size", "native_windows")}
    trained = inference_setup(source)
    meta.update(trained_on=args.trained_on, recipe=args.recipe,
                scores=scores_line(json.loads(args.result.read_text())),
                **InferenceSetup(trained.img_size, trained.native_resolution, args.verifier).to_metadata())
    atomic_write(args.out, lambda tmp: save_file(tensors, tmp, metadata=meta))
    print(f"wrote {args.out} ({args.out.stat().st_size / 2**20:.1f} MiB) from {source}")
    if args.verifier_file is not None:
        ship_verifier(args.verifier_file, args.out.parent / args.verifier, args.verifier_trained_on)


if __name__ == "__main__":
    main()
