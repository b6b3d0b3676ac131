"""Hard negatives: mining them from predictions, the CSV list, and drawing them in training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from transvisdrone.cli import main
from transvisdrone.data.clips import FramePools, draw_train_frames
from transvisdrone.data.config import DataConfig
from transvisdrone.data.dataset import ClipDataset
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.hard_negatives import (
    HardNegative,
    mine_hard_negatives,
    read_hard_negatives,
    with_neighbours,
    write_hard_negatives,
)
from transvisdrone.data.sources import load_split
from transvisdrone.errors import ConfigError, DataError
from transvisdrone.metrics.frames import FramePredictions, FrameTruth
from transvisdrone.metrics.predictions_file import PredictionsFile, write_predictions_file

BOX = [[1.0, 1.0, 9.0, 9.0]]


def _predictions() -> PredictionsFile:
    """bird frames 0 and 4 fired on (0.5, 0.7), bird frame 8 only weakly, drone frame 2 holds a target."""
    frames = [("bird", 0, [], [0.5]), ("bird", 4, [], [0.7]), ("bird", 8, [], [0.05]),
              ("bird", 12, [], []), ("drone", 2, BOX, [0.9])]
    truths = [FrameTruth(v, f, gt, [0] * len(gt)) for v, f, gt, _ in frames]
    preds = [FramePredictions(v, f, BOX * len(s), s, [0] * len(s)) for v, f, _, s in frames]
    return PredictionsFile(truths, preds, {})


def test_mining_keeps_target_free_frames_fired_on_with_their_neighbours() -> None:
    assert mine_hard_negatives(_predictions(), conf=0.1) == [HardNegative("bird", 0, 0.5), HardNegative("bird", 4, 0.7)]
    rows = with_neighbours(mine_hard_negatives(_predictions(), conf=0.1), radius=2)
    assert [r.frame for r in rows] == [0, 1, 2, 3, 4, 5, 6]  # none before frame 0
    assert {r.frame: r.score for r in rows}[2] == 0.7  # a shared neighbour keeps the higher score
    assert all(r.video == "bird" for r in rows)


def test_list_round_trips_and_bad_rows_name_their_line(tmp_path: Path) -> None:
    rows = with_neighbours(mine_hard_negatives(_predictions(), conf=0.1), radius=1)
    path = write_hard_negatives(tmp_path / "hard.csv", rows)
    assert read_hard_negatives(path) == rows
    path.write_text("video,frame,score\nbird,3,0.5\nbird,x,0.5\n")
    with pytest.raises(DataError, match=r"hard.csv: line 3: expected video,frame,score"):
        read_hard_negatives(path)
    path.write_text("clip,frame\n")
    with pytest.raises(DataError, match="line 1: expected the header"):
        read_hard_negatives(path)


def test_hard_share_of_the_negative_draws() -> None:
    pools = FramePools(
        positive=np.array([[0, f] for f in range(100)]),
        negative=np.array([[1, f] for f in range(1000)]),
        unlabelled=np.zeros((0, 2), np.int64),
        hard_negative=np.array([[1, f] for f in range(10)]),
    )
    rng = np.random.default_rng(0)
    drawn = draw_train_frames(pools, 0.6, 0.0, rng, hard_negative_share=0.5)
    negatives = drawn[drawn[:, 0] == 1, 1]
    assert len(drawn) == 250 and len(negatives) == 150
    assert (negatives < 10).sum() >= 75  # 75 hard draws (with replacement: 10 frames) plus chance hits
    plain = draw_train_frames(pools, 0.6, 0.0, rng, hard_negative_share=0.0)
    assert (plain[plain[:, 0] == 1, 1] < 10).sum() < 10


def test_training_draws_the_listed_negatives(pos_neg_yaml: Path, tmp_path: Path, cache_dir: str) -> None:
    videos = load_split(load_dataset_spec(pos_neg_yaml), "train", cache_dir)
    hard = write_hard_negatives(tmp_path / "hard.csv", [HardNegative("neg", f, 0.5) for f in (3, 4)])
    cfg = DataConfig(img_size=64, cache_dir=cache_dir, negative_fraction=0.5, hard_negatives=str(hard),
                     hard_negative_share=1.0)
    ds = ClipDataset(videos, cfg, train=True, num_frames=2)
    negatives = ds.items[ds.items[:, 0] == 0, 1]
    assert len(negatives) == 24 and set(negatives.tolist()) == {3, 4}
    assert ds.pools.hard_negative.tolist() == [[0, 3], [0, 4]]


def test_lists_that_do_not_fit_the_split_are_refused(pos_neg_yaml: Path, tmp_path: Path, cache_dir: str) -> None:
    videos = load_split(load_dataset_spec(pos_neg_yaml), "train", cache_dir)
    boxed = int(ClipDataset(videos, DataConfig(img_size=64, cache_dir=cache_dir), True, num_frames=2).items[0, 1])
    for rows, message in (([HardNegative("elsewhere", 3, 0.5)], "not in the training split"),
                          ([HardNegative("pos", boxed, 0.5)], "none of its 1 frames is a known drone-free")):
        hard = write_hard_negatives(tmp_path / "hard.csv", rows)
        cfg = DataConfig(img_size=64, cache_dir=cache_dir, negative_fraction=0.5, hard_negatives=str(hard))
        with pytest.raises(DataError, match=message):
            ClipDataset(videos, cfg, train=True, num_frames=2)
    with pytest.raises(ConfigError, match="needs negative_fraction"):
        DataConfig(hard_negatives=str(hard))


def test_cli_writes_the_list(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    contents = _predictions()
    predictions = write_predictions_file(tmp_path / "predictions.json", contents.truths, contents.predictions)
    out = tmp_path / "hard.csv"
    assert main(["data", "hard-negatives", str(predictions), "--conf", "0.1", "--radius", "1", "--out", str(out)]) == 0
    assert "2 of 4 target-free scored frames" in capsys.readouterr().out
    assert [r.frame for r in read_hard_negatives(out)] == [0, 1, 3, 4, 5]
    assert main(["data", "hard-negatives", str(tmp_path / "missing.json")]) == 2
