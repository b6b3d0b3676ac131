"""The streaming engine equals the clip model on each frame's causal clip; batching, resets, caches."""

import numpy as np
import pytest
import torch

from transvisdrone.api import Detector
from transvisdrone.config import ModelConfig, TemporalConfig
from transvisdrone.data.clips import clip_indices
from transvisdrone.data.letterbox import letterbox_params
from transvisdrone.errors import ConfigError, DataError
from transvisdrone.inference.clip_runner import frame_to_tensor
from transvisdrone.models import build_model
from transvisdrone.models.newest_frame import all_frames_block, newest_frame_block
from transvisdrone.stream.caches import Ring
from transvisdrone.stream.engine import StreamingDetector


def sharp_model(num_frames: int, head: str = "yolov5", **temporal) -> torch.nn.Module:
    """A tiny model whose temporal blocks matter: peaky attention and a strong position bias.

    Freshly initialised blocks are nearly the identity, so a wrong frame order would go unseen.
    """
    torch.manual_seed(0)
    cfg = ModelConfig.preset("n", num_frames=num_frames, width_multiple=0.125, head=head,
                             temporal=TemporalConfig(**temporal))
    model = build_model(cfg).eval()
    with torch.no_grad():
        for block in model.temporal or []:
            for layer in block.layers:
                layer.attn.relative_position_bias_table.normal_(0, 2.0)
                layer.attn.qkv.weight.mul_(4)
                layer.attn.proj.weight.mul_(4)
    return model


def random_frames(count: int, size=(96, 128), seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 255, (*size, 3), dtype=np.uint8) for _ in range(count)]


def clip_reference(model, frames, square=False, img_size=128) -> list[list[torch.Tensor]]:
    """Per frame, the clip model's raw outputs of the last frame of its causal clip."""
    box = letterbox_params(frames[0].shape[:2], img_size, 32, square=square)
    x = torch.stack([frame_to_tensor(f, box) for f in frames])
    with torch.no_grad():
        return [[r[:, -1] for r in model(x[clip_indices(f, model.num_frames)][None])] for f in range(len(frames))]


def engine_raw(engine: StreamingDetector, frames, *more_streams) -> list[list[torch.Tensor]]:
    """Raw head outputs (the detections' input) of the engine per step, streams stacked on dim 0."""
    streams = [frames, *more_streams]
    boxes = [letterbox_params(s[0].shape[:2], engine.img_size, 32, square=engine.square) for s in streams]
    backend, outs = engine.backend, []
    engine.reset()
    with torch.inference_mode():
        for i, step in enumerate(zip(*streams, strict=True)):
            x = torch.stack([frame_to_tensor(f, b) for f, b in zip(step, boxes, strict=True)])
            outs.append(backend.head(backend.mix(backend.extract(x), torch.tensor([i == 0] * len(streams)))))
    return outs


def max_error(a, b) -> float:
    return max(float((x - y).abs().max()) for fa, fb in zip(a, b, strict=True) for x, y in zip(fa, fb, strict=True))


@pytest.mark.parametrize("num_frames", [1, 3, 5])
@pytest.mark.parametrize("causal", [False, True])
def test_streaming_equals_clip_model(num_frames, causal):
    model = sharp_model(num_frames, causal=causal)
    frames = random_frames(num_frames + 4)
    ref = clip_reference(model, frames)
    assert max_error(engine_raw(StreamingDetector.from_model(model, img_size=128), frames), ref) < 1e-4
    if num_frames > 1:  # the check has teeth: the clip of another frame differs by far more
        assert max_error(ref[1:], ref[:-1]) > 1e-3


