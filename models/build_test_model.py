#!/usr/bin/env python3
"""Build YOLOv8-format ONNX models for tests and benchmarks, with the onnx package.

Two graphs, both with the exact interface of an Ultralytics YOLOv8 detection export
(`yolo export model=yolov8n.pt format=onnx`): input "images" 1x3xSxS float32 RGB in [0, 1],
output "output0" 1 x (4 + 80) x anchors for strides 8/16/32 (boxes as centre/size in
input pixels, class scores after a sigmoid, no objectness), the DFL box head with
reg_max 16, and the metadata props Ultralytics writes ("names", "imgsz", "stride", ...).

synthetic (default, shipped as models/test_yolov8.onnx):
    A tiny hand-weighted network that really detects coloured rectangles, so tests can
    check the end-to-end box. Conv layers turn the image into two masks (white, and
    saturated red), strided 2x2 averaging convs pool them to the 8/16/32 feature maps,
    and at every anchor a chain of min-ReLUs measures the run length of the mask to the
    left, top, right and bottom: the distances (l, t, r, b) in grid cells that the DFL
    head encodes. The box logits of bin k are 2ak*d - ak^2 (a discretised Gaussian around
    d, whose softmax expectation is d), so the DFL + dist2bbox tail is Ultralytics' own.
    The class head scores "tv" for white and "backpack" for red rectangles, highest at
    the anchor nearest the centre, and gates out levels whose distances leave the range
    the 16 DFL bins can encode. Exact for axis-aligned rectangles at least ~2 cells of a
    level on each side (>= ~48 px at the input); rectangles touching each other merge.

yolov8n (random weights, for benchmarks; ~13 MB, built on demand, not shipped):
    The YOLOv8n architecture (Conv-BN-SiLU folded, C2f, SPPF, PAN neck, decoupled head,
    DFL) with seeded random weights: yolov8n's compute (8.7 GFLOPs at 640) and 3.16 M
    parameters, so inference timings are representative; its detections are noise.

Deterministic: the same arguments give byte-identical files.

    python models/build_test_model.py                       # models/test_yolov8.onnx, 320
    python models/build_test_model.py --imgsz 640 -o /tmp/t640.onnx
    python models/build_test_model.py --arch yolov8n --imgsz 640 -o /tmp/yolov8n_rand.onnx
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Dict, List, Sequence, Tuple

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

HERE = os.path.dirname(os.path.abspath(__file__))
STRIDES = (8, 16, 32)
REG_MAX = 16
OPSET = 13  # loads in onnxruntime 1.10 (JetPack 4.6)

# Ultralytics' class ids for the two synthetic classes.
TV_CLASS = 62
BACKPACK_CLASS = 24

# Gaussian sharpness of the synthetic DFL logits: sigma = 1/sqrt(2a) = 0.71 bins keeps the
# lattice bias of the expectation below 1e-3 bins while d stays 2 bins off either end.
DFL_A = 1.0
D_MIN, D_MAX = 2.2, 12.8  # distances (cells) that decode exactly; other levels are gated


def coco_names() -> List[str]:
    with open(os.path.join(HERE, "coco.names"), encoding="utf-8") as fh:
        names = [ln.strip() for ln in fh if ln.strip()]
    if len(names) != 80:
        raise SystemExit("models/coco.names must list 80 classes, found %d" % len(names))
    return names


class Graph:
    """A small helper that names nodes and collects initializers."""

    def __init__(self) -> None:
        self.nodes: List[onnx.NodeProto] = []
        self.inits: List[onnx.TensorProto] = []
        self._n = 0

    def name(self, base: str) -> str:
        self._n += 1
        return "%s_%d" % (base, self._n)

    def const(self, value: np.ndarray, base: str = "c") -> str:
        n = self.name(base)
        self.inits.append(numpy_helper.from_array(np.ascontiguousarray(value), n))
        return n

    def op(self, op_type: str, inputs: Sequence[str], base: str = "", n_out: int = 1,
           **attrs) -> str:
        outs = [self.name(base or op_type.lower()) for _ in range(n_out)]
        self.nodes.append(helper.make_node(op_type, list(inputs), outs,
                                           name=self.name("n_" + op_type), **attrs))
        return outs[0] if n_out == 1 else outs  # type: ignore[return-value]

    def conv(self, x: str, w: np.ndarray, b: np.ndarray = None, stride: int = 1,
             pads: Sequence[int] = (0, 0, 0, 0), group: int = 1, base: str = "conv") -> str:
        ins = [x, self.const(w.astype(np.float32), base + "_w")]
        if b is not None:
            ins.append(self.const(b.astype(np.float32), base + "_b"))
        return self.op("Conv", ins, base, kernel_shape=list(w.shape[2:]),
                       strides=[stride, stride], pads=list(pads), group=group)


def _anchors(imgsz: int) -> Tuple[np.ndarray, np.ndarray]:
    """Anchor centres (2, A) in grid units and strides (1, A), Ultralytics' order."""
    pts, strides = [], []
    for s in STRIDES:
        n = imgsz // s
        sy, sx = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5, indexing="ij")
        pts.append(np.stack([sx.ravel(), sy.ravel()], 0))
        strides.append(np.full((1, n * n), s))
    return (np.concatenate(pts, 1).astype(np.float32),
            np.concatenate(strides, 1).astype(np.float32))


