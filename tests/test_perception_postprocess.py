"""Letterbox mapping, decode of crafted YOLOv8 output tensors, and class-aware NMS."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from runtime.perception.letterbox import (PAD_VALUE, letterbox, letterbox_boxes,
                                          letterbox_info, unletterbox_boxes)
from runtime.perception.postprocess import box_iou, decode, nms


# --- letterbox ------------------------------------------------------------------------

def test_letterbox_matches_ultralytics_layout():
    img = np.full((480, 640, 3), 200, np.uint8)
    out, info = letterbox(img, (320, 320))
    assert out.shape == (320, 320, 3)
    assert (info.scale_x, info.scale_y, info.pad_x, info.pad_y) == (0.5, 0.5, 0, 40)
    assert (out[:40] == PAD_VALUE).all() and (out[280:] == PAD_VALUE).all()
    assert (out[40:280] == 200).all()
    # odd padding: the extra row goes to the bottom, like Ultralytics' round(d -/+ 0.1)
    info = letterbox_info(640, 426, 320, 320)  # resized to 320 x 213: 107 rows of pad
    assert info.pad_y == 53 and 320 - round(426 * info.scale_y) - info.pad_y == 54


def test_letterbox_no_resize_when_width_fits():
    img = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    out, info = letterbox(img, (640, 640))
    assert info.scale_x == 1.0 and info.pad_y == 80
    assert np.array_equal(out[80:560], img)


@settings(max_examples=200, deadline=None)
@given(w=st.integers(16, 4000), h=st.integers(16, 4000), size=st.sampled_from([160, 320, 640]),
       fx=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4))
def test_letterbox_round_trip_is_exact(w, h, size, fx):
    info = letterbox_info(w, h, size, size)
    x1, x2 = sorted((fx[0] * w, fx[1] * w))
    y1, y2 = sorted((fx[2] * h, fx[3] * h))
    boxes = np.array([[x1, y1, x2, y2], [0.0, 0.0, w, h]])
    net = letterbox_boxes(boxes, info)
    assert (net[:, 0::2] >= info.pad_x - 1e-6).all()
    assert (net[:, 0::2] <= size - info.pad_x + 1e-6 + 1).all()
    back = unletterbox_boxes(net, info)
    np.testing.assert_allclose(back, boxes, rtol=0, atol=1e-9 * max(w, h))


def test_unletterbox_clips_into_the_image():
    info = letterbox_info(640, 480, 320, 320)
    back = unletterbox_boxes(np.array([[-10.0, 0.0, 400.0, 330.0]]), info)
    np.testing.assert_allclose(back, [[0.0, 0.0, 640.0, 480.0]])


def test_letterbox_bad_inputs():
    with pytest.raises(ValueError, match="H x W x C"):
        letterbox(np.zeros((4, 4)), (32, 32))
    with pytest.raises(ValueError, match="N x 4"):
        letterbox_boxes(np.zeros((3, 5)), letterbox_info(10, 10, 32, 32))
    with pytest.raises(ValueError, match="positive"):
        letterbox_info(0, 10, 32, 32)


# --- decode ---------------------------------------------------------------------------

def crafted(anchors=2100, nc=80, entries=()):
    """A YOLOv8-layout output (1, 4 + nc, anchors) with given (anchor, cx, cy, w, h, cls,
    score) entries and low-score noise elsewhere."""
    rng = np.random.default_rng(1)
    out = np.zeros((1, 4 + nc, anchors), np.float32)
    out[0, :4] = rng.uniform(0, 320, (4, anchors))
    out[0, 4:] = rng.uniform(0.0, 0.2, (nc, anchors))
    for a, cx, cy, w, h, c, s in entries:
        out[0, :4, a] = (cx, cy, w, h)
        out[0, 4 + c, a] = s
    return out


def test_decode_returns_xyxy_scores_and_classes():
    out = crafted(entries=[(10, 100, 50, 40, 20, 62, 0.9), (700, 200, 220, 10, 30, 24, 0.5)])
    boxes, scores, cls = decode(out, 0.35, 80)
    order = np.argsort(-scores)
    np.testing.assert_allclose(boxes[order], [[80, 40, 120, 60], [195, 205, 205, 235]])
    np.testing.assert_allclose(scores[order], [0.9, 0.5], rtol=1e-6)
    assert cls[order].tolist() == [62, 24]
    # the threshold is strict and applies to the best class
    assert decode(out, 0.9, 80)[0].shape == (0, 4)


def test_decode_accepts_the_transposed_layout():
    out = crafted(entries=[(10, 100, 50, 40, 20, 3, 0.8)])
    a = decode(out, 0.35, 80)
    b = decode(np.ascontiguousarray(out.transpose(0, 2, 1)), 0.35, 80)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_decode_caps_candidates_keeping_the_best():
    out = crafted(anchors=500, entries=[(i, 10, 10, 4, 4, 0, 0.5 + i / 1000.0)
                                        for i in range(500)])
    boxes, scores, _ = decode(out, 0.35, 80, max_candidates=10)
    assert len(scores) == 10 and scores.min() == pytest.approx(0.5 + 490 / 1000.0)


@pytest.mark.parametrize("shape,match", [((2, 84, 10), "batch of one"), ((84,), "4 \\+ classes"),
                                         ((1, 50, 10), "expected 84 rows")])
def test_decode_rejects_wrong_shapes(shape, match):
    with pytest.raises(ValueError, match=match):
        decode(np.zeros(shape, np.float32), 0.3, 80)


# --- NMS ------------------------------------------------------------------------------

def test_nms_suppresses_same_class_only():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [0, 0, 10, 10], [50, 50, 60, 60]],
                     np.float32)
    scores = np.array([0.9, 0.8, 0.7, 0.6], np.float32)
    cls = np.array([1, 1, 2, 1])
    assert nms(boxes, scores, cls, 0.5).tolist() == [0, 2, 3]
    # class-agnostic: the identical box of class 2 goes too
    assert nms(boxes, scores, None, 0.5).tolist() == [0, 3]


def test_nms_threshold_is_inclusive_of_keep():
    # IoU of these two is exactly 0.5 (overlap 50 of union 100): kept at threshold 0.5
    boxes = np.array([[0, 0, 10, 7.5], [0, 2.5, 10, 10]], np.float32)
    assert box_iou(boxes[0], boxes[1:])[0] == pytest.approx(0.5)
    assert nms(boxes, np.array([0.9, 0.8]), np.array([0, 0]), 0.5).tolist() == [0, 1]
    assert nms(boxes, np.array([0.9, 0.8]), np.array([0, 0]), 0.49).tolist() == [0]


def test_nms_max_detections_and_empty():
    boxes = np.array([[i * 20, 0, i * 20 + 10, 10] for i in range(10)], np.float32)
    keep = nms(boxes, np.linspace(0.9, 0.5, 10), np.zeros(10), 0.5, max_detections=3)
    assert keep.tolist() == [0, 1, 2]
    assert nms(np.zeros((0, 4)), np.zeros(0), np.zeros(0), 0.5).size == 0
    with pytest.raises(ValueError, match="N x 4"):
        nms(np.zeros((3, 3)), np.zeros(3), None, 0.5)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10000), n=st.integers(1, 200), iou=st.floats(0.1, 0.9))
def test_nms_agrees_with_opencv(seed, n, iou):
    """Same kept set as cv2.dnn.NMSBoxesBatched on random clustered boxes."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 600, (max(1, n // 8), 2))
    c = centres[rng.integers(0, len(centres), n)] + rng.normal(0, 8, (n, 2))
    wh = rng.uniform(10, 80, (n, 2))
    boxes = np.concatenate([c - wh / 2, c + wh / 2], 1).astype(np.float32)
    scores = rng.permutation(np.linspace(0.3, 0.99, n)).astype(np.float32)  # no ties
    cls = rng.integers(0, 3, n)
    ours = set(nms(boxes, scores, cls, iou, max_detections=1000).tolist())
    xywh = np.concatenate([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]], 1)
    ref = cv2.dnn.NMSBoxesBatched(xywh.tolist(), scores.tolist(), cls.tolist(), 0.0, iou)
    assert ours == set(np.asarray(ref).ravel().tolist())


def test_nms_uncountable_boxes_suppress_but_take_no_place():
    # box 0 (uncountable, best) overlaps box 1 heavily; boxes 2..5 are separate
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10]] +
                     [[30 * i, 50, 30 * i + 10, 60] for i in range(1, 5)], np.float32)
    scores = np.array([0.99, 0.95, 0.9, 0.8, 0.7, 0.6])
    countable = np.array([False, True, True, True, True, True])
    keep = nms(boxes, scores, np.zeros(6), 0.5, max_detections=3, countable=countable)
    assert keep.tolist() == [2, 3, 4]  # 1 suppressed by 0; 0 returned nowhere, counted never
    assert nms(boxes, scores, np.zeros(6), 0.5, max_detections=3).tolist() == [0, 2, 3]
    with pytest.raises(ValueError, match="countable must have shape"):
        nms(boxes, scores, None, 0.5, countable=np.ones(2, bool))
