"""Detector backends: load a model file, run it on a BGR frame, decode its layout.

Object detectors return boxes in frame pixels, a score, and the full class
distribution over the model's classes; pose models return persons with 17
COCO keypoints. Supported, recognised by their output shapes:

| layout | output | backend |
|---|---|---|
| YOLOX | 1×N×(5+C): cx, cy, log w, log h on stride 8/16/32 grids, objectness, C class scores | onnxruntime |
| ultralytics detect (YOLOv8/11) | 1×(4+C)×N: cx, cy, w, h in input pixels, C class scores | onnxruntime |
| Darknet YOLO (YOLOv3, Yolo-Fastest) | per YOLO layer N×(5+C), normalised | OpenCV DNN (cfg + weights) |
| MoveNet MultiPose | 1×6×56: 17×(y, x, score), box, person score | onnxruntime |
| ultralytics pose | 1×56×N: cx, cy, w, h, score, 17×(x, y, conf) | onnxruntime |

Nothing is downloaded: every model is a path the user gives.
"""

from __future__ import annotations

import ast
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

#: COCO's 80 classes in model order (YOLOX, Darknet and ultralytics COCO models).
COCO_CLASSES = (
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat",
    "traffic light", "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog",
    "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella",
    "handbag", "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball", "kite",
    "baseball bat", "baseball glove", "skateboard", "surfboard", "tennis racket", "bottle",
    "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange",
    "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch", "potted plant",
    "bed", "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard", "cell phone",
    "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors",
    "teddy bear", "hair drier", "toothbrush")

NMS_IOU = 0.45
MAX_LOG_SIZE = 20.0  # YOLOX log sizes beyond e^20 strides overflow float32; the frame clips them anyway


class ModelError(ValueError):
    """A model file that cannot be used, with the file named."""


@dataclass(frozen=True)
class ObjectDetections:
    boxes: np.ndarray    # [n, 4] x1 y1 x2 y2, frame pixels
    scores: np.ndarray   # [n]
    probs: np.ndarray    # [n, C] over the model's classes, each row sums to 1


@dataclass(frozen=True)
class Poses:
    keypoints: np.ndarray  # [n, 17, 3] x, y (frame pixels), confidence
    boxes: np.ndarray      # [n, 4]
    scores: np.ndarray     # [n]


THREADS = {"intra_op": 0}  # 0: onnxruntime's default, one thread per core


def set_threads(n: int) -> None:
    """Inference threads of sessions created from now on (0: one per core).
    Parallel batch workers each take their share of the cores instead of all of them."""
    import cv2
    THREADS["intra_op"] = max(0, int(n))
    if n > 0:  # OpenCV's 0 would mean "no threads", not its default
        cv2.setNumThreads(int(n))


@contextmanager
def share_threads(models: int):
    """Sessions created inside share the cores between ``models`` models that run at
    once (``detect`` runs a frame's models concurrently): each gets cores // models
    threads (at least one) instead of every core, so they do not fight over them.
    A thread count set by ``set_threads`` (a batch worker's share) is shared the same way.
    Yields how many of the models may run at once: no more than there are threads to
    share, so a worker given one thread runs its models one after the other and two
    such workers use two cores, not four threads fighting over two."""
    import os
    before = THREADS["intra_op"]
    total = before or os.cpu_count() or 1
    if models > 1:
        THREADS["intra_op"] = max(1, total // models)
    try:
        yield max(1, min(models, total))
    finally:
        THREADS["intra_op"] = before


def image_model_session(path: Path, size: int, outputs_fit, model: str, expected: str):
    """(session, its input's name, its output shapes) of an ONNX model that takes one
    ``1×size×size×3`` float image (MediaPipe's layout), or one line saying ``path`` is
    not ``model``: ``outputs_fit(shapes)`` judges the outputs, ``expected`` says them."""
    session = onnx_session(path)
    inputs, shapes = session.get_inputs(), [list(o.shape) for o in session.get_outputs()]
    if len(inputs) != 1 or list(inputs[0].shape) != [1, size, size, 3] or \
            inputs[0].type != "tensor(float)" or not outputs_fit(shapes):
        raise ModelError(f"{path}: not {model} (input {[list(i.shape) for i in inputs]}, outputs {shapes}; "
                         f"expected 1×{size}×{size}×3 float in, {expected} out)")
    return session, inputs[0].name, shapes


def onnx_session(path: Path):
    import onnxruntime as ort
    if not path.is_file():
        raise ModelError(f"{path}: no such model file")
    options = ort.SessionOptions()
    options.log_severity_level = 3
    # sessions of one frame take turns or run side by side; spinning worker threads
    # of an idle one would steal the cores from a busy one (halved throughput)
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.intra_op_num_threads = THREADS["intra_op"]
    try:
        return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"{path}: not a usable ONNX model ({first[:160]})") from None


