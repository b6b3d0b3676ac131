"""Scale-aware tiling (`inference.tiles`, `stream.tiled`): tiles cover the frame with cores that partition
it, a drone cut by a seam is found once, a frame that fits one tile gives exactly the untiled result,
and tiled streaming equals tiled clip scoring."""

from __future__ import annotations

import numpy as np
import pytest

from transvisdrone.api import Detector
from transvisdrone.errors import ConfigError
from transvisdrone.inference.postprocess import Detections
from transvisdrone.inference.tiles import cut_tiles, merge_tiles, plan_tiles


def _random_frames(count: int, size: tuple[int, int], seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 255, (*size, 3), dtype=np.uint8)
    return [np.roll(base, 3 * k, axis=1) for k in range(count)]


def _dets(boxes: list[list[float]], scores: list[float]) -> Detections:
    return Detections(np.array(boxes, np.float32).reshape(-1, 4), np.array(scores, np.float32),
                      np.zeros(len(scores), np.int64))


@pytest.mark.parametrize("frame_size,scale", [((300, 1000), 1.0), ((640, 2000), 2.0), ((1080, 1920), 1.5)])
def test_tiles_cover_the_frame_and_their_cores_partition_it(frame_size, scale):
    grid = plan_tiles(frame_size, scale, 320)
    h, w = grid.image_size
    assert (h, w) == (round(frame_size[0] / scale), round(frame_size[1] / scale)) and grid.tiled
    sizes = {(x1 - x0, y1 - y0) for x0, y0, x1, y1 in grid.windows}
    assert sizes == {(min(320, w), min(320, h))}  # one tile size: the tiles batch as streams
    covered = np.zeros((h, w), np.int32)
    owned = np.zeros((h, w), np.int32)
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    for (x0, y0, x1, y1), (cx0, cy0, cx1, cy1) in zip(grid.windows, grid.cores, strict=True):
        covered[y0:y1, x0:x1] += 1
        owned += (xs >= cx0) & (xs < cx1) & (ys >= cy0) & (ys < cy1)
        assert x0 <= cx0 and cx1 <= x1 and y0 <= cy0 and cy1 <= y1  # a core lies inside its tile
    assert covered.min() >= 1 and (owned == 1).all()
    tiles = cut_tiles(np.zeros((*frame_size, 3), np.uint8), grid)
    assert len(tiles) == grid.grid[0] * grid.grid[1] and {t.shape[:2] for t in tiles} == {sizes.pop()[::-1]}


def test_a_drone_cut_by_a_seam_is_found_once():
    grid = plan_tiles((256, 600), 1.0, 320, overlap=40)  # two tiles, x 0-320 and 280-600, the seam at x = 300
    assert grid.windows == ((0, 0, 320, 256), (280, 0, 600, 256)) and grid.cores[0][2] == 300
    drone = [290.0, 100.0, 306.0, 112.0]  # across the seam, wholly inside both tiles (16 px < 40 px overlap)
    left = _dets([drone], [0.9])
    right = _dets([[drone[0] - 280, 100, drone[2] - 280, 112]], [0.8])
    merged = merge_tiles([left, right], grid, None, iou=0.45, max_detections=300)
    np.testing.assert_allclose(merged.boxes_xyxy, [drone])
    np.testing.assert_allclose(merged.scores, [0.9])
    cut = _dets([[0.0, 100, 26, 112]], [0.95])  # the right tile sees only the part of it past x = 280
    merged = merge_tiles([left, cut], grid, None, iou=0.45, max_detections=300)
    assert len(merged) == 1 and merged.scores[0] == np.float32(0.9)  # the cut part's centre is not its tile's
    surer = _dets([[288.0, 99, 304, 111]], [0.95])  # the whole frame saw it too, at least half as sure: its box
    merged = merge_tiles([left, right], grid, surer, iou=0.45, max_detections=300)
    np.testing.assert_allclose(merged.boxes_xyxy, surer.boxes_xyxy)
    np.testing.assert_allclose(merged.scores, [0.95])
    unsure = _dets([[288.0, 99, 304, 111]], [0.3])  # less than half as sure: the tile's box, once
    merged = merge_tiles([left, right], grid, unsure, iou=0.45, max_detections=300)
    np.testing.assert_allclose(merged.boxes_xyxy, [drone])
    np.testing.assert_allclose(merged.scores, [0.9])
    large = _dets([[100.0, 20, 400, 200], [282.0, 97, 308, 114]], [0.6, 0.7])  # 300 px: beyond any one tile
    merged = merge_tiles([left, right], grid, large, iou=0.45, max_detections=300)  # the 300 px box holds the drone
    np.testing.assert_allclose(merged.boxes_xyxy, [[282.0, 97, 308, 114], [100.0, 20, 400, 200]])  # but is not it
    np.testing.assert_allclose(merged.scores, [0.9, 0.6])


