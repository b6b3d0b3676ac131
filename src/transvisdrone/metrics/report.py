"""The report `val` prints and writes as metrics.json: protocol metrics, the legacy AP and the encounter rate."""

from __future__ import annotations

from ..errors import DataError
from .encounters import encounter_rate
from .evaluate import Metrics, evaluate
from .frames import FramePredictions, FrameTruth
from .legacy import legacy_published_ap


def _encounters(truths: list[FrameTruth], predictions: list[FramePredictions], fps: dict[str, float],
                conf: float | None) -> tuple[dict[str, object] | None, str | None]:
    """(the encounter-rate report, None) where defined, else (None, why not)."""
    if conf is None:
        return None, "no operating point (no target or no detection)"
    missing = sorted({t.video for t in truths} - set(fps))
    if missing:
        return None, f"no fps for video(s) {', '.join(missing[:3])}"
    try:
        return encounter_rate(truths, predictions, fps, conf).to_dict(), None
    except DataError as err:
        return None, str(err)


def build_report(truths: list[FrameTruth], predictions: list[FramePredictions], fps: dict[str, float]
                 ) -> tuple[Metrics, dict[str, object]]:
    """(`Metrics`, metrics.json's dict) of scored frames: protocol metrics, legacy AP, encounter rate."""
    if not truths:
        raise DataError("no scored frame: the split has no labelled frame of interest on the --every grid")
    metrics = evaluate(truths, predictions)
    report = metrics.to_dict()
    report["legacy_published_ap"] = legacy_published_ap(truths, predictions)
    encounters, why = _encounters(truths, predictions, fps, metrics.conf_best_f1)
    report["encounter_rate"] = None if encounters is None else encounters["rate"]
    report["encounters"] = encounters if encounters is not None else {"undefined": why}
    return metrics, report


def format_value(value: object, digits: int = 4) -> str:
    """A number with `digits` decimals, or "n/a" for None."""
    return "n/a" if value is None else f"{value:.{digits}f}"


def format_table(report: dict) -> str:
    """metrics.json's headline numbers as a readable table."""
    legacy = report["legacy_published_ap"]
    rows = [("AP50 (11-point, paper)", report["ap50"]), ("AP50 (all-point)", report["ap50_all_point"]),
            ("AP50 (COCO 101-point)", report["ap50_coco"]), ("AP50:95", report["ap50_95"]),
            ("precision @ best F1", report["precision"]), ("recall @ best F1", report["recall"]),
            ("F1 (best)", report["f1"]), ("FPPI @ best F1", report["fppi"]),
            ("encounter rate (3 s)", report["encounter_rate"]),
            ("AP50 as the published code printed", legacy["ap50"])]
    rows += [(f"recall, targets {name} px ({report['targets_by_size'][name]})", value)
             for name, value in report["recall_by_size"].items()]
    lines = [f"scored frames {report['frames']}, targets {report['targets']},"
             f" detections {report['predictions']}"]
    lines += [f"  {name:<40}{format_value(value):>10}" for name, value in rows]
    if report.get("fps") is not None:
        lines.append(f"  speed: {report['fps']:.2f} scored frames/s, {report['fps_processed']:.2f} frames/s"
                     f" through backbone + neck ({report['seconds']:.1f} s)")
    return "\n".join(lines)
