"""Peak memory of a training step per clip (T = 5), measured on the CPU, and what fits on a GPU.

For each (scale, size) one training step (forward, loss, backward, Adam step) runs in a fresh
process at batch 1 and at batch 2; the growth of the peak resident set between the two is the
memory of one clip (activations and their gradients), the rest is the model, its gradients and the
optimizer state. Sizes that do not fit this 24 GB machine are extrapolated linearly in pixel count
from two measured sizes (activations scale with H x W; Swin windows have a fixed size). GPU
numbers are computed from these fp32 figures, not measured: AMP roughly halves activation memory,
and the CUDA allocator and cuDNN workspaces add some.

Usage: python benchmarks/train_memory.py [--out benchmarks/train_memory.md]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
from pathlib import Path

MEASURED = [("s", 320), ("s", 480), ("l", 256), ("l", 384)]
REPORTED = [("s", 640), ("s", 1280), ("l", 640), ("l", 1280)]
GIB = 1024**3


def one_step(scale: str, size: int, batch: int) -> float:
    """Peak RSS (GiB) of a process that builds the model and runs one training step."""
    import torch

    from transvisdrone.config import ModelConfig
    from transvisdrone.engine.optim import parameter_groups
    from transvisdrone.loss import YoloLoss
    from transvisdrone.models import build_model

    torch.manual_seed(0)
    model = build_model(ModelConfig.preset(scale, num_frames=5)).train()
    optimizer = torch.optim.Adam(parameter_groups(model, 1e-4), lr=1e-4)
    loss_fn = YoloLoss(model.head.anchors, model.strides, 1, 5, size)
    clips = torch.rand(batch, 5, 3, size, size)
    targets = torch.tensor([[b * 5 + t, 0, 0.5, 0.5, 0.05, 0.05] for b in range(batch) for t in range(5)])
    loss, _ = loss_fn(model(clips), targets)
    loss.backward()
    optimizer.step()
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / GIB


def measure(scale: str, size: int, batch: int) -> float:
    code = (f"import sys; sys.path.insert(0, 'benchmarks'); import train_memory as m; "
            f"print(m.one_step('{scale}', {size}, {batch}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="benchmarks/train_memory.md")
    args = parser.parse_args()
    fits = {}
    for scale, size in MEASURED:
        one, two = measure(scale, size, 1), measure(scale, size, 2)
        fits[(scale, size)] = (two - one, 2 * one - two)  # per clip, fixed
        print(json.dumps({"scale": scale, "size": size, "batch1_gib": one, "batch2_gib": two}), flush=True)
    lines = ["# Training memory per clip (T = 5, fp32, one class)", "",
             "Command: `python benchmarks/train_memory.py` (CPU peak RSS; one forward + backward + Adam step).", "",
             "| scale | size | per clip GiB | fixed GiB | source | max batch 24 GB | max batch 80 GB |",
             "|---|---|---|---|---|---|---|"]
    for scale, size in MEASURED:
        per, fixed = fits[(scale, size)]
        lines.append(f"| {scale} | {size} | {per:.2f} | {fixed:.2f} | measured | | |")
    for scale, size in REPORTED:
        (s1, (p1, f1)), (s2, (p2, f2)) = [(sz, fits[(sc, sz)]) for sc, sz in MEASURED if sc == scale]
        slope = (p2 - p1) / (s2**2 - s1**2)
        per = p1 + slope * (size**2 - s1**2)
        fixed = (f1 + f2) / 2
        batch24, batch80 = (max(int((gb * 1e9 / GIB - fixed) // per), 0) for gb in (24, 80))
        lines.append(f"| {scale} | {size} | {per:.2f} | {fixed:.2f} | extrapolated | {batch24} | {batch80} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
