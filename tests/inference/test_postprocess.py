"""Decoding, NMS and the letterbox mapping on hand-made head outputs."""

import numpy as np
import pytest
import torch

from transvisdrone.data.letterbox import apply_letterbox, letterbox_params
from transvisdrone.inference.postprocess import decode_predictions, postprocess
from transvisdrone.inference.raw_decoding import AnchorDecoder

ANCHORS = torch.tensor([[[10, 13], [16, 30], [33, 23]], [[30, 61], [62, 45], [59, 119]],
                        [[116, 90], [156, 198], [373, 326]]], dtype=torch.float32)
STRIDES = (8, 16, 32)
DECODER = AnchorDecoder(ANCHORS, STRIDES)


def empty_raw(num_classes: int = 2, size: int = 64) -> list[torch.Tensor]:
    """Raw outputs of one image with every objectness logit very negative."""
    raw = [torch.zeros(1, 3, size // s, size // s, 5 + num_classes) for s in STRIDES]
    for r in raw:
        r[..., 4] = -20.0
    return raw


def place(raw, level, anchor, gy, gx, cls, obj_logit=10.0):
    """Raw xywh = 0 decodes to a box centred on cell (gx, gy) with exactly the anchor's size."""
    raw[level][0, anchor, gy, gx, 4] = obj_logit
    raw[level][0, anchor, gy, gx, 5 + cls] = 10.0


def test_decode_layout_matches_yolov5_convention():
    raw = empty_raw()
    place(raw, level=0, anchor=1, gy=3, gx=5, cls=1)
    pred = decode_predictions(raw, DECODER)
    assert pred.shape == (1, 3 * (8 * 8 + 4 * 4 + 2 * 2), 7)
    best = pred[0, pred[0, :, 4].argmax()]
    torch.testing.assert_close(best[:4], torch.tensor([44.0, 28.0, 16.0, 30.0]))  # (5+0.5)*8, (3+0.5)*8


def test_postprocess_keeps_known_boxes_and_applies_class_aware_nms():
    raw = empty_raw()
    place(raw, 0, 0, 3, 5, cls=0)                 # box A, class 0
    place(raw, 0, 0, 3, 5 + 0, cls=0)             # same cell again: no duplicate
    place(raw, 0, 1, 3, 5, cls=0, obj_logit=5.0)  # overlaps A (IoU ~0.27 < 0.45): kept
    place(raw, 0, 0, 3, 6, cls=0, obj_logit=4.0)  # shifted by 8 px, IoU 0.11 with A: kept
    place(raw, 2, 0, 1, 1, cls=1)                 # big box of class 1
    det = postprocess(raw, DECODER, conf_threshold=0.25, iou_threshold=0.45)[0]
    assert len(det) == 4
    assert set(det.classes.tolist()) == {0, 1}
    np.testing.assert_allclose(det.boxes_xyxy[0], [39, 21.5, 49, 34.5], atol=1e-4)
    assert np.all(np.diff(det.scores) <= 0)
    strict = postprocess(raw, DECODER, conf_threshold=0.25, iou_threshold=0.2)[0]
    assert len(strict) == 3  # the 16x30 box overlapping A is now suppressed, the class-1 box is not


def test_class_filter_keeps_the_named_classes_only():
    raw = empty_raw()
    place(raw, 0, 0, 3, 5, cls=0)  # a drone
    place(raw, 2, 0, 1, 1, cls=1)  # a bird
    drones = postprocess(raw, DECODER, classes=[0])[0]
    assert drones.classes.tolist() == [0] and drones.boxes_xyxy.shape == (1, 4) and drones.scores.shape == (1,)
    assert postprocess(raw, DECODER, classes=[1])[0].classes.tolist() == [1]
    assert len(postprocess(raw, DECODER, classes=None)[0]) == 2


def test_confidence_filter_and_max_detections():
    raw = empty_raw()
    place(raw, 0, 0, 3, 5, cls=0, obj_logit=-2.0)  # score ~0.12
    assert len(postprocess(raw, DECODER, conf_threshold=0.25)[0]) == 0
    assert len(postprocess(raw, DECODER, conf_threshold=0.1)[0]) == 1
    for gx in range(8):
        place(raw, 0, 0, 0, gx, cls=0)
    assert len(postprocess(raw, DECODER, conf_threshold=0.25, iou_threshold=0.99,
                           max_detections=5)[0]) == 5


@pytest.mark.parametrize("orig", [(480, 640), (512, 320), (1080, 1920)])
def test_letterbox_round_trip_maps_boxes_to_original_pixels(orig):
    box = letterbox_params(orig, 640, 32, square=False)
    assert box.input_size[0] % 32 == 0 and box.input_size[1] % 32 == 0
    frame = np.zeros((*orig, 3), np.uint8)
    frame[100:140, 200:260] = 255
    image = apply_letterbox(frame, box)
    assert image.shape[:2] == box.input_size
    ys, xs = np.nonzero(image[..., 0] > 127)
    mapped = box.to_original(np.array([[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]]))
    np.testing.assert_allclose(mapped[0], [200, 100, 260, 140], atol=2.5 / box.scale)
    np.testing.assert_allclose(box.to_original(box.to_input(np.array([[1.0, 2, 30, 40]]))), [[1, 2, 30, 40]])


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_precision_outputs_are_decoded_and_suppressed_in_fp32(dtype):
    raw = empty_raw()
    place(raw, 0, 0, 3, 5, cls=0)
    place(raw, 2, 2, 1, 1, cls=1)
    pred = decode_predictions([r.to(dtype) for r in raw], DECODER)
    assert pred.dtype == torch.float32
    torch.testing.assert_close(pred, decode_predictions([r.to(dtype).float() for r in raw], DECODER))
    low = postprocess([r.to(dtype) for r in raw], DECODER)[0]  # NMS on CPU has no fp16/bf16 kernel
    assert len(low) == 2 and low.boxes_xyxy.dtype == np.float32
