"""Letterbox resizing (Ultralytics' LetterBox) and the exact box mappings both ways.

The image is scaled by one gain to fit the network input, then padded symmetrically with
grey (114). The mapping keeps the per-axis scale actually applied (the resized size is
rounded to whole pixels), so unletterbox_boxes(letterbox_boxes(b)) == b to float precision.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import cv2
import numpy as np

PAD_VALUE = 114


@dataclass(frozen=True)
class LetterboxInfo:
    """How an image of src_w x src_h was placed in a dst_w x dst_h network input."""

    src_w: int
    src_h: int
    dst_w: int
    dst_h: int
    scale_x: float  # resized width / source width
    scale_y: float
    pad_x: int      # columns of padding on the left
    pad_y: int      # rows of padding on top


def letterbox_info(src_w: int, src_h: int, dst_w: int, dst_h: int) -> LetterboxInfo:
    if src_w <= 0 or src_h <= 0:
        raise ValueError("letterbox: image size must be positive, got %dx%d" % (src_w, src_h))
    if dst_w <= 0 or dst_h <= 0:
        raise ValueError("letterbox: input size must be positive, got %dx%d" % (dst_w, dst_h))
    gain = min(dst_w / src_w, dst_h / src_h)
    new_w = max(1, int(round(src_w * gain)))
    new_h = max(1, int(round(src_h * gain)))
    # Ultralytics splits the padding with round(d -/+ 0.1) so odd padding goes right/bottom.
    pad_x = int(round((dst_w - new_w) / 2.0 - 0.1))
    pad_y = int(round((dst_h - new_h) / 2.0 - 0.1))
    return LetterboxInfo(src_w, src_h, dst_w, dst_h, new_w / src_w, new_h / src_h, pad_x, pad_y)


def letterbox(image: np.ndarray, size: Tuple[int, int]) -> Tuple[np.ndarray, LetterboxInfo]:
    """The image (H x W x C) letterboxed into size = (width, height), and the mapping."""
    if not isinstance(image, np.ndarray) or image.ndim != 3:
        raise ValueError("letterbox: expected an H x W x C image array, got %s"
                         % _describe(image))
    h, w = image.shape[:2]
    info = letterbox_info(w, h, int(size[0]), int(size[1]))
    new_w = int(round(w * info.scale_x))
    new_h = int(round(h * info.scale_y))
    if (new_w, new_h) != (w, h):
        image = cv2.resize(image, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    right = info.dst_w - new_w - info.pad_x
    bottom = info.dst_h - new_h - info.pad_y
    if info.pad_x or info.pad_y or right or bottom:
        image = cv2.copyMakeBorder(image, info.pad_y, bottom, info.pad_x, right,
                                   cv2.BORDER_CONSTANT, value=(PAD_VALUE,) * 3)
    return image, info


def letterbox_boxes(boxes: np.ndarray, info: LetterboxInfo) -> np.ndarray:
    """Boxes (N x 4, x1 y1 x2 y2) in source pixels -> network-input pixels."""
    b = _as_boxes(boxes)
    out = np.empty_like(b)
    out[:, 0::2] = b[:, 0::2] * info.scale_x + info.pad_x
    out[:, 1::2] = b[:, 1::2] * info.scale_y + info.pad_y
    return out


def unletterbox_boxes(boxes: np.ndarray, info: LetterboxInfo, clip: bool = True) -> np.ndarray:
    """Boxes (N x 4, x1 y1 x2 y2) in network-input pixels -> source pixels (clipped)."""
    b = _as_boxes(boxes)
    out = np.empty_like(b)
    out[:, 0::2] = (b[:, 0::2] - info.pad_x) / info.scale_x
    out[:, 1::2] = (b[:, 1::2] - info.pad_y) / info.scale_y
    if clip:
        np.clip(out[:, 0::2], 0.0, float(info.src_w), out=out[:, 0::2])
        np.clip(out[:, 1::2], 0.0, float(info.src_h), out=out[:, 1::2])
    return out


def _as_boxes(boxes: np.ndarray) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64)
    if b.ndim == 1 and b.shape[0] == 4:
        b = b[None]
    if b.ndim != 2 or b.shape[1] != 4:
        raise ValueError("expected boxes of shape N x 4 (x1, y1, x2, y2), got shape %s"
                         % (b.shape,))
    return b


def _describe(x: object) -> str:
    if isinstance(x, np.ndarray):
        return "an array of shape %s and dtype %s" % (x.shape, x.dtype)
    return type(x).__name__
