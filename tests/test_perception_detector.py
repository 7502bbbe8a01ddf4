"""The detector on the shipped YOLOv8-format test model, through real onnxruntime."""
from __future__ import annotations

import importlib.util
import logging
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import onnx
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from onnx import TensorProto, helper

from runtime.config import Settings
from runtime.paths import MODELS_DIR
from runtime.perception.detector import Detector, ModelError, select_providers

TEST_MODEL = os.path.join(MODELS_DIR, "test_yolov8.onnx")
WHITE, RED = (255, 255, 255), (30, 20, 235)  # BGR


def cfg(**kw):
    p = Settings().perception
    p.model_path = TEST_MODEL
    p.input_size = 320
    for k, v in kw.items():
        setattr(p, k, v)
    return p


@pytest.fixture(scope="module")
def detector():
    return Detector(cfg())


def scene(w, h, rects, seed=0):
    """A noisy dark image with filled rectangles (x1, y1, x2, y2 exclusive, colour)."""
    rng = np.random.default_rng(seed)
    img = rng.integers(40, 90, (h, w, 3), dtype=np.uint8)
    for x1, y1, x2, y2, colour in rects:
        img[y1:y2, x1:x2] = colour
    return img


def assert_box(det, expected, tol):
    np.testing.assert_allclose(det.box, expected, atol=tol)


# --- end to end -----------------------------------------------------------------------

def test_detects_known_rectangles_end_to_end(detector):
    img = scene(640, 480, [(100, 80, 300, 240, WHITE), (400, 300, 560, 420, RED)])
    dets = detector.detect(img)
    assert [(d.label, d.class_id) for d in dets] == [("tv", 62), ("backpack", 24)]
    assert all(d.score > 0.9 for d in dets)
    assert_box(dets[0], (100, 80, 300, 240), 1.0)
    assert_box(dets[1], (400, 300, 560, 420), 1.0)


@pytest.mark.parametrize("w,h,rect", [(1280, 720, (200, 300, 520, 560)),    # letterbox rows
                                      (360, 640, (40, 100, 300, 260)),      # letterbox columns
                                      (320, 320, (10, 10, 90, 70))])        # no resize
def test_boxes_map_back_through_the_letterbox(detector, w, h, rect):
    dets = detector.detect(scene(w, h, [rect + (WHITE,)]))
    assert len(dets) == 1 and dets[0].label == "tv"
    assert_box(dets[0], rect, 1.0 * max(w, h) / 320.0)


def test_blank_frame_and_separate_objects(detector):
    assert detector.detect(scene(640, 480, [])) == []
    img = scene(640, 480, [(40, 60, 200, 200, WHITE), (420, 60, 600, 220, WHITE)])
    dets = detector.detect(img)
    assert sorted(round(d.box[0]) for d in dets) == [40, 420]


def test_outputs_are_the_ultralytics_layout(detector):
    blob, info = detector.preprocess(scene(640, 480, []))
    assert blob.shape == (1, 3, 320, 320) and blob.dtype == np.float32
    assert 0.0 <= blob.min() and blob.max() <= 1.0
    out = detector.infer(blob)
    assert out.shape == (1, 84, 2100)  # 40^2 + 20^2 + 10^2 anchors
    assert detector.names[62] == "tv" and detector.num_classes == 80


async def test_detect_async_runs_off_the_event_loop(detector, monkeypatch):
    threads = []
    real = detector.infer

    def spy(blob):
        threads.append(threading.get_ident())
        return real(blob)

    monkeypatch.setattr(detector, "infer", spy)
    img = scene(640, 480, [(100, 80, 300, 240, WHITE)])
    with ThreadPoolExecutor(1) as pool:
        dets = await detector.detect_async(img, pool)
    dets_default = await detector.detect_async(img)
    assert dets == dets_default and dets[0].label == "tv"
    assert threading.get_ident() not in threads and len(threads) == 2


@pytest.mark.parametrize("bad,match", [
    (np.zeros((48, 64), np.uint8), "H x W x 3"),
    (np.zeros((48, 64, 4), np.uint8), "H x W x 3"),
    (np.zeros((48, 64, 3), np.float32), "uint8"),
    ("frame.jpg", "array"),
])
def test_bad_images_are_clear_errors(detector, bad, match):
    with pytest.raises(ValueError, match=match):
        detector.detect(bad)


def test_logs_the_provider_that_runs(caplog):
    with caplog.at_level(logging.INFO, logger="runtime.perception.detector"):
        d = Detector(cfg())
    assert d.provider == "CPUExecutionProvider"
    assert "running on CPUExecutionProvider" in caplog.text
    assert "skipped: TensorrtExecutionProvider, CUDAExecutionProvider" in caplog.text


def test_provider_selection():
    assert select_providers(["A", "B", "C"], ["C", "B"]) == ["B", "C"]
    with pytest.raises(ModelError, match="none of A is available"):
        select_providers(["A"], ["CPUExecutionProvider"])
    with pytest.raises(ModelError, match="providers"):
        Detector(cfg(providers=["NoSuchExecutionProvider"]))


