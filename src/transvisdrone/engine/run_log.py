"""The run folder's `results.csv` (one row per epoch) and its curves PNG.

`data_wait` is the share of the epoch's wall time the loop spent waiting for the next batch."""

from __future__ import annotations

import csv
from pathlib import Path

COLUMNS = ("epoch", "train/box", "train/obj", "train/cls", "lr", "val/ap50", "val/precision", "val/recall",
           "val/f1", "skipped_steps", "seconds", "data_wait")


def append_row(path: Path, row: dict[str, float | int | None]) -> None:
    """Append one epoch's row, writing the header first for a new file."""
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        if new:
            writer.writeheader()
        writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in COLUMNS})


def truncate_after(path: Path, epoch: int) -> None:
    """Keep only rows of epochs < `epoch` (a resumed run rewrites what followed its checkpoint)."""
    if not path.exists():
        return
    with path.open() as f:
        rows = [r for r in csv.DictReader(f) if int(r["epoch"]) < epoch]
    path.unlink()
    for r in rows:
        append_row(path, r)


def plot_results(path: Path, out_png: Path) -> None:
    """Loss parts, learning rate and validation metrics against epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    epochs = [int(r["epoch"]) for r in rows]
    keys = [k for k in COLUMNS[1:9]]
    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    for ax, key in zip(axes.flat, keys, strict=True):
        values = [float(r[key]) if r[key] != "" else float("nan") for r in rows]
        ax.plot(epochs, values, marker=".")
        ax.set_title(key)
        ax.set_xlabel("epoch")
    fig.tight_layout()
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