def test_the_whole_frame_keeps_what_no_tile_found_and_its_box_of_what_one_found_less_surely():
    grid = plan_tiles((256, 600), 1.0, 320, overlap=40)
    drone = [290.0, 100.0, 306.0, 112.0]
    left, right = _dets([drone], [0.3]), _dets([[10.0, 100, 26, 112]], [0.2])  # the same drone, low scores
    coarse = _dets([[286.0, 98, 302, 110], [500.0, 200, 530, 230]], [0.8, 0.6])  # it again, and a 30 px drone
    merged = merge_tiles([left, right], grid, coarse, iou=0.45, max_detections=300)  # no tile found the second
    np.testing.assert_allclose(merged.boxes_xyxy, coarse.boxes_xyxy)  # a zoomed drone: the tile boxes it badly
    np.testing.assert_allclose(merged.scores, [0.8, 0.6])
    other_class = Detections(coarse.boxes_xyxy[:1], coarse.scores[:1], np.ones(1, np.int64))
    merged = merge_tiles([left, right], grid, other_class, iou=0.45, max_detections=300)
    assert sorted(merged.classes.tolist()) == [0, 1] and sorted(merged.scores.tolist()) == pytest.approx([0.3, 0.8])
    surer_tile = merge_tiles([_dets([drone], [0.9]), right], grid, _dets([[288.0, 99, 304, 111]], [0.4]), iou=0.45,
                             max_detections=300)  # the tile at least twice as sure: its box, its score
    np.testing.assert_allclose(surer_tile.boxes_xyxy, [drone])
    np.testing.assert_allclose(surer_tile.scores, [0.9])


def test_scale_and_overlap_are_checked():
    for scale in (0, -1.0, float("nan"), True):
        with pytest.raises(ConfigError, match="tile scale"):
            plan_tiles((100, 100), scale, 64)
    with pytest.raises(ConfigError, match="overlap"):
        plan_tiles((100, 100), 1.0, 64, overlap=64)


def test_a_frame_that_fits_one_tile_gives_exactly_the_untiled_result(confident_model):
    detector = Detector(confident_model)
    frames = _random_frames(5, (96, 128))
    plain = detector.predict(frames, img_size=128, conf=0.25)
    tiled = detector.predict(frames, img_size=128, conf=0.25, tile_scale=1.0)
    assert sum(len(d) for d in plain) > 0
    for p, t in zip(plain, tiled, strict=True):
        np.testing.assert_array_equal(p.boxes_xyxy, t.boxes_xyxy)
        np.testing.assert_array_equal(p.scores, t.scores)
    streamed = [r.detections for r in detector.stream(frames, img_size=128, conf=0.25, tile_scale=1.0)]
    for p, s in zip(plain, streamed, strict=True):
        np.testing.assert_allclose(np.sort(p.scores), np.sort(s.scores), atol=1e-4)


def test_tiled_streaming_equals_tiled_clip_scoring(confident_model):
    detector = Detector(confident_model)
    frames = _random_frames(5, (96, 288))  # at scale 1 and 128 px tiles: 3 tiles and the whole frame
    expected = detector.predict(frames, img_size=128, conf=0.25, tile_scale=1.0)
    engine, _ = detector.stream_engine(img_size=128, conf=0.25, tile_scale=1.0)
    got = [engine(frame) for frame in frames]
    assert engine.grid.grid == (3, 1) and "tiles 3x1 at scale 1" in engine.tiling
    assert sum(len(d) for d in expected) > 0
    untiled = detector.predict(frames, img_size=128, conf=0.25)
    assert any(len(e) != len(u) or not np.allclose(e.scores, u.scores) for e, u in zip(expected, untiled, strict=True))
    for g, e in zip(got, expected, strict=True):
        assert len(g) == len(e)
        distance = np.abs(g.boxes_xyxy[:, None] - e.boxes_xyxy[None]).max(axis=2)  # D,D
        assert distance.min(axis=1).max() < 1e-2 and distance.min(axis=0).max() < 1e-2
        np.testing.assert_allclose(np.sort(g.scores), np.sort(e.scores), atol=1e-4)


def test_evaluation_tiles_frames_as_predict_does_and_val_says_so(confident_model, synth_yaml, tmp_path, capsys):
    from transvisdrone.cli import main
    from transvisdrone.data.clips import clip_indices
    from transvisdrone.data.dataset_yaml import load_dataset_spec
    from transvisdrone.data.sources import load_split
    from transvisdrone.engine.evaluation import detect_video, eval_settings

    detector = Detector(confident_model)
    video = load_split(load_dataset_spec(synth_yaml), "test")[0]  # 128x96 frames: 2x1 tiles of 64 px at scale 1
    scored = [3, 7, 11]
    got, processed = detect_video(detector, video, scored, eval_settings(img_size=64, conf=0.25, tile_scale=1.0))
    frames = [video.frame(i) for i in range(12)]
    expected = detector.predict(frames, img_size=64, conf=0.25, tile_scale=1.0)
    needed = {i for f in scored for i in clip_indices(f, detector.cfg.num_frames, 1)}
    assert processed == len(needed) < 12 and sum(len(d) for d in got) > 0  # only the scored clips' frames
    for g, i in zip(got, scored, strict=True):
        assert len(g) == len(expected[i])
        np.testing.assert_allclose(np.sort(g.scores), np.sort(expected[i].scores), atol=1e-4)
    weights = tmp_path / "tiny.safetensors"
    detector.save(weights)
    assert main(["val", "--weights", str(weights), "--data", str(synth_yaml), "--img", "64", "--tile-scale", "1",
                 "--out", str(tmp_path / "val"), "--no-progress", "--cache-dir", str(tmp_path / "cache")]) == 0
    out = capsys.readouterr().out
    assert "tiles at scale 1 (+ the whole frame)" in out
    assert main(["val", "--weights", str(weights), "--data", str(synth_yaml), "--tile-scale", "1",
                 "--cache-max-side", "64", "--out", str(tmp_path / "v2")]) == 2
