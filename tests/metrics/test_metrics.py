"""Detection metrics: hand-worked cases, the published-code comparison, files, curves, and
agreement with two independent implementations (podm, pycocotools) on random data."""

from __future__ import annotations

import json

import numpy as np
import pytest

from transvisdrone.errors import DataError
from transvisdrone.metrics.curves import save_curves
from transvisdrone.metrics.encounters import encounter_rate
from transvisdrone.metrics.evaluate import FramePredictions, FrameTruth, evaluate
from transvisdrone.metrics.legacy import legacy_published_ap
from transvisdrone.metrics.predictions_file import (
    read_predictions_file,
    score_predictions_file,
    write_predictions_file,
)

BOX = [0.0, 0.0, 10.0, 10.0]
NO_BOXES = np.zeros((0, 4))


def truth(frame: int, boxes: list, classes: list | None = None, video: str = "v") -> FrameTruth:
    return FrameTruth(video, frame, np.array(boxes, dtype=float).reshape(-1, 4),
                      [0] * len(boxes) if classes is None else classes)


def preds(frame: int, boxes: list, scores: list, classes: list | None = None, video: str = "v",
          track_ids: list | None = None) -> FramePredictions:
    return FramePredictions(video, frame, np.array(boxes, dtype=float).reshape(-1, 4), scores,
                            [0] * len(boxes) if classes is None else classes, track_ids)


def test_hand_worked_ap_and_missed_frame_counted_once() -> None:
    # frame 0: target, a hit (0.9) and a miss (0.8); frame 1: target, no prediction at all;
    # frame 2: no target, a miss (0.7). Ranked: TP, FP, FP over 2 targets:
    # precision 1, 1/2, 1/3; recall 1/2, 1/2, 1/2.
    truths = [truth(0, [BOX]), truth(1, [BOX]), truth(2, [])]
    predictions = [preds(0, [BOX, [50, 50, 60, 60]], [0.9, 0.8]), preds(2, [BOX], [0.7])]
    m = evaluate(truths, predictions)
    assert m.targets == 2 and m.frames == 3 and m.predictions == 3
    assert m.ap50 == pytest.approx(6 / 11)  # 11-point: r = 0..0.5 reach precision 1, r >= 0.6 nothing
    assert m.ap50_all_point == pytest.approx(0.5)  # recall 0 -> 0.5 at precision 1
    assert m.ap50_coco == pytest.approx(51 / 101)  # 101-point: r = 0.00..0.50
    assert m.ap50_95 == pytest.approx(51 / 101)  # exact boxes: the same at every IoU
    # F1: 2/3 at 0.9, 1/2 at 0.8, 0.4 at 0.7 -> best at 0.9 with no false positive
    assert (m.conf_best_f1, m.precision, m.recall) == (0.9, 1.0, 0.5)
    assert m.f1 == pytest.approx(2 / 3) and m.fppi == 0.0
    # the published code counts frame 1's target twice: recall 1/3; its AP is the area under
    # precision 1 up to recall 1/3, then a line to 0 at recall 1: 1/3 + (2/3 * 1/3) / 2 = 4/9
    legacy = legacy_published_ap(truths, predictions)
    assert legacy["targets_counted"] == 3
    assert legacy["ap50"] == pytest.approx(4 / 9, abs=0.01)


def test_best_f1_point_fppi_and_interpolations() -> None:
    # one target per frame; ranked TP .9, FP .85, TP .8, TP .7, FP .6 over 4 targets
    truths = [truth(f, [BOX]) for f in range(4)]
    far = [40, 40, 50, 50]
    predictions = [preds(0, [BOX], [0.9]), preds(1, [far], [0.85]), preds(2, [BOX], [0.8]),
                   preds(3, [BOX, far], [0.7, 0.6])]
    m = evaluate(truths, predictions)
    # P/R/F1 by confidence: .9 1/.25/.4, .85 .5/.25/.33, .8 .67/.5/.57, .7 .75/.75/.75, .6 .6/.75/.67
    assert m.conf_best_f1 == 0.7
    assert (m.precision, m.recall, m.f1) == pytest.approx((0.75, 0.75, 0.75))
    assert m.fppi == pytest.approx(1 / 4)  # one FP (frame 1) above 0.7, 4 frames
    # 11-point: r in {0, .1, .2} -> 1; r in {.3 .. .7} -> .75; r >= .8 -> 0
    assert m.ap50 == pytest.approx((3 + 5 * 0.75) / 11)
    # all-point: .25 * 1 + .25 * .75 + .25 * .75
    assert m.ap50_all_point == pytest.approx(0.625)
    # 101-point: 26 points up to .25 at 1, 50 points up to .75 at .75
    assert m.ap50_coco == pytest.approx((26 + 50 * 0.75) / 101)
    assert m.curves.fppi[-1] == pytest.approx(2 / 4) and m.curves.recall[-1] == pytest.approx(0.75)


