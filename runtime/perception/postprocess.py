"""Decode the Ultralytics YOLOv8 detection output and run class-aware NMS, in numpy.

The YOLOv8 ONNX export ("output0") is 1 x (4 + nc) x anchors: per anchor the box centre
and size (cx, cy, w, h) in network-input pixels, then one sigmoid score per class (no
objectness). Some converters write it transposed (1 x anchors x (4 + nc)); decode()
accepts both when told the class count.
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

# Ultralytics' cap on candidates entering NMS: a degenerate frame cannot stall the loop.
MAX_CANDIDATES = 30000


def decode(output: np.ndarray, conf_threshold: float, num_classes: Optional[int] = None,
           max_candidates: int = MAX_CANDIDATES
           ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidates above conf_threshold: boxes (N x 4, x1 y1 x2 y2, input pixels, float32),
    scores (N,), class ids (N,, int64); the best-scoring class per anchor.
    """
    out = np.asarray(output)
    if out.ndim == 3:
        if out.shape[0] != 1:
            raise ValueError("decode: expected a batch of one image, got output shape %s"
                             % (out.shape,))
        out = out[0]
    if out.ndim != 2:
        raise ValueError("decode: expected output 1 x (4 + classes) x anchors, got shape %s"
                         % (np.asarray(output).shape,))
    if num_classes is not None:
        if out.shape[0] != 4 + num_classes and out.shape[1] == 4 + num_classes:
            out = out.T  # anchors-first layout
        if out.shape[0] != 4 + num_classes:
            raise ValueError("decode: expected %d rows (4 box + %d classes), got output "
                             "shape %s" % (4 + num_classes, num_classes,
                                           np.asarray(output).shape))
    elif out.shape[0] < 5:
        raise ValueError("decode: output has %d rows, need 4 box rows and at least one class"
                         % out.shape[0])
    cls = out[4:]
    best = cls.max(axis=0)
    idx = np.flatnonzero(best > conf_threshold)
    if idx.size > max_candidates:
        idx = idx[np.argpartition(-best[idx], max_candidates - 1)[:max_candidates]]
    scores = best[idx].astype(np.float32)
    class_ids = cls[:, idx].argmax(axis=0).astype(np.int64)
    cxcywh = out[:4, idx].astype(np.float32)
    boxes = np.empty((idx.size, 4), np.float32)
    half_w = 0.5 * cxcywh[2]
    half_h = 0.5 * cxcywh[3]
    boxes[:, 0] = cxcywh[0] - half_w
    boxes[:, 1] = cxcywh[1] - half_h
    boxes[:, 2] = cxcywh[0] + half_w
    boxes[:, 3] = cxcywh[1] + half_h
    return boxes, scores, class_ids


def box_iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one box (4,) against boxes (N x 4), all x1 y1 x2 y2."""
    iw = np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0])
    ih = np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1])
    inter = np.clip(iw, 0.0, None) * np.clip(ih, 0.0, None)
    area = max(float(box[2] - box[0]), 0.0) * max(float(box[3] - box[1]), 0.0)
    areas = np.clip(boxes[:, 2] - boxes[:, 0], 0.0, None) * \
        np.clip(boxes[:, 3] - boxes[:, 1], 0.0, None)
    union = area + areas - inter
    return np.where(union > 0.0, inter / np.where(union > 0.0, union, 1.0), 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, class_ids: Optional[np.ndarray],
        iou_threshold: float, max_detections: int = 300) -> np.ndarray:
    """Greedy class-aware NMS: indices of kept boxes, best score first.

    A box is dropped when it overlaps a better box of the same class by IoU above
    iou_threshold; boxes of different classes never suppress each other (each class is
    shifted to its own region of the plane, Ultralytics' offset trick).
    """
    boxes = np.asarray(boxes, dtype=np.float32)
    scores = np.asarray(scores, dtype=np.float32)
    n = scores.shape[0]
    if boxes.shape != (n, 4):
        raise ValueError("nms: boxes must be N x 4 for N = %d scores, got shape %s"
                         % (n, boxes.shape))
    if n == 0:
        return np.zeros(0, np.int64)
    if class_ids is not None:
        class_ids = np.asarray(class_ids)
        if class_ids.shape != (n,):
            raise ValueError("nms: class_ids must have shape (%d,), got %s"
                             % (n, class_ids.shape))
        # float64: the shifted coordinates must keep sub-pixel precision.
        span = float(np.abs(boxes).max()) * 2.0 + 1.0
        boxes = boxes.astype(np.float64) + (class_ids.astype(np.float64) * span)[:, None]
    x1, y1, x2, y2 = boxes[:, 0], boxes[:, 1], boxes[:, 2], boxes[:, 3]
    areas = np.clip(x2 - x1, 0.0, None) * np.clip(y2 - y1, 0.0, None)
    order = np.argsort(-scores, kind="stable")
    keep = []
    while order.size and len(keep) < max_detections:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        iw = np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest])
        ih = np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest])
        inter = np.clip(iw, 0.0, None) * np.clip(ih, 0.0, None)
        union = areas[i] + areas[rest] - inter
        iou = inter / np.maximum(union, 1e-12)
        order = rest[iou <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)
