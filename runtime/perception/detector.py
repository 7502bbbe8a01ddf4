"""YOLOv8 object detection through onnxruntime.

Detector(settings.perception) opens and checks the model once, at start: a missing,
empty, truncated or non-ONNX file, an input that is not 1x3xHxW, an output that is not
the YOLOv8 detection head (1 x (4 + classes) x anchors for strides 8/16/32), a size that
disagrees with perception.input_size, or labels that do not match the class count all
raise ModelError naming the file and what was expected. A warm-up inference proves the
graph runs. detect() is then letterbox -> inference -> decode -> class-aware NMS ->
boxes in the original image; detect_async() runs it in an executor so the event loop
keeps serving the sensors.
"""
from __future__ import annotations

import ast
import asyncio
import logging
import os
from concurrent.futures import Executor
from typing import Any, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from runtime.labels import LabelFileError, read_label_file
from runtime.paths import resolve
from runtime.perception.letterbox import LetterboxInfo, letterbox, unletterbox_boxes
from runtime.perception.postprocess import decode, nms
from runtime.types import Detection

log = logging.getLogger(__name__)

STRIDES = (8, 16, 32)
# onnxruntime exception types that mean the file itself is bad, whatever the provider.
_MODEL_FAULTS = frozenset(("InvalidProtobuf", "InvalidGraph", "NoSuchFile", "InvalidArgument",
                           "NotImplemented"))
_README_HINT = "see models/README.md for exporting yolov8n with `yolo export`"


class ModelError(ValueError):
    """The detection model or its labels cannot be used; the message says why, and
    .hint (when set) the one thing to do about it (grip doctor prints it)."""

    def __init__(self, message: str, hint: str = "") -> None:
        super().__init__(message)
        self.hint = hint