@pytest.mark.parametrize("num_frames", [1, 3])
def test_anchor_free_streaming_equals_clip_model_and_detector_predict(num_frames):
    model = sharp_model(num_frames, head="anchor_free")
    frames = random_frames(num_frames + 3)
    ref = clip_reference(model, frames)
    assert max_error(engine_raw(StreamingDetector.from_model(model, img_size=128), frames), ref) < 1e-4
    if num_frames > 1:
        assert max_error(ref[1:], ref[:-1]) > 1e-3
    expected = Detector(model).predict(frames, img_size=128, conf=0.005)
    got = StreamingDetector.from_model(model, img_size=128, conf=0.005).predict(frames)
    assert [len(d) for d in got] == [len(d) for d in expected] and sum(len(d) for d in got) > 0
    for g, e in zip(got, expected, strict=True):
        distance = np.abs(g.boxes_xyxy[:, None] - e.boxes_xyxy[None]).max(axis=2)  # D,D
        assert distance.min(axis=1).max() < 1e-2 and distance.min(axis=0).max() < 1e-2
        np.testing.assert_allclose(np.sort(g.scores), np.sort(e.scores), atol=1e-4)


def test_streaming_equals_clip_model_with_reduced_temporal_width():
    model = sharp_model(3, temporal_dim=16)
    frames = random_frames(6)
    assert max_error(engine_raw(StreamingDetector.from_model(model, img_size=128), frames),
                     clip_reference(model, frames)) < 1e-4


def test_streaming_detections_equal_detector_predict(confident_model):
    model = confident_model
    frames = random_frames(7)
    expected = Detector(model).predict(frames, img_size=128, conf=0.25)
    got = StreamingDetector.from_model(model, img_size=128, conf=0.25).predict(frames)
    assert [len(d) for d in got] == [len(d) for d in expected] and sum(len(d) for d in got) > 0
    for g, e in zip(got, expected, strict=True):
        # equal scores may come in either order: every box has a twin on the other side
        distance = np.abs(g.boxes_xyxy[:, None] - e.boxes_xyxy[None]).max(axis=2)  # D,D
        assert distance.min(axis=1).max() < 1e-2 and distance.min(axis=0).max() < 1e-2
        np.testing.assert_allclose(np.sort(g.scores), np.sort(e.scores), atol=1e-4)


def test_clip_stride_uses_every_second_frame():
    model = sharp_model(3)
    frames = random_frames(8)
    box = letterbox_params(frames[0].shape[:2], 128, 32, square=False)
    x = torch.stack([frame_to_tensor(f, box) for f in frames])
    engine = StreamingDetector.from_model(model, stride=2, img_size=128)
    got = engine_raw(engine, frames)
    with torch.no_grad():
        ref = [[r[:, -1] for r in model(x[clip_indices(f, 3, stride=2)][None])] for f in range(len(frames))]
    assert max_error(got, ref) < 1e-4


def test_several_streams_batched_equal_one_at_a_time():
    model = sharp_model(3)
    a, b = random_frames(5, seed=1), random_frames(5, size=(80, 128), seed=2)
    together = engine_raw(StreamingDetector.from_model(model, num_streams=2, img_size=128), a, b)
    for stream, frames in enumerate((a, b)):
        alone = engine_raw(StreamingDetector.from_model(model, img_size=128, square=True), frames)
        assert max_error([[r[stream:stream + 1] for r in step] for step in together], alone) < 1e-4


def test_resetting_one_stream_restarts_only_that_stream(confident_model):
    model = confident_model
    a, b = random_frames(6, seed=3), random_frames(6, seed=4)
    engine = StreamingDetector.from_model(model, num_streams=2, img_size=128, conf=0.25)
    for fa, fb in zip(a[:3], b[:3], strict=True):
        engine.update([fa, fb])
    engine.reset(1)
    results = [engine.update([fa, fb]) for fa, fb in zip(a[3:], b[3:], strict=True)]
    single = StreamingDetector.from_model(model, img_size=128, conf=0.25, square=True)
    fresh_b, whole_a = single.predict(b[3:]), single.predict(a)[3:]
    for r, eb, ea in zip(results, fresh_b, whole_a, strict=True):
        assert sorted(r[1].scores.round(4).tolist()) == sorted(eb.scores.round(4).tolist())
        assert sorted(r[0].scores.round(4).tolist()) == sorted(ea.scores.round(4).tolist())


