"""Decoding per head type: the anchor-free head's bin distributions and boxes, the decoder a config
selects, and mirroring the anchor-free head's outputs for flip test-time augmentation."""

import math

import numpy as np
import torch

from transvisdrone.config import ModelConfig
from transvisdrone.inference.flip_tta import merge_mirrors, mirror_anchor_free_raw
from transvisdrone.inference.postprocess import decode_predictions, postprocess
from transvisdrone.inference.raw_decoding import AnchorDecoder, AnchorFreeDecoder, raw_decoder
from transvisdrone.ops import DFL_BINS, decode_anchor_free_level, dfl_distances

STRIDES = (8, 16, 32)


def bins(distance: float) -> torch.Tensor:
    """Bin logits whose expectation is `distance`: its mass split between the two bins either side."""
    left = math.floor(distance)
    probs = torch.full((DFL_BINS,), 1e-12)
    probs[left] += 1 - (distance - left)
    if left + 1 < DFL_BINS:
        probs[left + 1] += distance - left
    return probs.log()


def test_dfl_decode_of_known_distributions():
    uniform = torch.zeros(4 * DFL_BINS)
    torch.testing.assert_close(dfl_distances(uniform), torch.full((4,), (DFL_BINS - 1) / 2))
    known = torch.cat([bins(0.0), bins(2.5), bins(7.25), bins(DFL_BINS - 1.0)])
    torch.testing.assert_close(dfl_distances(known), torch.tensor([0.0, 2.5, 7.25, DFL_BINS - 1.0]))


def constructed_raw(num_classes: int = 2, size: int = 64) -> list[torch.Tensor]:
    """One image: every class logit very low but at cell (gy 1, gx 2) of the stride-8 level, class 1."""
    raw = [torch.zeros(1, 1, size // s, size // s, 4 * DFL_BINS + num_classes) for s in STRIDES]
    for r in raw:
        r[..., 4 * DFL_BINS:] = -20.0
    raw[0][0, 0, 1, 2, :4 * DFL_BINS] = torch.cat([bins(1.0), bins(2.0), bins(3.0), bins(0.5)])
    raw[0][0, 0, 1, 2, 4 * DFL_BINS + 1] = 5.0
    return raw


def test_decoded_boxes_of_a_constructed_raw_output():
    raw = constructed_raw()
    pred = decode_predictions(raw, AnchorFreeDecoder(STRIDES))
    assert pred.shape == (1, 8 * 8 + 4 * 4 + 2 * 2, 5 + 2)
    row = pred[0, 1 * 8 + 2]  # cell centre (20, 12) px; sides 1, 2, 3, 0.5 strides
    torch.testing.assert_close(row[:4], torch.tensor([28.0, 6.0, 32.0, 20.0]))  # x 12..44, y -4..16
    torch.testing.assert_close(row[4:], torch.tensor([1.0, 0.0, 1 / (1 + math.exp(-5.0))]), atol=1e-6, rtol=0)
    det = postprocess(raw, AnchorFreeDecoder(STRIDES), conf_threshold=0.25)[0]
    assert det.classes.tolist() == [1]
    np.testing.assert_allclose(det.boxes_xyxy[0], [12, -4, 44, 16], atol=1e-4)
    np.testing.assert_allclose(det.scores, [1 / (1 + math.exp(-5.0))], atol=1e-6)


def test_the_config_picks_the_decoder():
    assert isinstance(raw_decoder(ModelConfig.preset("n")), AnchorDecoder)
    free = raw_decoder(ModelConfig.preset("n", head="anchor_free", p2=True))
    assert isinstance(free, AnchorFreeDecoder) and free.strides == (4, 8, 16, 32)


def test_mirrored_anchor_free_outputs_decode_to_mirrored_boxes():
    torch.manual_seed(0)
    raw, stride = torch.randn(2, 1, 4, 5, 4 * DFL_BINS + 2) * 3, 16
    plain = decode_anchor_free_level(raw, stride).view(2, 4, 5, 7)
    mirrored = decode_anchor_free_level(mirror_anchor_free_raw(raw), stride).view(2, 4, 5, 7).flip(2)
    torch.testing.assert_close(mirrored[..., 0], 5 * stride - plain[..., 0])  # cx -> canvas width - cx
    torch.testing.assert_close(mirrored[..., 1:], plain[..., 1:])
    merged = merge_mirrors([torch.cat([raw, mirror_anchor_free_raw(raw)])], mirror_anchor_free_raw)[0]
    torch.testing.assert_close(merged, raw)