def _detect_tail(g: Graph, levels: List[Tuple[str, str]], imgsz: int, nc: int) -> str:
    """Ultralytics Detect inference tail: concat levels, DFL, dist2bbox, sigmoid."""
    no = 4 * REG_MAX + nc
    flat = []
    for box, cls in levels:
        cat = g.op("Concat", [box, cls], "lvl", axis=1)
        flat.append(g.op("Reshape", [cat, g.const(np.array([1, no, -1], np.int64))], "flat"))
    x = g.op("Concat", flat, "xcat", axis=2)
    box, cls = g.op("Split", [x, g.const(np.array([4 * REG_MAX, nc], np.int64))], "split",
                    n_out=2, axis=1)
    a = g.op("Reshape", [box, g.const(np.array([1, 4, REG_MAX, -1], np.int64))], "dfl_r")
    a = g.op("Transpose", [a], "dfl_t", perm=[0, 2, 1, 3])
    a = g.op("Softmax", [a], "dfl_sm", axis=1)
    a = g.conv(a, np.arange(REG_MAX, dtype=np.float32).reshape(1, REG_MAX, 1, 1), base="dfl")
    dist = g.op("Reshape", [a, g.const(np.array([1, 4, -1], np.int64))], "dist")
    lt, rb = g.op("Split", [dist, g.const(np.array([2, 2], np.int64))], "ltrb", n_out=2, axis=1)
    anchors, strides = _anchors(imgsz)
    anc = g.const(anchors[None], "anchors")
    x1y1 = g.op("Sub", [anc, lt], "x1y1")
    x2y2 = g.op("Add", [anc, rb], "x2y2")
    c = g.op("Div", [g.op("Add", [x1y1, x2y2]), g.const(np.array(2.0, np.float32))], "cxy")
    wh = g.op("Sub", [x2y2, x1y1], "wh")
    dbox = g.op("Mul", [g.op("Concat", [c, wh], axis=1), g.const(strides[None], "strides")],
                "dbox")
    return g.op("Concat", [dbox, g.op("Sigmoid", [cls])], "out", axis=1)


# --- synthetic rectangle detector ------------------------------------------------------