def expected_anchors(width: int, height: int) -> int:
    """Anchor count of a YOLOv8 detection head at this input size."""
    return sum((height // s) * (width // s) for s in STRIDES)


def read_labels(path: str) -> List[str]:
    """Class names of perception.labels_path (see runtime.labels for the format)."""
    try:
        return read_label_file(path)
    except LabelFileError as exc:
        hint = (" (set it to \"\" to use the names stored in the model)"
                if not os.path.exists(path) else "")
        raise ModelError("perception.labels_path: %s%s" % (exc, hint)) from None


def metadata_labels(meta: Dict[str, str]) -> Optional[List[str]]:
    """Class names from Ultralytics' "names" metadata ({0: 'person', ...}), or None."""
    raw = meta.get("names")
    if not raw:
        return None
    try:
        names = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        log.warning("model metadata 'names' is not a Python literal; ignoring it")
        return None
    if isinstance(names, dict):
        try:
            keys = sorted(int(k) for k in names)
        except (TypeError, ValueError):
            return None
        if keys != list(range(len(keys))):
            log.warning("model metadata 'names' has non-contiguous class ids; ignoring it")
            return None
        return [str(names[k]) for k in keys]
    if isinstance(names, (list, tuple)):
        return [str(n) for n in names]
    return None


def select_providers(requested: Sequence[str], available: Sequence[str]) -> List[str]:
    """The requested providers this onnxruntime build has, in the requested order."""
    chosen = [p for p in requested if p in available]
    if not chosen:
        raise ModelError("perception.providers: none of %s is available in this onnxruntime "
                         "build (available: %s)" % (", ".join(requested) or "(empty list)",
                                                    ", ".join(available)))
    skipped = [p for p in requested if p not in available]
    if skipped:
        log.info("onnxruntime providers not in this build, skipped: %s", ", ".join(skipped))
    return chosen


class Detector:
    """A YOLOv8 ONNX detector; construction validates everything, detect() is pure work."""

    def __init__(self, settings: Any, labels: Optional[Sequence[str]] = None,
                 providers: Optional[Sequence[str]] = None) -> None:
        """providers overrides settings.providers (grip doctor checks on the CPU, so a
        TensorRT engine is not built just to look at the model)."""
        import onnxruntime as ort  # heavy; only the detector needs it

        self.settings = settings
        self.model_path = resolve(settings.model_path)
        self._check_file(self.model_path)
        available = ort.get_available_providers()
        requested = list(settings.providers if providers is None else providers)
        chain = select_providers(requested, available)
        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.log_severity_level = 3  # onnxruntime's own warnings go through our checks
        if settings.threads:
            opts.intra_op_num_threads = int(settings.threads)
        self.session = self._open_session(ort, opts, chain)
        self.provider = self.session.get_providers()[0]
        log.info("detector %s: running on %s (requested %s; available %s)",
                 os.path.basename(self.model_path), self.provider,
                 ", ".join(requested), ", ".join(available))
        if self.provider != chain[0]:
            log.warning("detector: %s could not start, fell back to %s",
                        chain[0], self.provider)
        self._check_io(int(settings.input_size))
        self.names = self._load_labels(labels)
        self.conf_threshold = float(settings.conf_threshold)
        self.iou_threshold = float(settings.iou_threshold)
        self.max_detections = int(settings.max_detections)
        self._warm_up()

    # --- construction checks ----------------------------------------------------------

    @staticmethod
    def _check_file(path: str) -> None:
        if not os.path.exists(path):
            raise ModelError("perception.model_path: model file %s does not exist; %s"
                             % (path, _README_HINT),
                             hint="export yolov8n to ONNX (models/README.md) and set "
                             "perception.model_path")
        if not os.path.isfile(path):
            raise ModelError("perception.model_path: %s is not a file" % path)
        if os.path.getsize(path) == 0:
            raise ModelError("perception.model_path: model file %s is empty" % path,
                             hint="export the model again (models/README.md)")

    def _open_session(self, ort: Any, opts: Any, providers: List[str]) -> Any:
        """The session on the first provider that starts; a bad model file fails at once."""
        for i in range(len(providers)):
            chain = providers[i:]
            try:
                return ort.InferenceSession(self.model_path, sess_options=opts,
                                            providers=self._provider_options(chain))
            except Exception as exc:  # onnxruntime raises its own types per failure
                kind = type(exc).__name__
                if kind in _MODEL_FAULTS or len(chain) == 1:
                    raise ModelError("perception.model_path: cannot load %s as an ONNX model "
                                     "(%s: %s); a truncated download or not an ONNX file? %s"
                                     % (self.model_path, kind, _first_line(exc),
                                        _README_HINT),
                                     hint="not a usable ONNX file: copy or export it again "
                                     "(models/README.md)") from None
                log.warning("detector: %s failed to start (%s: %s); trying %s",
                            chain[0], kind, _first_line(exc), chain[1])
        raise ModelError("perception.providers is empty")  # select_providers prevents this

    def _provider_options(self, providers: List[str]) -> List[Any]:
        out: List[Any] = []
        for p in providers:
            if p == "TensorrtExecutionProvider":
                opts = {"trt_fp16_enable": bool(self.settings.trt_fp16)}
                cache = resolve(self.settings.trt_cache_dir)
                try:
                    os.makedirs(cache, exist_ok=True)
                    opts.update(trt_engine_cache_enable=True, trt_engine_cache_path=cache)
                except OSError as exc:  # read-only install: run, but rebuild every start
                    log.warning("detector: TensorRT engine cache %s unusable (%s); engines "
                                "will be rebuilt at every start", cache, exc.strerror)
                out.append((p, opts))
            else:
                out.append(p)
        return out

    def _check_io(self, input_size: int) -> None:
        inputs = self.session.get_inputs()
        outputs = self.session.get_outputs()
        path = self.model_path
        if len(inputs) != 1:
            raise ModelError("%s: expected one input (images 1x3xHxW), the model has %d: %s"
                             % (path, len(inputs), ", ".join(i.name for i in inputs)))
        inp = inputs[0]
        shape = list(inp.shape)
        batch_ok = len(shape) == 4 and (shape[0] == 1 or not isinstance(shape[0], int))
        if not batch_ok or shape[1] != 3:
            raise ModelError("%s: input %r has shape %s, expected 1 x 3 x H x W (an RGB image)"
                             % (path, inp.name, shape))
        if inp.type not in ("tensor(float)", "tensor(float16)"):
            raise ModelError("%s: input %r is %s, expected tensor(float) or tensor(float16)"
                             % (path, inp.name, inp.type))
        self.input_name = inp.name
        self.input_dtype = np.float16 if inp.type == "tensor(float16)" else np.float32
        h, w = shape[2], shape[3]
        if isinstance(h, int) and isinstance(w, int):
            if max(h, w) != input_size:
                raise ModelError("%s: the model's input is %dx%d but perception.input_size is "
                                 "%d; set perception.input_size = %d or export the model with "
                                 "imgsz=%d" % (path, w, h, input_size, max(h, w), input_size),
                                 hint="set perception.input_size = %d, or export with imgsz=%d"
                                 % (max(h, w), input_size))
            self.input_w, self.input_h = w, h
        else:  # dynamic export: the configured size
            self.input_w = self.input_h = input_size
        if self.input_w % 32 or self.input_h % 32:
            raise ModelError("%s: input %dx%d is not a multiple of the stride 32"
                             % (path, self.input_w, self.input_h))
        out = outputs[0]
        oshape = list(out.shape)
        if len(oshape) != 3:
            raise ModelError("%s: output %r has shape %s, expected 1 x (4 + classes) x anchors "
                             "(a YOLOv8 detection export without nms=True)"
                             % (path, out.name, oshape))
        self.output_name = out.name
        self.anchors = expected_anchors(self.input_w, self.input_h)
        rows, cols = oshape[1], oshape[2]
        if cols == self.anchors or (not isinstance(cols, int) and rows != self.anchors):
            channels = rows   # Ultralytics' layout: 1 x (4 + nc) x anchors
        elif rows == self.anchors:
            channels = cols   # transposed by some converters: 1 x anchors x (4 + nc)
        elif cols == 6 and isinstance(rows, int) and rows < self.anchors:
            raise ModelError("%s: output %r has shape %s: an export with nms=True (up to %d "
                             "boxes x1, y1, x2, y2, score, class after NMS). The runtime runs "
                             "its own class-aware NMS on the plain head: export again without "
                             "nms=True (the default nms=False); see models/README.md"
                             % (path, out.name, oshape, rows),
                             hint="yolo export ... without nms=True (models/README.md)")
        else:
            raise ModelError("%s: output %r has shape %s; a YOLOv8 detection model at %dx%d "
                             "has %d anchors (strides 8/16/32). Is it a YOLOv5, segmentation "
                             "or pose model, or exported at another imgsz?"
                             % (path, out.name, oshape, self.input_w, self.input_h,
                                self.anchors))
        if isinstance(channels, int) and channels < 5:
            raise ModelError("%s: output %r has shape %s, expected 4 box rows plus one per "
                             "class" % (path, out.name, oshape))
        self._model_classes = channels - 4 if isinstance(channels, int) else None

    def _load_labels(self, labels: Optional[Sequence[str]]) -> List[str]:
        meta = self.session.get_modelmeta().custom_metadata_map
        from_meta = metadata_labels(meta)
        if labels is not None:
            names, source = [str(n) for n in labels], "the given labels"
        elif self.settings.labels_path:
            path = resolve(self.settings.labels_path)
            names, source = read_labels(path), "label file %s" % path
            if from_meta is not None and from_meta != names:
                log.warning("detector: %s overrides the model's own class names (they differ)",
                            source)
        elif from_meta is not None:
            names, source = from_meta, "the model's metadata"
        else:
            raise ModelError("%s has no 'names' metadata; set perception.labels_path to a label "
                             "file" % self.model_path)
        nc = self._model_classes
        if nc is not None and len(names) != nc:
            raise ModelError("%s has %d class names but the model %s predicts %d classes"
                             % (source, len(names), os.path.basename(self.model_path), nc),
                             hint="point perception.labels_path at the model's own label "
                             "file, or set it to \"\" to use the names stored in the model")
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ModelError("%s repeats class names: %s" % (source, ", ".join(dup)))
        self.num_classes = len(names)
        self.labels_source = source
        return names

    def _warm_up(self) -> None:
        blob = np.zeros((1, 3, self.input_h, self.input_w), self.input_dtype)
        try:
            out = self.infer(blob)
        except Exception as exc:
            raise ModelError("%s: the warm-up inference failed (%s: %s)"
                             % (self.model_path, type(exc).__name__, _first_line(exc))) from None
        # compile (or load from numba's cache) the NMS kernel now, not on the first object
        nms(np.array([[0.0, 0.0, 2.0, 2.0], [0.0, 0.0, 2.0, 2.0]]), np.array([0.9, 0.8]),
            np.zeros(2, np.int64), 0.5)
        want = {(1, 4 + self.num_classes, self.anchors), (1, self.anchors, 4 + self.num_classes)}
        if tuple(out.shape) not in want:
            raise ModelError("%s: the model produced output shape %s, expected (1, %d, %d)"
                             % (self.model_path, tuple(out.shape), 4 + self.num_classes,
                                self.anchors))

    # --- the pipeline -------------------------------------------------------------------

    @property
    def input_size(self) -> Tuple[int, int]:
        """(width, height) of the network input."""
        return (self.input_w, self.input_h)

    def preprocess(self, image_bgr: np.ndarray) -> Tuple[np.ndarray, LetterboxInfo]:
        """Letterboxed 1x3xHxW RGB blob in [0, 1], and the mapping back to the image."""
        _check_image(image_bgr)
        boxed, info = letterbox(image_bgr, (self.input_w, self.input_h))
        blob = cv2.dnn.blobFromImage(boxed, scalefactor=1.0 / 255.0, swapRB=True)
        if self.input_dtype is not np.float32:
            blob = blob.astype(self.input_dtype)
        return blob, info

    def infer(self, blob: np.ndarray) -> np.ndarray:
        """The raw model output for one blob (thread-safe: onnxruntime's run is)."""
        return self.session.run([self.output_name], {self.input_name: blob})[0]

    def postprocess(self, output: np.ndarray, info: LetterboxInfo) -> List[Detection]:
        """Detections in the original image, best first."""
        boxes, scores, class_ids = decode(output.astype(np.float32, copy=False),
                                          self.conf_threshold, self.num_classes)
        # NMS in network pixels as Ultralytics does; a box that clips to nothing in the
        # image (entirely in the padding) still suppresses, but never takes a place of
        # the max_detections cap, so a busy frame returns the cap in real boxes.
        img_boxes = unletterbox_boxes(boxes, info)
        real = (img_boxes[:, 2] > img_boxes[:, 0]) & (img_boxes[:, 3] > img_boxes[:, 1])
        keep = nms(boxes, scores, class_ids, self.iou_threshold, self.max_detections, real)
        return [Detection(self.names[int(c)], float(s),
                          (float(b[0]), float(b[1]), float(b[2]), float(b[3])), int(c))
                for b, s, c in zip(img_boxes[keep], scores[keep], class_ids[keep])]

    def detect(self, image_bgr: np.ndarray) -> List[Detection]:
        """Objects in an H x W x 3 uint8 BGR image, boxes in its pixels, best first."""
        blob, info = self.preprocess(image_bgr)
        return self.postprocess(self.infer(blob), info)

    async def detect_async(self, image_bgr: np.ndarray,
                           executor: Optional[Executor] = None) -> List[Detection]:
        """detect() in an executor (the loop's default one unless given)."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(executor, self.detect, image_bgr)


def _check_image(image: Any) -> None:
    if not isinstance(image, np.ndarray):
        raise ValueError("detect: expected an H x W x 3 uint8 BGR image array, got %s"
                         % type(image).__name__)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError("detect: expected an H x W x 3 BGR image, got shape %s"
                         % (image.shape,))
    if image.dtype != np.uint8:
        raise ValueError("detect: expected a uint8 image, got dtype %s" % image.dtype)
    if image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError("detect: image %dx%d is too small" % (image.shape[1], image.shape[0]))


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:300] if text else ""
