"""The throughput benchmark: every mode reports fps, latency and a time split; RSS profile; command."""

import json

from transvisdrone.bench.runner import BenchConfig, format_table, rss_profile, run_benchmark
from transvisdrone.cli import main


def test_benchmark_reports_every_requested_mode():
    cfg = BenchConfig(scale="n", num_frames=3, img_size=64, repeats=2, frames=3, warmup=1, temporal_dim=8,
                      width_multiple=0.125,
                      modes=("yolov5", "naive_sliding", "streaming", "streaming_causal_cached", "non_overlapping"))
    report = run_benchmark(cfg, log=lambda line: None)
    modes = report["modes"]
    assert list(modes) == [*cfg.modes, "streaming_tdim8"]
    for m in modes.values():
        assert m["fps"] > 0 and m["latency_ms"] > 0 and len(m["fps_per_repeat"]) == 2
        assert set(m["split_ms_per_frame"]) == {"preprocess", "backbone_neck", "temporal", "head", "nms"}
    # what each mode computes per frame, in the order the design predicts
    flops = {k: v["gflops_per_frame"] for k, v in modes.items()}
    assert flops["yolov5"] < flops["streaming_tdim8"] < flops["streaming"] < flops["naive_sliding"]
    assert flops["streaming_causal_cached"] < flops["streaming"]
    assert "streaming/naive_sliding" in report["ratios"] and "streaming/naive_sliding" in format_table(report)


def test_rss_profile_samples_the_stream():
    points = rss_profile(BenchConfig(scale="n", num_frames=2, img_size=64, width_multiple=0.125), total=40, samples=4)
    assert points["frames"] == [1, 10, 20, 30, 40] and all(r > 0 for r in points["rss_mb"])


def test_benchmark_command_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["benchmark", "--model", "n", "--frames", "2", "--img", "64", "--repeats", "1", "--repeat-frames",
                 "2", "--warmup", "1", "--modes", "yolov5", "streaming", "--json-out", str(out)]) == 0
    report = json.loads(out.read_text())
    assert set(report["modes"]) == {"yolov5", "streaming"}
    assert report["command"].startswith("transvisdrone benchmark --model n --frames 2 --img 64")
    captured = capsys.readouterr()
    assert "streaming" in captured.out and "frame/s" in captured.err  # the progress bar


def test_benchmark_times_the_shipped_weights_by_default_and_says_how_long(tmp_path, capsys, monkeypatch):
    import torch

    from transvisdrone.bench import modes
    from transvisdrone.weights.format import model_from_weights, shipped_weights

    built = []
    original = modes.bench_model
    monkeypatch.setattr(modes, "bench_model", lambda *a, **k: built.append(original(*a, **k)) or built[-1])
    out = tmp_path / "bench.json"
    assert main(["benchmark", "--img", "64", "--repeats", "1", "--repeat-frames", "1", "--warmup", "1", "--modes",
                 "yolov5", "streaming", "--json-out", str(out), "--no-progress"]) == 0
    report = json.loads(out.read_text())
    assert report["config"]["weights"] == str(shipped_weights()) and report["config"]["num_frames"] == 5
    assert report["command"].startswith(f"transvisdrone benchmark --weights {shipped_weights()} --img 64")
    err = capsys.readouterr().err
    assert "2 modes x (5 warm-up + 1 x 5 timed frames)" in err and "the timed repeats will take about" in err
    shipped = model_from_weights(shipped_weights()).state_dict()
    timed = [m for m in built if m.num_frames == 5]  # streaming: the shipped weights themselves
    assert timed and all(torch.equal(v, timed[0].state_dict()[k]) for k, v in shipped.items())
    assert [m.num_frames for m in built if m.num_frames == 1] == [1]  # yolov5: a fresh T = 1 of its scale


def test_benchmark_model_and_weights_exclude_each_other(capsys):
    assert main(["benchmark", "--model", "n", "--weights", "w.safetensors"]) == 2
    assert "give one" in capsys.readouterr().err
    assert main(["benchmark", "--frames", "3"]) == 2
    assert "--frames goes with --model" in capsys.readouterr().err
