"""Decode the Ultralytics YOLOv8 detection output and run class-aware NMS.

Both are pure functions of numpy arrays; the greedy NMS loop is a numba kernel (a crowded
frame has thousands of candidates, and a Python loop over them would cost milliseconds).

The YOLOv8 ONNX export ("output0") is 1 x (4 + nc) x anchors: per anchor the box centre
and size (cx, cy, w, h) in network-input pixels, then one sigmoid score per class (no
objectness). Some converters write it transposed (1 x anchors x (4 + nc)); decode()
accepts both when told the class count.
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
from numba import njit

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
        iou_threshold: float, max_detections: int = 300,
        countable: Optional[np.ndarray] = None) -> np.ndarray:
    """Greedy class-aware NMS: indices of kept boxes, best score first.

    A box is dropped when it overlaps a better kept box of the same class by IoU above
    iou_threshold; boxes of different classes never suppress each other. class_ids None
    makes it class-agnostic. countable (N bools) marks the boxes the caller can use (e.g.
    not entirely in the letterbox padding): the others take part in suppression exactly as
    in Ultralytics but are neither returned nor counted against max_detections.
    """
    boxes = np.asarray(boxes, dtype=np.float64)
    scores = np.asarray(scores, dtype=np.float64)
    n = scores.shape[0]
    if boxes.shape != (n, 4):
        raise ValueError("nms: boxes must be N x 4 for N = %d scores, got shape %s"
                         % (n, boxes.shape))
    if class_ids is None:
        cls = np.zeros(n, np.int64)
    else:
        cls = np.asarray(class_ids).astype(np.int64)
        if cls.shape != (n,):
            raise ValueError("nms: class_ids must have shape (%d,), got %s" % (n, cls.shape))
    if countable is None:
        use = np.ones(n, np.bool_)
    else:
        use = np.asarray(countable, dtype=np.bool_)
        if use.shape != (n,):
            raise ValueError("nms: countable must have shape (%d,), got %s" % (n, use.shape))
    if n == 0 or max_detections <= 0:
        return np.zeros(0, np.int64)
    order = np.argsort(-scores, kind="stable")
    keep = np.empty(min(n, int(max_detections)), np.int64)
    count = _greedy_nms(np.ascontiguousarray(boxes[order]), cls[order], use[order],
                        float(iou_threshold), keep)
    return order[keep[:count]]


@njit(cache=True)
def _greedy_nms(boxes, cls, countable, iou_threshold, keep):  # pragma: no cover - compiled
    """Boxes sorted best first; writes kept countable positions into keep, returns their
    count. A kept box that is not countable still suppresses the boxes it overlaps."""
    n = boxes.shape[0]
    suppressed = np.zeros(n, np.bool_)
    count = 0
    for i in range(n):
        if suppressed[i]:
            continue
        if countable[i]:
            keep[count] = i
            count += 1
            if count == keep.shape[0]:
                break
        x1, y1, x2, y2 = boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3]
        area = max(x2 - x1, 0.0) * max(y2 - y1, 0.0)
        for j in range(i + 1, n):
            if suppressed[j] or cls[j] != cls[i]:
                continue
            iw = min(x2, boxes[j, 2]) - max(x1, boxes[j, 0])
            if iw <= 0.0:
                continue
            ih = min(y2, boxes[j, 3]) - max(y1, boxes[j, 1])
            if ih <= 0.0:
                continue
            inter = iw * ih
            union = area + max(boxes[j, 2] - boxes[j, 0], 0.0) * \
                max(boxes[j, 3] - boxes[j, 1], 0.0) - inter
            if inter > iou_threshold * union:  # IoU above the threshold, no division
                suppressed[j] = True
    return count