#: what each ONNX input type is fed as; the values follow the layout (0-255 or 0-1), the type the model
_DTYPES = {"tensor(float)": np.float32, "tensor(float16)": np.float16, "tensor(double)": np.float64,
           "tensor(int32)": np.int32, "tensor(int64)": np.int64, "tensor(uint8)": np.uint8}
FLOAT_INPUTS = ("tensor(float)", "tensor(float16)", "tensor(double)")


def _input_dtype(path: Path, session, accepted: tuple[str, ...]):
    """The numpy type the model's image input takes, or ModelError before any frame."""
    inp = session.get_inputs()[0]
    if inp.type not in accepted:
        raise ModelError(f"{path}: input {inp.name!r} is {inp.type}; this layout needs "
                         f"{' or '.join(accepted)}")
    return _DTYPES[inp.type]


def _infer(session, path: Path, name: str, blob: np.ndarray, dtype) -> np.ndarray:
    """The first output's first row; the model's own refusal becomes one line naming it."""
    return run_session(session, path, name, blob.astype(dtype, copy=False))[0][0]


def run_session(session, path: Path, name: str, blob: np.ndarray) -> list[np.ndarray]:
    """Every output; the model's own refusal becomes one line naming it."""
    try:
        return session.run(None, {name: blob})
    except Exception as exc:  # onnxruntime raises its own exception types
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"{path}: the model failed on a frame ({first[:160]})") from None


def _letterbox(frame: np.ndarray, size: tuple[int, int], centred: bool) -> tuple[np.ndarray, float, tuple[int, int]]:
    import cv2
    h, w = frame.shape[:2]
    th, tw = size
    r = min(th / h, tw / w)
    nh, nw = max(1, int(round(h * r))), max(1, int(round(w * r)))  # a 1×30000 strip keeps a row
    canvas = np.full((th, tw, 3), 114, np.uint8)
    top, left = ((th - nh) // 2, (tw - nw) // 2) if centred else (0, 0)
    canvas[top:top + nh, left:left + nw] = cv2.resize(frame, (nw, nh), interpolation=cv2.INTER_LINEAR)
    return canvas, r, (left, top)


def nms(boxes: np.ndarray, scores: np.ndarray, score_threshold: float, iou: float = NMS_IOU) -> np.ndarray:
    """Class-agnostic non-maximum suppression (OpenCV's); indices kept, best first."""
    import cv2
    if not len(boxes):
        return np.zeros(0, int)
    xywh = np.column_stack([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]]).astype(np.float32)
    keep = cv2.dnn.NMSBoxes(xywh.tolist(), scores.astype(np.float32).tolist(), score_threshold, iou)
    return np.asarray(keep, dtype=int).reshape(-1)


def _check_class_count(path: Path, n_classes: int, classes: Sequence[str]) -> None:
    if n_classes != len(classes):
        raise ModelError(f"{path}: the model has {n_classes} classes but {len(classes)} "
                         f"class names were given (use --classes FILE)")


def _ultralytics_forward(model, frame: np.ndarray, size):
    """Ultralytics exports: RGB / 255, centred letterbox; one row per anchor back."""
    img, r, offset = _letterbox(frame, size, centred=True)
    blob = img[:, :, ::-1].transpose(2, 0, 1)[None] / np.float32(255.0)
    return _infer(model.session, model.path, model.input_name, blob, model.input_dtype).T, r, offset


def _distribution(class_scores: np.ndarray) -> np.ndarray:
    total = class_scores.sum(axis=1, keepdims=True)
    return class_scores / np.where(total > 0, total, 1.0)


def _finish(boxes, objectness, class_scores, score_threshold, frame_shape) -> ObjectDetections:
    scores = objectness * class_scores.max(axis=1)
    keep = scores >= score_threshold
    boxes, scores, class_scores = boxes[keep], scores[keep], class_scores[keep]
    h, w = frame_shape[:2]
    boxes = np.clip(boxes, 0, [w, h, w, h])
    order = nms(boxes, scores, score_threshold)
    return ObjectDetections(boxes[order], scores[order], _distribution(class_scores[order]))