def test_a_provider_that_fails_to_start_falls_back(monkeypatch, caplog):
    """An accelerator whose libraries are missing raises at session creation; the
    detector goes on with the next configured provider (simulated: this machine has no
    GPU, so the first provider is made to fail)."""
    import onnxruntime

    real = onnxruntime.InferenceSession

    def session(path, sess_options=None, providers=None):
        first = providers[0] if isinstance(providers[0], str) else providers[0][0]
        if first == "AzureExecutionProvider":
            raise RuntimeError("Failed to create AzureExecutionProvider: libfoo.so missing")
        return real(path, sess_options=sess_options, providers=providers)

    monkeypatch.setattr(onnxruntime, "InferenceSession", session)
    with caplog.at_level(logging.WARNING, logger="runtime.perception.detector"):
        d = Detector(cfg(providers=["AzureExecutionProvider", "CPUExecutionProvider"]))
    assert d.provider == "CPUExecutionProvider"
    assert "AzureExecutionProvider failed to start" in caplog.text
    with pytest.raises(ModelError, match="cannot load"):
        Detector(cfg(providers=["AzureExecutionProvider"]))


# --- bad model files and labels -------------------------------------------------------

def test_missing_empty_truncated_and_garbage_models(tmp_path):
    with pytest.raises(ModelError, match="does not exist.*models/README.md"):
        Detector(cfg(model_path=str(tmp_path / "nope.onnx")))
    empty = tmp_path / "empty.onnx"
    empty.write_bytes(b"")
    with pytest.raises(ModelError, match="is empty"):
        Detector(cfg(model_path=str(empty)))
    data = open(TEST_MODEL, "rb").read()
    cut = tmp_path / "cut.onnx"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelError, match="cannot load .*cut.onnx.*truncated"):
        Detector(cfg(model_path=str(cut)))
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(os.urandom(4096))
    with pytest.raises(ModelError, match="cannot load"):
        Detector(cfg(model_path=str(junk)))
    with pytest.raises(ModelError, match="not a file"):
        Detector(cfg(model_path=str(tmp_path)))


def const_model(path, in_shape, out_shape, names=None, dtype=TensorProto.FLOAT):
    """A valid ONNX graph with the given input and (constant) output shapes."""
    node = helper.make_node("ConstantOfShape", ["s"], ["output0"],
                            value=helper.make_tensor("v", dtype, [1], [0.0]))
    shape = helper.make_tensor("s", TensorProto.INT64, [len(out_shape)], out_shape)
    g = helper.make_graph([node], "g",
                          [helper.make_tensor_value_info("images", dtype, in_shape)],
                          [helper.make_tensor_value_info("output0", dtype, out_shape)],
                          [shape])
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 13)])
    m.ir_version = 7
    if names is not None:
        m.metadata_props.append(onnx.StringStringEntryProto(key="names", value=repr(names)))
    onnx.save(m, str(path))
    return str(path)


@pytest.mark.parametrize("in_shape,out_shape,match", [
    ([1, 3, 320, 320], [1, 84, 2000], "2100 anchors .*YOLOv5"),
    ([1, 3, 320, 320], [1, 300, 6], "shape \\[1, 300, 6\\]: an export with nms=True.*"
     "without nms=True"),
    ([1, 3, 320, 320], [1, 84], "expected 1 x \\(4 \\+ classes\\) x anchors"),
    ([1, 1, 320, 320], [1, 84, 2100], "expected 1 x 3 x H x W"),
    ([1, 3, 640, 640], [1, 84, 8400], "input is 640x640 but perception.input_size is 320"),
])
def test_wrong_shaped_models(tmp_path, in_shape, out_shape, match):
    path = const_model(tmp_path / "m.onnx", in_shape, out_shape)
    with pytest.raises(ModelError, match=match):
        Detector(cfg(model_path=path))


def test_fp16_export_is_accepted(tmp_path):
    path = const_model(tmp_path / "h.onnx", [1, 3, 320, 320], [1, 84, 2100],
                       dtype=TensorProto.FLOAT16)
    d = Detector(cfg(model_path=path))
    blob, _ = d.preprocess(scene(64, 48, []))
    assert blob.dtype == np.float16 and d.detect(scene(64, 48, [])) == []


def test_transposed_output_layout_is_accepted(tmp_path):
    path = const_model(tmp_path / "t.onnx", [1, 3, 320, 320], [1, 2100, 84])
    d = Detector(cfg(model_path=path))
    assert d.detect(scene(64, 48, [])) == []