def _synthetic_level(g: Graph, m2: str, n_cells: int, nc: int) -> Tuple[str, str]:
    """Box and class logits at one level from the 2-channel mask fractions m2."""
    K = 15  # run-length horizon in cells (the DFL bins end at 15)
    m = g.conv(m2, np.ones((1, 2, 1, 1)), base="mask")  # white + red occupancy
    # Shifted copies of m: channel 4(k-1)+side holds m at offset k cells toward that side
    # (l, t, r, b), zero beyond the image, in two separable convs.
    wh = np.zeros((2 * K, 1, 1, 2 * K + 1))
    wv = np.zeros((2 * K, 1, 2 * K + 1, 1))
    for k in range(1, K + 1):
        wh[2 * (k - 1) + 0, 0, 0, K - k] = 1.0  # left
        wh[2 * (k - 1) + 1, 0, 0, K + k] = 1.0  # right
        wv[2 * (k - 1) + 0, 0, K - k, 0] = 1.0  # top
        wv[2 * (k - 1) + 1, 0, K + k, 0] = 1.0  # bottom
    sh = g.conv(m, wh, pads=(0, K, 0, K), base="shift_h")
    sv = g.conv(m, wv, pads=(K, 0, K, 0), base="shift_v")
    # Run length = sum over k of the running minimum of the mask: stops at the first gap,
    # so a second rectangle further along the row is not counted.
    run = g.op("Concat", [m, m, m, m], "run0", axis=1)
    dist = None
    for k in range(1, K + 1):
        def pick(src: str, ch: int) -> str:
            return g.op("Slice", [src, g.const(np.array([ch], np.int64)),
                                  g.const(np.array([ch + 1], np.int64)),
                                  g.const(np.array([1], np.int64))], "s")
        i = 2 * (k - 1)
        nxt = g.op("Concat", [pick(sh, i), pick(sv, i), pick(sh, i + 1), pick(sv, i + 1)],
                   "nxt", axis=1)
        # min(run, nxt) = run - relu(run - nxt)
        run = g.op("Sub", [run, g.op("Relu", [g.op("Sub", [run, nxt])])], "run")
        dist = run if dist is None else g.op("Add", [dist, run], "acc")
    d = g.op("Add", [dist, g.const(np.array(0.5, np.float32))], "d")  # + half own cell
    # DFL logits: bin k of side s = 2a k d_s - a k^2.
    wbox = np.zeros((4 * REG_MAX, 4, 1, 1))
    bbox = np.zeros(4 * REG_MAX)
    for s in range(4):
        for k in range(REG_MAX):
            wbox[s * REG_MAX + k, s, 0, 0] = 2.0 * DFL_A * k
            bbox[s * REG_MAX + k] = -DFL_A * k * k
    box = g.conv(d, wbox, bbox, base="box")
    # Class features: relu of (l-r, r-l, t-b, b-t, Dmin-d_s, d_s-Dmax).
    wf = np.zeros((12, 4, 1, 1))
    bf = np.zeros(12)
    for j, (p, q) in enumerate(((0, 2), (2, 0), (1, 3), (3, 1))):
        wf[j, p, 0, 0], wf[j, q, 0, 0] = 1.0, -1.0
    for s in range(4):
        wf[4 + s, s, 0, 0], bf[4 + s] = -1.0, D_MIN
        wf[8 + s, s, 0, 0], bf[8 + s] = 1.0, -D_MAX
    feats = g.op("Relu", [g.conv(d, wf, bf, base="cfeat")])
    f = g.op("Concat", [m2, feats], "clsin", axis=1)  # 14 channels
    wc = np.zeros((nc, 14, 1, 1))
    bc = np.full(nc, -9.0)
    for cid, ch in ((TV_CLASS, 0), (BACKPACK_CLASS, 1)):
        wc[cid, ch, 0, 0] = 10.0      # own cell fully covered by this colour
        wc[cid, 2:6, 0, 0] = -1.0     # off-centre anchors score lower
        wc[cid, 6:14, 0, 0] = -8.0    # distances this level cannot encode
        bc[cid] = -6.0
    cls = g.conv(f, wc, bc, base="cls")
    return box, cls


