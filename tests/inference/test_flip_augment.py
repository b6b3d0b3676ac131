"""Flip test-time augmentation: mirrored outputs decode to mirrored boxes, and every path (clip
model, cached evaluation, streaming) gives the same, mirror-equivariant detections."""

import numpy as np
import pytest
import torch

from transvisdrone.api import Detector
from transvisdrone.config import ModelConfig
from transvisdrone.data.dataset_yaml import load_dataset_spec
from transvisdrone.data.sources import load_split
from transvisdrone.engine.evaluation import detect_video, eval_settings
from transvisdrone.errors import ConfigError
from transvisdrone.inference.flip_tta import merge_mirrors, mirror_raw
from transvisdrone.models import build_model
from transvisdrone.ops import decode_level
from transvisdrone.stream.engine import StreamingDetector
from transvisdrone.weights.format import shipped_weights


def assert_same(got, expected, atol=1e-3):
    assert [len(d) for d in got] == [len(d) for d in expected] and sum(len(d) for d in got) > 0
    for g, e in zip(got, expected, strict=True):
        distance = np.abs(g.boxes_xyxy[:, None] - e.boxes_xyxy[None]).max(axis=2)
        assert distance.min(axis=1).max() < atol and distance.min(axis=0).max() < atol
        np.testing.assert_allclose(np.sort(g.scores), np.sort(e.scores), atol=1e-4)


def test_mirrored_raw_outputs_decode_to_mirrored_boxes():
    torch.manual_seed(0)
    raw, anchors, stride = torch.randn(2, 3, 4, 5, 6), torch.rand(3, 2) * 50, 16
    plain = decode_level(raw, anchors, stride).view(2, 3, 4, 5, 6)
    mirrored = decode_level(mirror_raw(raw), anchors, stride).view(2, 3, 4, 5, 6).flip(3)
    torch.testing.assert_close(mirrored[..., 0], 5 * stride - plain[..., 0])  # cx -> canvas width - cx
    torch.testing.assert_close(mirrored[..., 1:], plain[..., 1:])
    torch.testing.assert_close(merge_mirrors([torch.cat([raw, mirror_raw(raw)])], mirror_raw)[0], raw)


def mirrored_back(detections, width: int):
    """Boxes found on mirror images, mapped back onto the images: x -> width - x."""
    for d in detections:
        d.boxes_xyxy[:, [0, 2]] = width - d.boxes_xyxy[:, [2, 0]]
    return detections


def test_augmented_detections_are_mirror_equivariant_where_plain_ones_are_not(synth_yaml):
    detector = Detector.from_weights(shipped_weights(), verifier=False)  # trained: its outputs see the image
    video = load_split(load_dataset_spec(synth_yaml), "val")[0]
    images = [video.frame(i) for i in range(8)]
    mirrors = [f[:, ::-1] for f in images]
    augmented = detector.predict(images, img_size=128, conf=0.05, augment=True)
    assert_same(mirrored_back(detector.predict(mirrors, img_size=128, conf=0.05, augment=True), 128), augmented)
    plain = detector.predict(images, img_size=128, conf=0.05)
    plain_of_mirrors = mirrored_back(detector.predict(mirrors, img_size=128, conf=0.05), 128)
    assert any(len(a) != len(b) or not np.allclose(np.sort(a.scores), np.sort(b.scores), atol=1e-3)
               for a, b in zip(plain, plain_of_mirrors, strict=True))


def confident_anchor_free_model() -> torch.nn.Module:
    """A tiny fresh T = 3 anchor-free model with its predictions scaled: a few detections per frame."""
    torch.manual_seed(0)
    model = build_model(ModelConfig.preset("n", num_frames=3, width_multiple=0.125, head="anchor_free")).eval()
    with torch.no_grad():
        for conv in model.head.box_preds:
            conv.weight.mul_(30)
        for conv in model.head.cls_preds:
            conv.weight.mul_(300)
            conv.bias.fill_(-0.5)  # from the prior (-4 to -7) to where a few cells pass conf 0.25
    return model


@pytest.mark.parametrize("head", ["yolov5", "anchor_free"])
def test_streaming_and_cached_evaluation_equal_the_clip_model_with_augment(synth_yaml, confident_model, head):
    model = confident_model if head == "yolov5" else confident_anchor_free_model()
    video = load_split(load_dataset_spec(synth_yaml), "val")[0]
    images = [video.frame(i) for i in range(8)]
    expected = Detector(model).predict(images, img_size=128, conf=0.25, augment=True)
    streamed = StreamingDetector.from_model(model, img_size=128, conf=0.25, augment=True).predict(images)
    assert_same(streamed, expected)
    settings = eval_settings(img_size=128, conf=0.25, iou=0.45, batch_size=3, augment=True)
    scored = [0, 3, 4, 7]
    cached, _ = detect_video(Detector(model), video, scored, settings)
    assert_same(cached, [expected[i] for i in scored])


def test_augment_is_refused_on_other_backends():
    with pytest.raises(ConfigError, match="PyTorch backend only"):
        StreamingDetector(object(), augment=True)