def test_greedy_by_score_one_to_one_and_fallback_to_free_target() -> None:
    # one target; the 0.9 box (IoU 0.8) takes it before the exact 0.6 box, which becomes a FP
    m = evaluate([truth(0, [BOX])], [preds(0, [BOX, [0, 0, 10, 8]], [0.6, 0.9])])
    assert m.ap50_all_point == pytest.approx(1.0) and m.conf_best_f1 == 0.9 and m.fppi == 0.0
    # two overlapping targets: the 0.8 box overlaps the first most (0.67) but it is taken, so it
    # matches the second (IoU 70/130 = 0.54): both are true positives
    t1, t2 = [0, 0, 10, 10], [0, 5, 10, 15]
    m = evaluate([truth(0, [t1, t2])], [preds(0, [[0, 1, 10, 11], [0, 2, 10, 12]], [0.9, 0.8])])
    assert m.recall == 1.0 and m.precision == 1.0


def test_ap50_95_counts_only_thresholds_the_overlap_reaches() -> None:
    # IoU 0.72: a hit at 0.50, 0.55, 0.60, 0.65, 0.70; a miss at the five stricter thresholds
    m = evaluate([truth(0, [[0, 0, 100, 100]])], [preds(0, [[0, 0, 100, 72]], [0.5])])
    assert m.ap50 == 1.0 and m.ap50_95 == pytest.approx(0.5)


def test_classes_are_matched_separately_and_averaged_over_classes_with_targets() -> None:
    # class-1 box on a class-0 target: a FP of class 1 (no targets: AP undefined) and a miss of class 0
    m = evaluate([truth(0, [BOX, [20, 20, 30, 30]], [0, 2])],
                 [preds(0, [BOX, [20, 20, 30, 30]], [0.9, 0.8], [1, 2])])
    assert m.per_class[0].ap50 == 0.0 and m.per_class[2].ap50 == 1.0
    assert m.per_class[1].ap50 is None and m.per_class[1].predictions == 1
    assert m.ap50 == pytest.approx(0.5)
    assert set(m.to_dict()["per_class"]) == {"0", "1", "2"}


def test_recall_by_size_bins_by_longer_side_at_best_f1() -> None:
    sides = [10, 16, 40, 64]  # bins <16, 16-32, 32-64, >64 (64 itself falls in >64)
    boxes = [[100 * i, 0, 100 * i + 5, s] for i, s in enumerate(sides)]
    m = evaluate([truth(0, boxes)], [preds(0, [boxes[1], boxes[3]], [0.9, 0.8])])
    assert m.targets_by_size == {"<16": 1, "16-32": 1, "32-64": 1, ">64": 1}
    assert m.recall_by_size == {"<16": 0.0, "16-32": 1.0, "32-64": 0.0, ">64": 1.0}
    assert m.per_class[0].recall_by_size == m.recall_by_size
    # per class: a missed 20 px target of class 1 shows in its own bins and halves the overall 16-32
    m = evaluate([truth(0, [*boxes, [900, 0, 920, 20]], [0, 0, 0, 0, 1])], [preds(0, [boxes[1]], [0.9])])
    assert m.per_class[1].recall_by_size == {"<16": None, "16-32": 0.0, "32-64": None, ">64": None}
    assert m.recall_by_size["16-32"] == 0.5


def test_degenerate_datasets() -> None:
    m = evaluate([truth(0, [BOX]), truth(1, [BOX])], [])
    assert (m.ap50, m.ap50_coco, m.precision, m.recall, m.f1, m.fppi) == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert m.conf_best_f1 is None and m.recall_by_size["<16"] == 0.0
    m = evaluate([truth(0, [])], [preds(0, [BOX], [0.5])])
    assert m.ap50 is None and m.precision is None and m.fppi is None and m.targets == 0
    json.dumps(m.to_dict())  # None -> null, no NaN


def test_bad_input_names_the_frame() -> None:
    with pytest.raises(DataError, match="frame 7: predictions for a frame without ground truth"):
        evaluate([truth(0, [BOX])], [preds(7, [BOX], [0.5])])
    with pytest.raises(DataError, match="frame 0: ground truth given twice"):
        evaluate([truth(0, [BOX]), truth(0, [BOX])], [])
    with pytest.raises(DataError, match="frame 3: predicted scores has 1 entries but there are 2 boxes"):
        preds(3, [BOX, BOX], [0.5])
    with pytest.raises(DataError, match="x2 < x1"):
        truth(0, [[10, 0, 0, 10]])
    with pytest.raises(DataError, match="ground truth is empty"):
        evaluate([], [])


