"""The `val` command and the cached-feature evaluation loop."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from transvisdrone.api import Detector
from transvisdrone.cli import main
from transvisdrone.config import ModelConfig
from transvisdrone.data.clips import clip_indices
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.letterbox import letterbox_params
from transvisdrone.data.sources import load_split
from transvisdrone.engine.evaluation import detect_video, eval_settings, evaluate_videos
from transvisdrone.inference.clip_runner import InferenceSettings, frame_to_tensor
from transvisdrone.inference.postprocess import Detections, postprocess
from transvisdrone.inference.raw_decoding import raw_decoder
from transvisdrone.models import build_model
from transvisdrone.weights.format import save_weights

KEYS = ("ap50", "ap50_all_point", "ap50_coco", "ap50_95", "precision", "recall", "f1", "fppi", "frames",
        "targets", "fps", "fps_processed", "recall_by_size", "legacy_published_ap", "encounter_rate")
TIMING = ("fps", "fps_processed", "seconds", "frames_processed", "unlabelled_skipped", "videos", "settings")


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("weights") / "tiny.safetensors"
    save_weights(build_model(ModelConfig.preset("n", num_frames=3, width_multiple=0.125)), path)
    return path


@pytest.fixture(scope="module")
def val_run(tmp_path_factory: pytest.TempPathFactory, synth_yaml: Path, weights: Path) -> Path:
    out = tmp_path_factory.mktemp("val")
    argv = ["val", "--weights", str(weights), "--data", str(synth_yaml), "--split", "test", "--img", "128",
            "--every", "4", "--out", str(out / "run"), "--json-out", str(out / "copy.json"), "--no-progress",
            "--cache-dir", str(out / "cache")]
    assert main(argv) == 0
    return out


def _naive(detector: Detector, video, frames: list[int], settings: InferenceSettings) -> list[Detections]:
    """The full clip model once per scored frame: T backbone passes each."""
    box = letterbox_params(video.frame_size, settings.img_size, max(detector.cfg.strides), square=False)
    results = []
    with torch.inference_mode():
        for f in frames:
            indices = clip_indices(f, detector.cfg.num_frames)
            clip = torch.stack([frame_to_tensor(video.frame(i), box) for i in indices])
            raw = [level[:, -1] for level in detector.model(clip[None])]
            results += postprocess(raw, raw_decoder(detector.cfg), [box], settings.conf, settings.iou,
                                   settings.max_detections)
    return results


def test_val_writes_every_output(val_run: Path, synth_yaml: Path) -> None:
    run = val_run / "run"
    for name in ("metrics.json", "predictions.json", "pr_curve.png", "f1_curve.png", "fppi_curve.png"):
        assert (run / name).is_file(), name
    report = json.loads((run / "metrics.json").read_text())
    assert all(k in report for k in KEYS)
    assert report == json.loads((val_run / "copy.json").read_text())
    assert set(report["recall_by_size"]) == {"<16", "16-32", "32-64", ">64"}
    assert "ap50" in report["legacy_published_ap"]
    assert report["fps"] > 0 and report["fps_processed"] >= report["fps"]
    videos = load_split(load_dataset_spec(synth_yaml), "test")
    expected = sum(len([f for f in v.frames_of_interest() if f % 4 == 0]) for v in videos)
    assert report["frames"] == expected


def test_val_augment_scores_the_augmented_detections(val_run: Path, synth_yaml: Path, weights: Path,
                                                     tmp_path: Path) -> None:
    argv = ["val", "--weights", str(weights), "--data", str(synth_yaml), "--split", "test", "--img", "128",
            "--every", "4", "--out", str(tmp_path), "--no-progress", "--cache-dir", str(val_run / "cache"),
            "--augment"]
    assert main(argv) == 0
    report = json.loads((tmp_path / "metrics.json").read_text())
    assert report["settings"]["augment"] is True
    assert json.loads((val_run / "run" / "metrics.json").read_text())["settings"]["augment"] is False
    frames = json.loads((tmp_path / "predictions.json").read_text())["frames"]
    video = load_split(load_dataset_spec(synth_yaml), "test", str(val_run / "cache"))[0]
    entry = next(e for e in frames if e["video"] == video.name and e["frame"] == 8)
    settings = eval_settings(img_size=128, conf=0.001, iou=0.6, augment=True)
    expected, _ = detect_video(Detector.from_weights(weights), video, [8], settings)
    # the five best distinct scores: this untrained model's many near-equal boxes tie in NMS, and which of
    # them survive changes with the batch's float rounding (the thread count)
    best = [np.unique(np.round(np.asarray(s, np.float64), 5))[-5:] for s in (entry["scores"], expected[0].scores)]
    np.testing.assert_allclose(*best, atol=2e-5)


def test_every_scores_every_kth_frame(val_run: Path) -> None:
    frames = json.loads((val_run / "run" / "predictions.json").read_text())["frames"]
    scored = sorted(e["frame"] for e in frames)
    assert scored and all(f % 4 == 0 for f in scored)
    assert scored == list(range(0, scored[-1] + 1, 4))


def test_rescoring_predictions_gives_identical_metrics(val_run: Path, tmp_path: Path) -> None:
    source = val_run / "run" / "predictions.json"
    assert main(["val", "--predictions", str(source), "--out", str(tmp_path)]) == 0
    first = json.loads((val_run / "run" / "metrics.json").read_text())
    second = json.loads((tmp_path / "metrics.json").read_text())
    assert second["fps"] is None
    def scores(report: dict) -> dict:
        return {k: v for k, v in report.items() if k not in TIMING}

    assert scores(first) == scores(second)
    assert (tmp_path / "pr_curve.png").is_file()


def test_cached_features_match_full_clip_model(synth_yaml: Path, weights: Path) -> None:
    detector = Detector.from_weights(weights)
    video = load_split(load_dataset_spec(synth_yaml), "val")[0]
    frames = [0, 1, 3, 7, 8, 9, 15]
    # no suppression and no cap: an untrained model's tied scores make NMS's choice among equals arbitrary
    settings = eval_settings(img_size=128, conf=0.01, iou=1.0, batch_size=3, max_detections=10_000)
    cached, processed = detect_video(detector, video, frames, settings)
    assert processed == len({i for f in frames for i in clip_indices(f, 3)})
    naive = _naive(detector, video, frames, settings)
    assert len(cached) == len(naive) == len(frames)
    for a, b in zip(cached, naive, strict=True):
        assert len(a.scores) == len(b.scores) > 0
        assert _distance(a, b) < 1e-3 and _distance(b, a) < 1e-3


def _distance(a: Detections, b: Detections) -> float:
    """Largest distance from a detection of `a` to its nearest in `b`, over (class, score, box) rows."""
    rows_a, rows_b = (np.concatenate([d.classes[:, None] * 1e3, d.scores[:, None], d.boxes_xyxy], axis=1)
                      for d in (a, b))
    return float(np.abs(rows_a[:, None] - rows_b[None]).max(axis=2).min(axis=1).max())


def test_evaluate_videos_counts(synth_yaml: Path, weights: Path) -> None:
    detector = Detector.from_weights(weights)
    videos = load_split(load_dataset_spec(synth_yaml), "val")
    result = evaluate_videos(detector, videos, every=1, settings=eval_settings(img_size=128), progress=False)
    assert len(result.truths) == len(result.predictions) == sum(len(v.frames_of_interest()) for v in videos)
    assert result.frames_processed == len(result.truths)  # every frame scored: each read once
    assert set(result.fps) == {v.name for v in videos}


def test_evaluation_releases_each_video_once_scored(synth_yaml: Path, weights: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    videos = load_split(load_dataset_spec(synth_yaml), "val")  # no cache: decoded on the fly
    released = []
    for video in videos:
        monkeypatch.setattr(video.reader, "release", lambda name=video.name: released.append(name))
    evaluate_videos(Detector.from_weights(weights), videos, every=4, settings=eval_settings(img_size=128),
                    progress=False)
    assert released == [v.name for v in videos]  # else every reader keeps its recent full-size frames


def test_evaluation_scores_only_the_chosen_classes(synth_yaml: Path) -> None:
    torch.manual_seed(0)
    cfg = ModelConfig.preset("n", num_frames=3, width_multiple=0.125, num_classes=2, names=["drone", "bird"])
    detector = Detector.from_config(cfg)
    with torch.no_grad():
        for conv in detector.model.head.m:
            conv.bias.normal_(0.0, 2.0)
    video = load_split(load_dataset_spec(synth_yaml), "val")[0]
    every, _ = detect_video(detector, video, [0, 5, 10], eval_settings(img_size=128, conf=0.1))
    birds, _ = detect_video(detector, video, [0, 5, 10], eval_settings(img_size=128, conf=0.1, classes=(1,)))
    assert {0, 1} <= set(np.concatenate([d.classes for d in every]).tolist())
    assert [d.classes.tolist() for d in birds] == [[1] * int((d.classes == 1).sum()) for d in every]


def test_no_cache_decodes_the_videos_and_gives_the_cached_runs_predictions(val_run: Path, synth_yaml: Path,
                                                                             weights: Path, tmp_path: Path) -> None:
    argv = ["val", "--weights", str(weights), "--data", str(synth_yaml), "--split", "test", "--img", "128",
            "--every", "4", "--out", str(tmp_path / "run"), "--no-progress", "--no-cache",
            "--cache-dir", str(tmp_path / "cache")]
    assert main(argv) == 0
    assert not (tmp_path / "cache").exists()
    cached = json.loads((val_run / "run" / "predictions.json").read_text())["frames"]
    decoded = json.loads((tmp_path / "run" / "predictions.json").read_text())["frames"]
    assert decoded == cached


def test_no_cache_with_a_shrunk_cache_is_refused(synth_yaml: Path, weights: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["val", "--weights", str(weights), "--data", str(synth_yaml), "--no-cache", "--cache-max-side", "64",
            "--out", str(tmp_path / "run"), "--no-progress"]
    assert main(argv) == 2
    assert "--no-cache" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["missing_weights", "missing_split", "no_inputs", "bad_predictions", "bad_class"])
def test_errors_exit_2(case: str, synth_yaml: Path, weights: Path, tmp_path: Path,
                       capsys: pytest.CaptureFixture[str]) -> None:
    base = ["val", "--out", str(tmp_path / "out"), "--no-progress", "--img", "128"]
    argv = {
        "missing_weights": base + ["--weights", str(tmp_path / "none.safetensors"),
                                   "--data", str(synth_yaml)],
        "missing_split": base + ["--weights", str(weights), "--data", str(synth_yaml), "--split", "holdout"],
        "no_inputs": base,
        "bad_predictions": base + ["--predictions", str(tmp_path / "none.json")],
        "bad_class": base + ["--weights", str(weights), "--data", str(synth_yaml), "--classes", "bird"],
    }[case]
    assert main(argv) == 2
    err = capsys.readouterr().err
    named = {"missing_weights": "none.safetensors", "missing_split": "holdout", "no_inputs": "--data",
             "bad_predictions": "none.json", "bad_class": "'bird'"}[case]
    assert "error" in err and named in err


def test_val_runs_weights_trained_on_native_windows_at_each_videos_own_size(
        synth_yaml: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import transvisdrone.inference.clip_runner as clip_runner

    native = tmp_path / "native.safetensors"
    save_weights(build_model(ModelConfig.preset("n", num_frames=3, width_multiple=0.125)), native,
                 metadata={"img_size": "64", "native_windows": "true"})
    inputs = []
    original = clip_runner.frame_to_tensor
    monkeypatch.setattr(clip_runner, "frame_to_tensor", lambda frame, box: inputs.append(box.input_size)
                        or original(frame, box))
    argv = ["val", "--weights", str(native), "--data", str(synth_yaml), "--split", "test", "--every", "8",
            "--out", str(tmp_path / "run"), "--no-progress", "--cache-dir", str(tmp_path / "cache")]
    assert main(argv) == 0
    assert set(inputs) == {(96, 128)}  # the 128x96 synthetic frames at their own size, not 64 px
    timing = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert timing["settings"]["img"] is None


def test_evaluation_with_a_verifier_rescores_each_frame_on_its_clip(synth_yaml: Path, weights: Path,
                                                                    tmp_path: Path) -> None:
    from transvisdrone.inference.verify import verify
    from transvisdrone.models.verifier import ClipVerifier, VerifierConfig
    from transvisdrone.weights.verifier_file import save_verifier

    video = load_split(load_dataset_spec(synth_yaml), "val")[0]
    frames, settings = [0, 5, 9], eval_settings(img_size=128, conf=0.001)
    torch.manual_seed(1)
    verifier = ClipVerifier(VerifierConfig(num_frames=3, width=8)).eval()
    plain = Detector.from_weights(weights)
    alone, _ = detect_video(plain, video, frames, settings)
    checked, _ = detect_video(Detector(plain.model, verifier=verifier), video, frames, settings)
    for frame, before, after in zip(frames, alone, checked, strict=True):
        expected = verify(verifier, [video.frame(i) for i in clip_indices(frame, 3)], before, settings.conf)
        assert 0 < len(after) <= 20 and after.scores.max() <= before.scores.max()
        np.testing.assert_allclose(after.scores, expected.scores, atol=1e-6)
    save_verifier(verifier, tmp_path / "verifier.safetensors")
    argv = ["val", "--weights", str(weights), "--data", str(synth_yaml), "--split", "val", "--img", "128",
            "--every", "4", "--out", str(tmp_path / "run"), "--no-progress", "--cache-dir", str(tmp_path / "cache"),
            "--verifier", str(tmp_path / "verifier.safetensors")]
    assert main(argv) == 0
    report = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert report["settings"]["verifier"] == str(tmp_path / "verifier.safetensors")


def test_the_verifier_crops_frames_of_a_shrunk_cache_at_the_source_size(synth_yaml: Path, weights: Path,
                                                                         tmp_path: Path, monkeypatch) -> None:
    import transvisdrone.inference.clip_runner as clip_runner
    from transvisdrone.models.verifier import ClipVerifier, VerifierConfig

    video = load_split(load_dataset_spec(synth_yaml), "val", str(tmp_path / "cache"), cache_max_side=64)[0]
    assert video.frame(0).shape[:2] == (48, 64) and video.frame_size == (96, 128)
    seen = []
    monkeypatch.setattr(clip_runner, "verify_clips", lambda model, clips, dets, conf: seen.extend(clips) or dets)
    detector = Detector(Detector.from_weights(weights).model, verifier=ClipVerifier(VerifierConfig(num_frames=3)))
    detect_video(detector, video, [0, 6], eval_settings(img_size=128))
    assert len(seen) == 2 and all(f.shape[:2] == (96, 128) for frames in seen for f in frames)
