"""The run folder's `results.csv` (one row per epoch) and its curves PNG.

The loss parts are the head's: box, obj, cls for YOLOv5's, box, cls, dfl for the anchor-free head
(the other column stays empty). `data_wait` is the share of the epoch's wall time the loop spent
waiting for the next batch."""

from __future__ import annotations

import csv
from pathlib import Path

LOSS_COLUMNS = ("train/box", "train/obj", "train/cls", "train/dfl")
PLOTTED = ("lr", "val/ap50", "val/precision", "val/recall", "val/f1")
COLUMNS = ("epoch", *LOSS_COLUMNS, *PLOTTED, "skipped_steps", "seconds", "data_wait")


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
    """The head's loss parts, learning rate and validation metrics against epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    epochs = [int(r["epoch"]) for r in rows]
    keys = [k for k in LOSS_COLUMNS if any(r.get(k) for r in rows)] + list(PLOTTED)
    fig, axes = plt.subplots(2, (len(keys) + 1) // 2, figsize=(14, 6))
    for ax in axes.flat[len(keys):]:
        ax.axis("off")
    for ax, key in zip(axes.flat, keys, strict=False):
        values = [float(r[key]) if r[key] != "" else float("nan") for r in rows]
        ax.plot(epochs, values, marker=".")
        ax.set_title(key)
        ax.set_xlabel("epoch")
    fig.tight_layout()
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