class OnnxObjectDetector:
    """YOLOX or ultralytics-layout ONNX object detectors."""

    def __init__(self, path: Path, classes: Sequence[str] | None = None):
        self.path = Path(path)
        self.session = onnx_session(self.path)
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        shape = inp.shape
        self.size = tuple(d if isinstance(d, int) else 640 for d in shape[2:4])
        out = self.session.get_outputs()[0].shape
        self.layout = self._layout(out)
        self.input_dtype = _input_dtype(self.path, self.session, FLOAT_INPUTS)
        names = classes or self._metadata_names() or COCO_CLASSES
        self.classes = tuple(names)
        n_classes = (out[2] - 5) if self.layout == "yolox" else (out[1] - 4)
        if isinstance(n_classes, int):
            _check_class_count(self.path, n_classes, self.classes)
        if self.layout == "yolox":
            self.grid, self.strides = self._grids()

    def _layout(self, out) -> str:
        if len(out) == 3 and isinstance(out[2], int) and out[2] > 5:
            n = out[1]
            if isinstance(n, int) and n == sum((self.size[0] // s) * (self.size[1] // s) for s in (8, 16, 32)):
                return "yolox"
        anchors = out[2] if len(out) == 3 else None
        if len(out) == 3 and isinstance(out[1], int) and out[1] > 4 and \
                (not isinstance(anchors, int) or anchors >= 100 and anchors > out[1]):
            return "ultralytics"  # one column per anchor: thousands of them
        raise ModelError(f"{self.path}: output shape {list(out)} matches no known object layout "
                         f"(YOLOX 1×N×(5+C), ultralytics 1×(4+C)×N)")

    def _metadata_names(self) -> list[str] | None:
        meta = self.session.get_modelmeta().custom_metadata_map
        if "names" not in meta:
            return None
        names = ast.literal_eval(meta["names"])  # ultralytics stores {0: 'person', ...}
        return [names[i] for i in sorted(names)] if isinstance(names, dict) else list(names)

    def _grids(self):
        grids, strides = [], []
        for s in (8, 16, 32):
            gh, gw = self.size[0] // s, self.size[1] // s
            yv, xv = np.meshgrid(np.arange(gh), np.arange(gw), indexing="ij")
            grids.append(np.stack([xv, yv], axis=-1).reshape(-1, 2))
            strides.append(np.full((gh * gw, 1), s))
        return np.concatenate(grids).astype(np.float32), np.concatenate(strides).astype(np.float32)

    def __call__(self, frame: np.ndarray, score_threshold: float) -> ObjectDetections:
        if self.layout == "yolox":  # BGR, raw 0-255, top-left letterbox
            img, r, (left, top) = _letterbox(frame, self.size, centred=False)
            out = _infer(self.session, self.path, self.input_name, img.transpose(2, 0, 1)[None], self.input_dtype)
            xy = (out[:, :2] + self.grid) * self.strides
            wh = np.exp(np.minimum(out[:, 2:4], MAX_LOG_SIZE)) * self.strides
            obj, cls = out[:, 4], out[:, 5:]
        else:  # ultralytics: no objectness
            out, r, (left, top) = _ultralytics_forward(self, frame, self.size)
            xy, wh, cls = out[:, :2], out[:, 2:4], out[:, 4:]
            obj = np.ones(len(out), np.float32)
        return decode_boxes(xy, wh, obj, cls, r, (left, top), score_threshold, frame.shape)


def decode_boxes(xy, wh, obj, cls, r, offset, score_threshold, frame_shape) -> ObjectDetections:
    """Centre/size boxes in letterboxed input pixels → frame pixels, scored, NMS'd."""
    left, top = offset
    x1y1 = (xy - wh / 2 - [left, top]) / r
    x2y2 = (xy + wh / 2 - [left, top]) / r
    return _finish(np.concatenate([x1y1, x2y2], axis=1), obj, cls, score_threshold, frame_shape)


class DarknetObjectDetector:
    """YOLOv3-family Darknet cfg + weights through OpenCV DNN (the paper's YOLOv3)."""

    def __init__(self, cfg: Path, weights: Path | None = None, classes: Sequence[str] | None = None):
        import cv2
        self.path = Path(cfg)
        weights = Path(weights) if weights else self.path.with_suffix(".weights")
        for p in (self.path, weights):
            if not p.is_file():
                raise ModelError(f"{p}: no such file (Darknet models need the .cfg and its .weights)")
        if not hasattr(cv2.dnn, "readNetFromDarknet"):
            raise ModelError(f"{self.path}: this OpenCV ({cv2.__version__}) cannot read Darknet models "
                             "(removed in OpenCV 5; install opencv-python-headless<5)")
        try:
            self.net = cv2.dnn.readNetFromDarknet(str(self.path), str(weights))
        except cv2.error as exc:
            raise ModelError(f"{self.path}: OpenCV cannot read this Darknet model "
                             f"({str(exc).strip().splitlines()[-1][:160]})") from None
        text = self.path.read_text(errors="replace")
        self.size = tuple(int(_cfg_value(text, k, 416)) for k in ("height", "width"))
        self.outputs = self.net.getUnconnectedOutLayersNames()
        self.classes = tuple(classes or COCO_CLASSES)
        _check_class_count(self.path, int(_cfg_value(text, "classes", len(self.classes))), self.classes)

    def __call__(self, frame: np.ndarray, score_threshold: float) -> ObjectDetections:
        import cv2
        h, w = frame.shape[:2]
        blob = cv2.dnn.blobFromImage(frame, 1 / 255.0, (self.size[1], self.size[0]), swapRB=True, crop=False)
        self.net.setInput(blob)
        out = np.concatenate([o.reshape(-1, o.shape[-1]) for o in self.net.forward(self.outputs)])
        cx, cy, bw, bh = out[:, 0] * w, out[:, 1] * h, out[:, 2] * w, out[:, 3] * h
        boxes = np.column_stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2])
        obj, cls = out[:, 4], out[:, 5:]
        cls = cls / np.where(obj[:, None] > 0, obj[:, None], 1.0)  # OpenCV multiplies in objectness
        return _finish(boxes, obj, np.clip(cls, 0, None), score_threshold, frame.shape)