def test_predictions_file_round_trip_and_errors(tmp_path) -> None:
    truths = [truth(0, [BOX]), truth(4, [BOX]), truth(8, [])]
    predictions = [preds(0, [BOX, [30, 30, 40, 40]], [0.9, 0.3], track_ids=[1, 2]), preds(8, [BOX], [0.4])]
    for name in ("predictions.json", "predictions.json.gz"):
        path = write_predictions_file(tmp_path / name, truths, predictions, fps={"v": 30})
        contents = read_predictions_file(path)
        assert [t.key for t in contents.truths] == [("v", 0), ("v", 4), ("v", 8)]
        assert contents.fps == {"v": 30.0} and contents.predictions[0].track_ids.tolist() == [1, 2]
        assert score_predictions_file(path).to_dict() == evaluate(truths, predictions).to_dict()
    entry = json.loads((tmp_path / "predictions.json").read_text())["frames"][0]
    assert set(entry) == {"video", "frame", "boxes_xyxy", "scores", "classes", "track_ids", "gt_boxes_xyxy",
                          "gt_classes"}
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "transvisdrone-predictions", "version": 1, "frames": [{"video": "v"}]}')
    with pytest.raises(DataError, match=r"bad.json: frames\[0\]: missing frame, boxes_xyxy"):
        read_predictions_file(bad)
    bad.write_text("{not json")
    with pytest.raises(DataError, match="bad.json: not valid JSON"):
        read_predictions_file(bad)
    with pytest.raises(DataError, match="no such predictions file"):
        read_predictions_file(tmp_path / "absent.json")


