"""Letterbox resize: keep the aspect ratio, pad to a multiple of the stride (or to a square)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Letterbox:
    """The transform from original frame pixels to network-input pixels: `x_in = x * scale + pad_x`.

    Attributes:
        scale: Resize factor applied to both axes.
        pad_x: Left padding in input pixels (whole pixels).
        pad_y: Top padding in input pixels (whole pixels).
        orig_size: Original frame (height, width).
        input_size: Network input (height, width).
    """

    scale: float
    pad_x: int
    pad_y: int
    orig_size: tuple[int, int]
    input_size: tuple[int, int]

    def to_original(self, boxes_xyxy: np.ndarray) -> np.ndarray:
        """Map Array[N, 4] boxes from input pixels back to original-frame pixels, clipped to the frame."""
        out = np.asarray(boxes_xyxy, dtype=np.float64).copy()
        out[:, [0, 2]] = (out[:, [0, 2]] - self.pad_x) / self.scale
        out[:, [1, 3]] = (out[:, [1, 3]] - self.pad_y) / self.scale
        out[:, [0, 2]] = out[:, [0, 2]].clip(0, self.orig_size[1])
        out[:, [1, 3]] = out[:, [1, 3]].clip(0, self.orig_size[0])
        return out

    def to_input(self, boxes_xyxy: np.ndarray) -> np.ndarray:
        """Map Array[N, 4] boxes from original-frame pixels to input pixels."""
        out = np.asarray(boxes_xyxy, dtype=np.float64).copy()
        out[:, [0, 2]] = out[:, [0, 2]] * self.scale + self.pad_x
        out[:, [1, 3]] = out[:, [1, 3]] * self.scale + self.pad_y
        return out


def letterbox_params(orig_size: tuple[int, int], img_size: int | None, stride: int = 32, square: bool = True,
                     scaleup: bool = True) -> Letterbox:
    """The letterbox that fits a frame of `orig_size` (h, w) into `img_size` on its longer side.

    With `square` the input is `img_size x img_size` (training, batching); otherwise each side is
    padded only to the next multiple of `stride` (faster inference on wide video). Without
    `scaleup` a frame smaller than `img_size` keeps its size (padded only), as YOLOv5's letterbox.
    `img_size=None` keeps every frame at its own size: the native resolution of weights trained
    with `DataConfig.native_windows`.
    """
    h, w = orig_size
    img_size = max(h, w) if img_size is None else img_size
    scale = min(img_size / h, img_size / w)
    if not scaleup:
        scale = min(scale, 1.0)
    new_h, new_w = round(h * scale), round(w * scale)
    if square:
        in_h = in_w = int(np.ceil(img_size / stride) * stride)
    else:
        in_h, in_w = (int(np.ceil(s / stride) * stride) for s in (new_h, new_w))
    left, top = int(round((in_w - new_w) / 2 - 0.1)), int(round((in_h - new_h) / 2 - 0.1))
    return Letterbox(scale, left, top, (h, w), (in_h, in_w))


def apply_letterbox(image: np.ndarray, box: Letterbox, pad_value: int = 114) -> np.ndarray:
    """Resize and pad Array[H, W, C] uint8 to `box.input_size` with YOLOv5's grey (114) border."""
    in_h, in_w = box.input_size
    new_w, new_h = round(box.orig_size[1] * box.scale), round(box.orig_size[0] * box.scale)
    if (new_h, new_w) != image.shape[:2]:
        image = cv2.resize(image, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    top, left = int(box.pad_y), int(box.pad_x)
    return cv2.copyMakeBorder(image, top, in_h - new_h - top, left, in_w - new_w - left, cv2.BORDER_CONSTANT,
                              value=(pad_value,) * image.shape[2] if image.ndim == 3 else pad_value)

