"""Curve plots of a `Metrics` result: precision-recall, F1 vs confidence, FPPI vs recall (PNG)."""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .evaluate import Metrics

__all__ = ["save_curves"]


def _new_axes(xlabel: str, ylabel: str, title: str) -> tuple[Figure, object]:
    # a bare Figure on the Agg canvas: no pyplot global state, works without a display
    fig = Figure(figsize=(6, 4.5), dpi=120, layout="tight")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    ax.grid(True, alpha=0.3)
    return fig, ax


def save_curves(metrics: Metrics, folder: str | Path) -> list[Path]:
    """Write `pr_curve.png`, `f1_curve.png` and `fppi_curve.png` into `folder` (created if needed).

    Args:
        metrics: Result of `metrics.evaluate`.
        folder: Output folder.

    Returns:
        The three paths written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    curves = metrics.curves
    iou = f"IoU {metrics.iou_threshold:g}"

    fig, ax = _new_axes("recall", "precision", f"Precision-recall ({iou})")
    for class_id, m in sorted(metrics.per_class.items()):
        if m.targets:
            ax.plot(m.pr_recall, m.pr_precision, label=f"class {class_id}: AP {m.ap50:.3f} (11-pt)")
    ax.set(xlim=(0, 1), ylim=(0, 1.02))
    ax.legend(loc="lower left")
    paths = [folder / "pr_curve.png"]
    fig.savefig(paths[-1])

    fig, ax = _new_axes("confidence", "F1 (mean over classes)", f"F1 vs confidence ({iou})")
    ax.plot(curves.confidence, curves.f1)
    if metrics.conf_best_f1 is not None:
        ax.axvline(metrics.conf_best_f1, ls="--", c="grey",
                   label=f"best F1 {metrics.f1:.3f} at {metrics.conf_best_f1:.3f}")
        ax.legend(loc="lower center")
    ax.set(xlim=(0, 1), ylim=(0, 1.02))
    paths.append(folder / "f1_curve.png")
    fig.savefig(paths[-1])

    fig, ax = _new_axes("recall (mean over classes)", "false positives per frame", f"FPPI vs recall ({iou})")
    ax.plot(curves.recall, curves.fppi)
    if metrics.conf_best_f1 is not None:
        ax.plot([metrics.recall], [metrics.fppi], "o", label=f"best-F1 point: FPPI {metrics.fppi:.4g}")
        ax.legend(loc="upper left")
    ax.set(xlim=(0, 1))
    paths.append(folder / "fppi_curve.png")
    fig.savefig(paths[-1])
    return paths