def test_curves_are_written(tmp_path) -> None:
    m = evaluate([truth(f, [BOX]) for f in range(3)], [preds(f, [BOX, [20, 20, 30, 30]], [0.9 - f / 10, 0.5])
                                                         for f in range(3)])
    paths = save_curves(m, tmp_path / "curves")
    assert [p.name for p in paths] == ["pr_curve.png", "f1_curve.png", "fppi_curve.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def test_encounter_rate_without_range() -> None:
    # every 4th frame scored at 10 fps (3 s = 30 frames); target 1 missed at frame 40, target 2 always hit
    frames = range(0, 100, 4)
    truths = [FrameTruth("v", f, [BOX, [50, 50, 60, 60]], [0, 0], [1, 2]) for f in frames]
    second = [50, 50, 60, 60]
    predictions = [preds(f, [BOX, second], [0.9, 0.8], track_ids=[5, 6 if f < 60 else 7]) if f != 40
                   else preds(f, [second], [0.8], track_ids=[6]) for f in frames]
    rate = encounter_rate(truths, predictions, fps=10, conf_threshold=0.5)
    by_target = {t.target_id: t for t in rate.targets}
    assert by_target[1].longest_run_frames == 96 - 44 + 1  # frames 44..96; 0..36 spans only 37
    assert by_target[2].longest_run_frames == 97 and rate.rate == 1.0
    # the track of target 2 changes at frame 60: runs 0..56 (57 frames) and 60..96 (37)
    tracked = encounter_rate(truths, predictions, fps=10, conf_threshold=0.5, same_track=True)
    assert {t.target_id: t.longest_run_frames for t in tracked.targets} == {1: 53, 2: 57}
    # at 30 fps 3 s is 90 frames: only target 2's untracked 97-frame run qualifies
    assert encounter_rate(truths, predictions, fps={"v": 30}, conf_threshold=0.5).detected == 1
    # a high threshold drops every detection
    assert encounter_rate(truths, predictions, fps=10, conf_threshold=0.95).rate == 0.0
    with pytest.raises(DataError, match="without target_ids"):
        encounter_rate([truth(0, [BOX, BOX])], [], fps=10, conf_threshold=0.5)


def _random_dataset(seed: int, frames: int = 60, classes: int = 2) -> tuple[list, list]:
    """Targets in disjoint grid cells (so VOC's and the greedy matching rule agree), jittered
    hits, duplicates and false positives with random scores; the target count of each class is
    odd and not a multiple of 5, so no recall lands exactly on an interpolation point."""
    rng = np.random.default_rng(seed)
    truths, predictions = [], []
    for f in range(frames):
        cells = rng.choice(16, size=rng.integers(0, 4), replace=False)
        boxes = np.array([[64 * (c % 4) + 10, 64 * (c // 4) + 10, 64 * (c % 4) + 10 + rng.uniform(12, 40),
                           64 * (c // 4) + 10 + rng.uniform(12, 40)] for c in cells]).reshape(-1, 4)
        truths.append(FrameTruth("v", f, boxes, rng.integers(0, classes, len(boxes))))
        hit = rng.random(len(boxes)) < 0.8
        jitter = rng.normal(0, 4, (len(boxes), 4))
        dup = rng.random(len(boxes)) < 0.2
        noise = rng.uniform(0, 200, (rng.integers(0, 3), 2))
        false_boxes = np.hstack([noise, noise + 15])
        pred_boxes = np.concatenate([boxes[hit] + jitter[hit], boxes[dup] + 2, false_boxes])
        pred_boxes[:, 2:] = np.maximum(pred_boxes[:, 2:], pred_boxes[:, :2] + 1)
        pred_classes = np.concatenate([truths[-1].classes[hit], truths[-1].classes[dup],
                                       rng.integers(0, classes, len(noise))])
        scores = np.concatenate([rng.uniform(0.3, 1, hit.sum()), rng.uniform(0, 0.8, dup.sum()),
                                 rng.uniform(0, 0.7, len(noise))])
        predictions.append(FramePredictions("v", f, pred_boxes, scores, pred_classes))
    for c in range(classes):
        while (count := sum(int((t.classes == c).sum()) for t in truths)) % 2 == 0 or count % 5 == 0:
            t = next(t for t in truths if (t.classes == c).any())
            drop = np.flatnonzero(t.classes == c)[0]  # its hits become false positives
            t.boxes_xyxy, t.classes = np.delete(t.boxes_xyxy, drop, axis=0), np.delete(t.classes, drop)
    return truths, predictions


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_voc_ap_matches_podm(seed: int) -> None:
    podm_metrics = pytest.importorskip("podm.metrics")
    truths, predictions = _random_dataset(seed)
    gold = [podm_metrics.BoundingBox.of_bbox(t.frame, int(c), *b) for t in truths
            for b, c in zip(t.boxes_xyxy.tolist(), t.classes, strict=True)]
    found = [podm_metrics.BoundingBox.of_bbox(p.frame, int(c), *b, score=float(s)) for p in predictions
             for b, c, s in zip(p.boxes_xyxy.tolist(), p.classes, p.scores, strict=True)]
    m = evaluate(truths, predictions)
    methods = {"ap50": podm_metrics.MethodAveragePrecision.ElevenPointsInterpolation,
               "ap50_all_point": podm_metrics.MethodAveragePrecision.AllPointsInterpolation}
    for key, method in methods.items():
        reference = podm_metrics.get_pascal_voc_metrics(gold, found, 0.5, method)
        for c, r in reference.items():
            assert getattr(m.per_class[c], key) == pytest.approx(r.ap, abs=1e-12), (key, c)
        assert getattr(m, key) == pytest.approx(podm_metrics.MetricPerClass.mAP(reference), abs=1e-12)


def _xywh(box_xyxy: list[float]) -> list[float]:
    return [box_xyxy[0], box_xyxy[1], box_xyxy[2] - box_xyxy[0], box_xyxy[3] - box_xyxy[1]]


@pytest.mark.parametrize("seed", [3, 4])
def test_coco_ap_matches_pycocotools(seed: int, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("pycocotools")
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    truths, predictions = _random_dataset(seed)
    annotations = []
    for t in truths:
        for b, c in zip(t.boxes_xyxy.tolist(), t.classes, strict=True):
            annotations.append({"id": len(annotations) + 1, "image_id": t.frame, "category_id": int(c),
                                "bbox": _xywh(b), "area": (b[2] - b[0]) * (b[3] - b[1]), "iscrowd": 0})
    coco = COCO()
    coco.dataset = {"images": [{"id": t.frame} for t in truths], "annotations": annotations,
                    "categories": [{"id": 0}, {"id": 1}]}
    coco.createIndex()
    detections = coco.loadRes([{"image_id": p.frame, "category_id": int(c), "bbox": _xywh(b),
                                "score": float(s)} for p in predictions
                               for b, c, s in zip(p.boxes_xyxy.tolist(), p.classes, p.scores, strict=True)])
    evaluator = COCOeval(coco, detections, "bbox")
    evaluator.params.maxDets = [1, 10, 1000]  # keep every prediction
    evaluator.evaluate(), evaluator.accumulate()
    precision = evaluator.eval["precision"][:, :, :, 0, -1]  # T, R, K at area "all"
    m = evaluate(truths, predictions)
    for c in (0, 1):
        assert m.per_class[c].ap50_coco == pytest.approx(precision[0, :, c].mean(), abs=1e-12)
        assert m.per_class[c].ap50_95 == pytest.approx(precision[:, :, c].mean(), abs=1e-12)
    assert m.ap50_95 == pytest.approx(precision.mean(), abs=1e-12)
    capsys.readouterr()  # pycocotools prints progress
