"""Shared option types: bad values stop the command line with one line and exit code 2 before any work."""

import argparse

import pytest

from transvisdrone.cli import build_parser, main
from transvisdrone.commands import options

BAD = [
    (["detect", "clip.mp4", "--conf", "1.5"], "argument --conf: must be in [0, 1], got 1.5"),
    (["detect", "clip.mp4", "--iou", "-0.1"], "argument --iou: must be in [0, 1], got -0.1"),
    (["detect", "clip.mp4", "--conf", "high"], "argument --conf: expected a number, got 'high'"),
    (["detect", "clip.mp4", "--device", "gpu"], "argument --device: expected cpu, cuda, cuda:N or mps, got 'gpu'"),
    (["detect", "clip.mp4", "--max-frames", "0"], "argument --max-frames: must be an integer >= 1, got 0"),
    (["val", "--every", "0"], "argument --every: must be an integer >= 1, got 0"),
    (["val", "--conf", "2"], "argument --conf: must be in [0, 1], got 2"),
    (["demo", "--frames", "-3"], "argument --frames: must be an integer >= 1, got -3"),
    (["demo", "--img", "-64"], "argument --img: must be an integer >= 1, got -64"),
    (["benchmark", "--frames", "-1"], "argument --frames: must be an integer >= 1, got -1"),
    (["benchmark", "--device", "cuda:x"], "argument --device: expected cpu, cuda, cuda:N or mps, got 'cuda:x'"),
    (["info", "--frames", "0"], "argument --frames: must be an integer >= 1, got 0"),
    (["train", "--device", "0,x"], "argument --device: expected cpu, cuda, cuda:N or mps, got '0,x'"),
    (["synth", "out", "--fps", "0"], "argument --fps: must be > 0, got 0"),
    (["verifier", "harvest", "--data", "d.yaml", "--every", "0"], "argument --every: must be an integer >= 1"),
    (["verifier", "train", "crops.npz", "--epochs", "0"], "argument --epochs: must be an integer >= 1, got 0"),
    (["data", "hard-negatives", "p.json", "--radius", "-1"], "argument --radius: must be an integer >= 0, got -1"),
    (["aot-eval", "--gt", "g.json", "--results", "r.json", "--min-track-len", "-1"],
     "argument --min-track-len: must be an integer >= 0, got -1"),
]


@pytest.mark.parametrize(("argv", "message"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_a_bad_option_exits_2_with_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    command = " ".join(argv[:2] if argv[0] in ("verifier", "data") else argv[:1])
    assert exit_info.value.code == 2 and len(err) == 1
    assert err[0].startswith(f"transvisdrone {command}: error: {message}"), err[0]


def test_cuda_is_refused_where_it_is_not_available(monkeypatch, capsys):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(SystemExit) as exit_info:
        main(["detect", "clip.mp4", "--device", "cuda"])
    assert exit_info.value.code == 2
    assert "cuda: CUDA is not available on this machine (use --device cpu)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "--device", "0,1"])
    assert "cuda:0: CUDA is not available" in capsys.readouterr().err


def test_a_missing_cuda_device_is_refused(monkeypatch, capsys):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert options.device("cuda:0") == "cuda:0" and options.train_device("0") == "0"
    with pytest.raises(argparse.ArgumentTypeError, match="cuda:1: this machine has 1 CUDA device"):
        options.device("cuda:1")


IMG_COMMANDS = [["detect", "clip.mp4"], ["demo"], ["val"], ["export"], ["info"], ["benchmark"], ["train"],
                ["verifier", "harvest", "--data", "d.yaml"]]


@pytest.mark.parametrize("argv", IMG_COMMANDS, ids=[a[0] for a in IMG_COMMANDS])
def test_img_is_rounded_up_to_the_stride_with_a_warning(argv, capsys):
    assert build_parser().parse_args([*argv, "--img", "100"]).img == 128
    assert capsys.readouterr().err == "WARNING image size 100 must be a multiple of max stride 32, updating to 128\n"
    assert build_parser().parse_args([*argv, "--img", "96"]).img == 96
    assert capsys.readouterr().err == ""


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _commands(parser: argparse.ArgumentParser, prefix: str = "") -> dict[str, argparse.ArgumentParser]:
    """Every leaf command's parser, by its words ("detect", "data show")."""
    out = {}
    for name, sub in _subparsers(parser).items():
        nested = _commands(sub, f"{prefix}{name} ")
        out.update(nested or {f"{prefix}{name}": sub})
    return out


EXPECTED_TYPES = {
    "conf": options.probability, "iou": options.probability, "every": options.positive_int,
    "img": options.img_size, "img_size": options.img_size, "frames": options.positive_int,
    "batch": options.positive_int, "epochs": options.positive_int, "num_frames": options.positive_int,
    "max_frames": options.positive_int, "workers": options.non_negative_int, "cache_max_side": options.positive_int,
}


def test_every_command_checks_its_shared_options_alike():
    for words, parser in _commands(build_parser()).items():
        for action in parser._actions:
            if action.dest in EXPECTED_TYPES:
                assert action.type is EXPECTED_TYPES[action.dest], f"{words} --{action.dest}"
            if action.dest == "device":
                expected = options.train_device if words == "train" else options.device
                assert action.type is expected, words


def test_probability_and_counts_accept_their_edges():
    assert options.probability("0") == 0.0 and options.probability("1") == 1.0
    assert options.positive_int("1") == 1 and options.non_negative_int("0") == 0
    assert options.device("cpu") == "cpu"
