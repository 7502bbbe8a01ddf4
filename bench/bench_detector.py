#!/usr/bin/env python3
"""Detector stage timings on the CPU: pre-processing, inference, post-processing.

For network inputs 320 and 640, on a 640x480 BGR camera frame with six objects:
  pre   letterbox + blob (runtime.perception.Detector.preprocess)
  inf   onnxruntime inference of two YOLOv8-format graphs built by
        models/build_test_model.py: the synthetic rectangle detector (the shipped test
        model's graph) and a YOLOv8n-architecture graph with random weights, which has
        yolov8n's compute, so its time is what a real yolov8n costs here
  post  decode + class-aware NMS + unletterbox (Detector.postprocess) on the synthetic
        model's real output, and on a crowded crafted output (1000 candidates in 60
        clusters), against the usual OpenCV post-processing (transpose, per-anchor class
        max, cv2.dnn.NMSBoxesBatched) on the same tensors, checked to keep the same boxes.

    python bench/bench_detector.py [--repeat 30] [--threads 1]
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import tempfile

import cv2
import numpy as np
import onnx

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from runtime.config import Settings  # noqa: E402
from runtime.perception.detector import Detector  # noqa: E402
from runtime.perception.letterbox import unletterbox_boxes  # noqa: E402
from timing import samples  # noqa: E402  (bench/timing.py)


def load_builder():
    spec = importlib.util.spec_from_file_location(
        "build_test_model", os.path.join(ROOT, "models", "build_test_model.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def conv_gflops(model: onnx.ModelProto) -> float:
    """2 x multiply-accumulates of the Conv nodes (the Ultralytics GFLOPs convention)."""
    inferred = onnx.shape_inference.infer_shapes(model)
    shapes = {}
    for vi in list(inferred.graph.value_info) + list(inferred.graph.output) + \
            list(inferred.graph.input):
        shapes[vi.name] = [d.dim_value for d in vi.type.tensor_type.shape.dim]
    inits = {t.name: list(t.dims) for t in model.graph.initializer}
    macs = 0
    for n in model.graph.node:
        if n.op_type != "Conv":
            continue
        w = inits[n.input[1]]
        out = shapes.get(n.output[0])
        if not out:
            continue
        macs += int(np.prod(out)) * w[1] * w[2] * w[3]
    return 2.0 * macs / 1e9


def frame() -> np.ndarray:
    rng = np.random.default_rng(0)
    img = rng.integers(40, 90, (480, 640, 3), dtype=np.uint8)
    for i, (x1, y1, x2, y2) in enumerate([(20, 30, 160, 150), (200, 40, 330, 200),
                                          (380, 20, 620, 180), (30, 260, 200, 450),
                                          (250, 280, 420, 440), (470, 250, 610, 400)]):
        img[y1:y2, x1:x2] = (255, 255, 255) if i % 2 == 0 else (30, 20, 235)
    return img


def crowded(anchors: int, info, n: int = 1000, clusters: int = 60) -> np.ndarray:
    """Candidates clustered over the letterboxed image (none in the padding, which the
    detector drops and the peer would keep)."""
    rng = np.random.default_rng(1)
    out = np.zeros((1, 84, anchors), np.float32)
    out[0, 4:] = rng.uniform(0.0, 0.05, (80, anchors))
    idx = rng.choice(anchors, n, replace=False)
    lo = np.array([info.pad_x, info.pad_y]) + 40
    hi = np.array([info.dst_w - info.pad_x, info.dst_h - info.pad_y]) - 40
    centres = rng.uniform(lo, hi, (clusters, 2))
    k = rng.integers(0, clusters, n)
    o = out[0]  # a view: one advanced index per assignment keeps numpy's axis order
    o[0:2, idx] = (centres[k] + rng.normal(0, 4, (n, 2))).T
    o[2:4, idx] = rng.uniform(30, 80, (2, n))
    o[4 + (k % 5), idx] = rng.uniform(0.4, 0.99, n)
    return out


def opencv_post(output, info, conf, iou, max_det):
    """The common OpenCV YOLOv8 post-processing, the peer."""
    pred = output[0].T
    scores_all = pred[:, 4:]
    cls = np.argmax(scores_all, axis=1)
    scores = scores_all[np.arange(len(cls)), cls]
    m = scores > conf
    boxes = pred[m, :4].copy()
    boxes[:, 0] -= boxes[:, 2] / 2
    boxes[:, 1] -= boxes[:, 3] / 2
    # top_k would cut the candidates before NMS; the detections are cut after it
    keep = cv2.dnn.NMSBoxesBatched(boxes.tolist(), scores[m].tolist(), cls[m].tolist(),
                                   conf, iou)
    keep = np.asarray(keep, dtype=np.int64).ravel()[:max_det]
    b = boxes[keep]
    xyxy = np.concatenate([b[:, :2], b[:, :2] + b[:, 2:]], 1)
    return unletterbox_boxes(xyxy, info), scores[m][keep], cls[m][keep]


def same_boxes(a, b, tol: float = 0.01) -> bool:
    """The same set of boxes to within tol pixels (the two paths round float32 apart)."""
    a, b = np.asarray(a, np.float64).reshape(-1, 4), np.asarray(b, np.float64).reshape(-1, 4)
    if len(a) != len(b):
        return False
    if not len(a):
        return True
    d = np.abs(a[:, None, :] - b[None, :, :]).max(axis=2)
    return bool((d.min(axis=1) <= tol).all() and (d.min(axis=0) <= tol).all())


def timed(fn, repeat):
    ts = samples(fn, repeat)
    timed.best = min(ts) * 1e3  # the least disturbed run, shown for inference
    return statistics.median(ts) * 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--threads", type=int, default=0,
                    help="onnxruntime intra-op threads (0: its default, one per core); 1 is "
                         "steadier on a shared machine")
    args = ap.parse_args()
    builder = load_builder()
    img = frame()
    tmp = tempfile.mkdtemp(prefix="bench_detector_")
    rows = []
    print("CPU, onnxruntime %s, %d cores visible, %s intra-op threads; median of %d runs, ms"
          % (__import__("onnxruntime").__version__, os.cpu_count(),
             args.threads or "default", args.repeat))
    for size in (320, 640):
        syn_path = os.path.join(tmp, "syn%d.onnx" % size)
        y8_path = os.path.join(tmp, "y8n%d.onnx" % size)
        syn, y8 = builder.build_synthetic(size), builder.build_yolov8n(size)
        builder.save(syn, syn_path)
        builder.save(y8, y8_path)
        p = Settings().perception
        p.input_size = size
        p.threads = args.threads
        p.model_path = syn_path
        det_syn = Detector(p)
        p.model_path = y8_path
        det_y8 = Detector(p)
        blob, info = det_syn.preprocess(img)
        out_syn = det_syn.infer(blob)
        out_y8 = det_y8.infer(blob)
        dets = det_syn.postprocess(out_syn, info)
        out_crowd = crowded(out_syn.shape[2], info)
        t_pre = timed(lambda: det_syn.preprocess(img), args.repeat)
        t_inf_syn = timed(lambda: det_syn.infer(blob), args.repeat)
        best_syn = timed.best
        t_inf_y8 = timed(lambda: det_y8.infer(blob), max(5, args.repeat // 3))
        best_y8 = timed.best
        res = {}
        for name, out in (("frame", out_syn), ("yolov8n-rand", out_y8), ("crowded", out_crowd)):
            ours = det_syn.postprocess(out, info)
            ref = opencv_post(out, info, p.conf_threshold, p.iou_threshold, p.max_detections)
            same = same_boxes([d.box for d in ours], ref[0])
            t_ours = timed(lambda: det_syn.postprocess(out, info), args.repeat)
            t_cv = timed(lambda: opencv_post(out, info, p.conf_threshold, p.iou_threshold,
                                             p.max_detections), args.repeat)
            res[name] = (len(ours), t_ours, t_cv, same)
        gf_syn, gf_y8 = conv_gflops(syn), conv_gflops(y8)
        print("\ninput %d (%d anchors), frame 640x480, %d detections on the frame"
              % (size, out_syn.shape[2], len(dets)))
        print("  pre-processing (letterbox + blob)          %8.3f" % t_pre)
        print("  inference, synthetic test graph %5.2f GFLOPs %8.3f  (best %.3f)"
              % (gf_syn, t_inf_syn, best_syn))
        print("  inference, yolov8n random      %5.2f GFLOPs %8.3f  (best %.3f)"
              % (gf_y8, t_inf_y8, best_y8))
        for name, (n, t_ours, t_cv, same) in res.items():
            print("  post-processing, %-13s %4d kept: ours %7.3f  opencv %7.3f  "
                  "ours/opencv %.2f  same boxes %s" % (name, n, t_ours, t_cv, t_ours / t_cv,
                                                       same))
        total = t_pre + t_inf_y8 + res["frame"][1]
        print("  yolov8n frame total %.2f ms: pre %.1f %%, inference %.1f %%, post %.1f %%"
              % (total, 100 * t_pre / total, 100 * t_inf_y8 / total,
                 100 * res["frame"][1] / total))
        rows.append((size, t_pre, t_inf_syn, t_inf_y8, res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