def test_streams_needing_different_inputs_are_refused_without_square():
    engine = StreamingDetector.from_model(sharp_model(3), num_streams=2, img_size=128, square=False)
    with pytest.raises(DataError, match="square=True"):
        engine.update(random_frames(1, size=(96, 128)) + random_frames(1, size=(128, 64)))


def test_frame_size_change_mid_stream_is_an_error():
    engine = StreamingDetector.from_model(sharp_model(3), img_size=128)
    engine(random_frames(1)[0])
    with pytest.raises(DataError, match="stream 0"):
        engine(random_frames(1, size=(64, 64))[0])


def test_layer_cache_equals_clip_model_for_one_layer_blocks():
    model = sharp_model(3, causal=True, depth=1)
    frames = random_frames(6)
    engine = StreamingDetector.from_model(model, cache_layers=True, img_size=128)
    assert max_error(engine_raw(engine, frames), clip_reference(model, frames)) < 1e-4


def test_layer_cache_is_causal_and_differs_from_the_clip_model_beyond_one_layer():
    model = sharp_model(3, causal=True)
    frames = random_frames(7)
    engine = StreamingDetector.from_model(model, cache_layers=True, img_size=128)
    cached = engine_raw(engine, frames)
    changed = engine_raw(engine, frames[:5] + random_frames(2, seed=9))
    assert max_error(cached[:5], changed[:5]) == 0.0  # later frames never reach earlier results
    assert max_error(cached, clip_reference(model, frames)) > 1e-4


def test_layer_cache_needs_a_causal_model():
    with pytest.raises(ConfigError, match="causal"):
        StreamingDetector.from_model(sharp_model(3), cache_layers=True)


def test_temporal_window_shorter_than_the_clip_is_refused():
    model = sharp_model(5, window_size=(3, 8, 8))
    engine = StreamingDetector.from_model(model, img_size=128)
    with pytest.raises(ConfigError, match="window"):
        engine(random_frames(1)[0])


def test_newest_frame_block_matches_the_block_on_uneven_maps():
    model = sharp_model(5, causal=True)
    x = torch.randn(2, 5, model.temporal[0].layers[0].norm1.normalized_shape[0], 13, 19)
    with torch.no_grad():
        ref = model.temporal[0](x.flatten(0, 1)).view(2, 5, *x.shape[2:])[:, -1]
        # activations reach ~30 here (sharpened weights): float32 rounding is ~1e-5 of that
        torch.testing.assert_close(newest_frame_block(model.temporal[0], x), ref, atol=5e-4, rtol=1e-4)


def test_all_frames_block_matches_the_block():
    model = sharp_model(3, temporal_dim=8)
    with torch.no_grad():
        for block, c in zip(model.temporal, (32, 64, 128), strict=True):
            x = torch.randn(6, c, 12, 20)  # 2 clips of 3 frames
            torch.testing.assert_close(all_frames_block(block, x), block(x), atol=5e-4, rtol=1e-4)


def test_ring_keeps_the_last_frames_in_order_and_fills_fresh_streams():
    ring = Ring(3, dim=1)
    for v in range(5):
        ring.push(torch.tensor([[float(v)], [10.0 + v]]), fresh=torch.tensor([False, v == 3]))
    assert ring.window().squeeze(-1).tolist() == [[2.0, 3.0, 4.0], [13.0, 13.0, 14.0]]
    assert ring.window(stride=2).squeeze(-1).tolist() == [[2.0, 4.0], [13.0, 14.0]]


def test_detector_stream_yields_results_per_frame_with_tracks(confident_model):
    model = confident_model  # a few confident detections per frame, to start tracks
    frames = random_frames(5)
    detector = Detector(model)
    results = list(detector.stream(frames, img_size=128, conf=0.25))
    expected = StreamingDetector.from_model(model, img_size=128, conf=0.25).predict(frames)
    assert [r.index for r in results] == list(range(5)) and results[0].track_ids is None
    assert [len(r.detections) for r in results] == [len(e) for e in expected]
    tracked = list(detector.stream(frames, img_size=128, conf=0.25, track=True))
    assert all(len(r.track_ids) == len(r.detections) for r in tracked)
    assert any((r.track_ids > 0).any() for r in tracked)