def test_label_mismatches(tmp_path):
    names = open(os.path.join(MODELS_DIR, "coco.names")).read().split("\n")
    short = tmp_path / "short.names"
    short.write_text("\n".join(names[:79]))
    with pytest.raises(ModelError, match="79 class names but the model .* predicts 80"):
        Detector(cfg(labels_path=str(short)))
    dup = tmp_path / "dup.names"
    dup.write_text("\n".join(["cat"] + names[1:80]))
    with pytest.raises(ModelError, match="repeats class names: cat"):
        Detector(cfg(labels_path=str(dup)))
    with pytest.raises(ModelError, match="label file .* does not exist"):
        Detector(cfg(labels_path=str(tmp_path / "none.names")))
    # no label file: Ultralytics' "names" metadata
    d = Detector(cfg(labels_path=""))
    assert d.names[:3] == ["person", "bicycle", "car"] and len(d.names) == 80
    bare = const_model(tmp_path / "bare.onnx", [1, 3, 320, 320], [1, 84, 2100])
    with pytest.raises(ModelError, match="no 'names' metadata"):
        Detector(cfg(model_path=bare, labels_path=""))
    tiny = const_model(tmp_path / "tiny.onnx", [1, 3, 320, 320], [1, 6, 2100],
                       names={0: "cup", 1: "tv"})
    assert Detector(cfg(model_path=tiny, labels_path="")).names == ["cup", "tv"]


# --- the shipped model ----------------------------------------------------------------

def test_shipped_model_is_rebuilt_byte_identical(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "build_test_model", os.path.join(MODELS_DIR, "build_test_model.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "rebuilt.onnx"
    assert mod.main(["--imgsz", "320", "-o", str(out)]) == 0
    assert out.read_bytes() == open(TEST_MODEL, "rb").read()
    meta = {p.key: p.value for p in onnx.load(TEST_MODEL).metadata_props}
    assert meta["imgsz"] == "[320, 320]" and meta["names"].startswith("{0: 'person'")


def test_shipped_models_stay_small():
    # what the repo ships (a user's own yolov8n.onnx beside them does not count)
    shipped = ("test_yolov8.onnx", "label_embeddings.npz", "coco.names")
    total = sum(os.path.getsize(os.path.join(MODELS_DIR, f)) for f in shipped)
    assert total < 1024 * 1024


def test_real_image_pipeline_is_deterministic(detector):
    img = scene(640, 480, [(100, 80, 300, 240, WHITE)], seed=3)
    cv2.GaussianBlur(img, (3, 3), 0, dst=img)  # soft edges, as a real camera has
    a, b = detector.detect(img), detector.detect(img.copy())
    assert a == b and len(a) == 1
    assert_box(a[0], (100, 80, 300, 240), 2.0)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(x=st.integers(0, 500), y=st.integers(0, 360), w=st.integers(100, 400),
       h=st.integers(100, 400), red=st.booleans())
def test_any_large_rectangle_is_found_to_an_input_pixel(detector, x, y, w, h, red):
    """Within one network-input pixel (2 frame pixels at 640 -> 320): an edge on an odd
    frame pixel is resampled into a half-covered input pixel, below the mask threshold."""
    x2, y2 = min(x + w, 640), min(y + h, 480)
    if x2 - x < 100 or y2 - y < 100:
        return
    dets = detector.detect(scene(640, 480, [(x, y, x2, y2, RED if red else WHITE)]))
    assert [d.label for d in dets] == ["backpack" if red else "tv"]
    assert_box(dets[0], (x, y, x2, y2), 2.0 + 1e-3)


# --- the cap and boxes in the padding (Ultralytics' max_det) ----------------------------

def test_max_detections_defaults_to_ultralytics_max_det():
    assert Settings().perception.max_detections == 300


def _raw_output(boxes_cxcywh, class_ids, scores, anchors=2100):
    out = np.zeros((1, 84, anchors), np.float32)
    for i, ((cx, cy, w, h), c, s) in enumerate(zip(boxes_cxcywh, class_ids, scores)):
        out[0, :4, i] = (cx, cy, w, h)
        out[0, 4 + c, i] = s
    return out


def test_boxes_in_the_padding_do_not_take_places_of_the_cap(detector):
    """640x480 at input 320: rows 0..39 and 280..319 of the input are padding. Ten
    best-scoring boxes lie entirely in it; the cap of 5 is filled with real boxes."""
    _, info = detector.preprocess(scene(640, 480, []))
    assert info.pad_y == 40
    pad = [(20 + 30 * i, 15, 20, 10) for i in range(10)]        # y 10..20: all padding
    real = [(20 + 30 * i, 160, 20, 20) for i in range(10)]      # inside the image
    out = _raw_output(pad + real, [0] * 20, [0.99 - 0.01 * i for i in range(20)])
    d = Detector(cfg(max_detections=5))
    dets = d.postprocess(out, info)
    assert len(dets) == 5
    assert all(det.box[3] > det.box[1] and det.box[2] > det.box[0] for det in dets)
    assert [round(det.score, 2) for det in dets] == [0.89, 0.88, 0.87, 0.86, 0.85]


def test_a_box_in_the_padding_still_suppresses_like_ultralytics(detector):
    _, info = detector.preprocess(scene(640, 480, []))
    # a padding box (y 20..40) and a same-class box straddling the image edge (y 22..42,
    # 2 rows inside): IoU 0.82, so Ultralytics' NMS drops the straddler too
    out = _raw_output([(100, 30, 40, 20), (100, 32, 40, 20), (200, 160, 40, 40)], [0, 0, 0],
                      [0.9, 0.8, 0.7])
    dets = detector.postprocess(out, info)
    assert [round(det.score, 2) for det in dets] == [0.7]