def _cfg_value(text: str, key: str, default):
    for line in text.splitlines():
        line = line.split("#")[0].strip()
        if line.startswith(key) and "=" in line and line.split("=")[0].strip() == key:
            return line.split("=", 1)[1].strip()
    return default


class OnnxPoseModel:
    """MoveNet MultiPose or ultralytics-pose ONNX models."""

    def __init__(self, path: Path, input_size: int = 256):
        self.path = Path(path)
        self.session = onnx_session(self.path)
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        out = self.session.get_outputs()[0].shape
        if list(out[1:]) == [6, 56]:  # 0-255 RGB: int32 as published, float in a float conversion
            self.layout, self.size = "movenet", input_size
            self.input_dtype = _input_dtype(self.path, self.session, tuple(_DTYPES))
        elif len(out) == 3 and out[1] == 56:
            self.layout = "ultralytics"
            self.size = inp.shape[2] if isinstance(inp.shape[2], int) else 640
            self.input_dtype = _input_dtype(self.path, self.session, FLOAT_INPUTS)
        else:
            raise ModelError(f"{self.path}: output shape {list(out)} matches no known pose layout "
                             f"(MoveNet MultiPose 1×6×56, ultralytics pose 1×56×N)")

    def __call__(self, frame: np.ndarray, score_threshold: float) -> Poses:
        h, w = frame.shape[:2]
        if self.layout == "movenet":  # RGB int32, padded to a square (top-left), S×S
            side = max(h, w)
            img, r, _ = _letterbox(frame, (self.size, self.size), centred=False)
            out = _infer(self.session, self.path, self.input_name, img[:, :, ::-1][None], self.input_dtype)
            kp = out[:, :51].reshape(6, 17, 3)
            keypoints = np.stack([kp[..., 1] * side, kp[..., 0] * side, kp[..., 2]], axis=-1)
            boxes = out[:, [52, 51, 54, 53]] * side
            scores = out[:, 55]
            keep = scores >= score_threshold
            return Poses(keypoints[keep], boxes[keep], scores[keep])
        out, r, (left, top) = _ultralytics_forward(self, frame, (self.size, self.size))
        scores = out[:, 4]
        boxes = np.column_stack([out[:, 0] - out[:, 2] / 2, out[:, 1] - out[:, 3] / 2,
                                 out[:, 0] + out[:, 2] / 2, out[:, 1] + out[:, 3] / 2])
        keep = nms(boxes, scores, score_threshold)
        kp = out[keep, 5:].reshape(-1, 17, 3)
        keypoints = np.stack([(kp[..., 0] - left) / r, (kp[..., 1] - top) / r, kp[..., 2]], axis=-1)
        return Poses(keypoints, (boxes[keep] - [left, top, left, top]) / r, scores[keep])


def load_object_detector(path: str | Path, classes: Sequence[str] | None = None):
    path = Path(path)
    if path.suffix == ".cfg":
        return DarknetObjectDetector(path, classes=classes)
    return OnnxObjectDetector(path, classes)


def read_class_names(path: str | Path) -> list[str]:
    from ..inputfile import InputFileError, read_text
    path = Path(path)
    try:
        names = [line.strip() for line in read_text(path).splitlines() if line.strip()]
    except InputFileError as exc:
        raise ModelError(f"{exc.path}: class names: {exc.problem}") from None
    if not names:
        raise ModelError(f"{path}: no class names in it")
    return names