def build_synthetic(imgsz: int) -> onnx.ModelProto:
    nc = 80
    g = Graph()
    # Colour masks: white = mean(RGB) > 0.9, red = R - G - B > 0.5 (soft over 0.1).
    w1 = np.zeros((4, 3, 1, 1))
    w1[0, :, 0, 0] = w1[1, :, 0, 0] = 10.0 / 3.0
    w1[2, :, 0, 0] = w1[3, :, 0, 0] = (10.0, -10.0, -10.0)
    b1 = np.array([-8.0, -9.0, -4.0, -5.0])
    h = g.op("Relu", [g.conv("images", w1, b1, base="color")])
    masks = g.conv(h, np.array([[1, -1, 0, 0], [0, 0, 1, -1]], float).reshape(2, 4, 1, 1),
                   base="masks")
    # Strided 2x2 averaging convs: area fractions of each mask at strides 2 .. 32.
    x = masks
    feats: Dict[int, str] = {}
    for s in (2, 4, 8, 16, 32):
        x = g.conv(x, np.full((2, 1, 2, 2), 0.25), stride=2, group=2, base="pool%d" % s)
        feats[s] = x
    levels = [_synthetic_level(g, feats[s], imgsz // s, nc) for s in STRIDES]
    out = _detect_tail(g, levels, imgsz, nc)
    return _finish(g, out, imgsz, nc, "GRIP-R synthetic rectangle detector (test model)")


# --- random-weight YOLOv8n ---------------------------------------------------------------

def build_yolov8n(imgsz: int, seed: int = 0) -> onnx.ModelProto:
    """YOLOv8n (width 0.25, depth 0.33) with BN folded into the convs, random weights."""
    nc = 80
    rng = np.random.default_rng(seed)
    g = Graph()

    def conv(x: str, c1: int, c2: int, k: int = 1, s: int = 1, act: bool = True,
             bias: float = None) -> str:
        w = rng.normal(0.0, np.sqrt(2.0 / (c1 * k * k)), (c2, c1, k, k)) * 0.5
        b = rng.normal(0.0, 0.01, c2) if bias is None else np.full(c2, bias)
        p = k // 2
        y = g.conv(x, w, b, stride=s, pads=(p, p, p, p), base="conv")
        if act:
            y = g.op("Mul", [y, g.op("Sigmoid", [y])], "silu")
        return y

    def bottleneck(x: str, c: int, shortcut: bool) -> str:
        y = conv(conv(x, c, c, 3), c, c, 3)
        return g.op("Add", [x, y]) if shortcut else y

    def c2f(x: str, c1: int, c2: int, n: int, shortcut: bool) -> str:
        c = c2 // 2
        y = conv(x, c1, 2 * c)
        a, b = g.op("Split", [y, g.const(np.array([c, c], np.int64))], "c2f", n_out=2, axis=1)
        ys = [a, b]
        for _ in range(n):
            ys.append(bottleneck(ys[-1], c, shortcut))
        return conv(g.op("Concat", ys, axis=1), (2 + n) * c, c2)

    def sppf(x: str, c1: int, c2: int) -> str:
        c = c1 // 2
        y = [conv(x, c1, c)]
        for _ in range(3):
            y.append(g.op("MaxPool", [y[-1]], kernel_shape=[5, 5], strides=[1, 1],
                          pads=[2, 2, 2, 2]))
        return conv(g.op("Concat", y, axis=1), 4 * c, c2)

    def up(x: str) -> str:
        return g.op("Resize", [x, "", g.const(np.array([1, 1, 2, 2], np.float32))],
                    mode="nearest")

    x = conv("images", 3, 16, 3, 2)
    x = conv(x, 16, 32, 3, 2)
    x = c2f(x, 32, 32, 1, True)
    x = conv(x, 32, 64, 3, 2)
    p3 = c2f(x, 64, 64, 2, True)
    x = conv(p3, 64, 128, 3, 2)
    p4 = c2f(x, 128, 128, 2, True)
    x = conv(p4, 128, 256, 3, 2)
    x = c2f(x, 256, 256, 1, True)
    p5 = sppf(x, 256, 256)
    h4 = c2f(g.op("Concat", [up(p5), p4], axis=1), 384, 128, 1, False)
    n3 = c2f(g.op("Concat", [up(h4), p3], axis=1), 192, 64, 1, False)
    n4 = c2f(g.op("Concat", [conv(n3, 64, 64, 3, 2), h4], axis=1), 192, 128, 1, False)
    n5 = c2f(g.op("Concat", [conv(n4, 128, 128, 3, 2), p5], axis=1), 384, 256, 1, False)
    c2_, c3_ = 64, 80  # yolov8n head widths: max(16, ch0 // 4, 64), max(ch0, min(nc, 100))
    levels = []
    for (feat, ch), s in zip(((n3, 64), (n4, 128), (n5, 256)), STRIDES):
        # Ultralytics' Detect.bias_init: box 1.0, class log(5 / nc / (640 / s)^2).
        box = conv(conv(conv(feat, ch, c2_, 3), c2_, c2_, 3), c2_, 4 * REG_MAX, 1, act=False,
                   bias=1.0)
        cls = conv(conv(conv(feat, ch, c3_, 3), c3_, c3_, 3), c3_, nc, 1, act=False,
                   bias=float(np.log(5.0 / nc / (640.0 / s) ** 2)))
        levels.append((box, cls))
    out = _detect_tail(g, levels, imgsz, nc)
    return _finish(g, out, imgsz, nc, "YOLOv8n architecture, random weights (benchmark)")


def _finish(g: Graph, out: str, imgsz: int, nc: int, description: str) -> onnx.ModelProto:
    g.nodes.append(helper.make_node("Identity", [out], ["output0"], name="output0_id"))
    anchors = sum((imgsz // s) ** 2 for s in STRIDES)
    graph = helper.make_graph(
        g.nodes, "main_graph",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, imgsz, imgsz])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 4 + nc, anchors])],
        g.inits)
    model = helper.make_model(graph, producer_name="grip-r build_test_model.py",
                              opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 7
    names = coco_names()
    meta = {
        "description": description,
        "author": "GRIP-R",
        "task": "detect",
        "batch": "1",
        "stride": "32",
        "imgsz": "[%d, %d]" % (imgsz, imgsz),
        "names": "{" + ", ".join("%d: %r" % (i, n) for i, n in enumerate(names)) + "}",
    }
    for k, v in meta.items():
        model.metadata_props.append(onnx.StringStringEntryProto(key=k, value=v))
    onnx.checker.check_model(model, full_check=True)
    return model


def save(model: onnx.ModelProto, path: str) -> None:
    """Write atomically so a half-written model never sits at the configured path."""
    tmp = path + ".tmp"
    with open(tmp, "wb") as fh:
        fh.write(model.SerializeToString())
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def main(argv: Sequence[str] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arch", choices=("synthetic", "yolov8n"), default="synthetic")
    ap.add_argument("--imgsz", type=int, default=320, help="square input size (multiple of 32)")
    ap.add_argument("--seed", type=int, default=0, help="weight seed (yolov8n)")
    ap.add_argument("-o", "--output", default=os.path.join(HERE, "test_yolov8.onnx"))
    args = ap.parse_args(argv)
    if args.imgsz % 32 or not 64 <= args.imgsz <= 1280:
        ap.error("--imgsz must be a multiple of 32 in [64, 1280], got %d" % args.imgsz)
    model = (build_synthetic(args.imgsz) if args.arch == "synthetic"
             else build_yolov8n(args.imgsz, args.seed))
    save(model, args.output)
    sys.stdout.write("wrote %s (%d bytes)\n" % (args.output, os.path.getsize(args.output)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
