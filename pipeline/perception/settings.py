"""What ``collabviz detect`` adds to a v1 header: its settings (knobs, and the type of
each as the header keeps it) and a cache entry's stamp.

A file ``detect`` writes carries its settings in the header (``detector``), and a
cache entry starts with its stamp (``cache``); the v1 loader's fast path
(``pipeline.bulk``) reads a header with an explicit Arrow schema and gives up at a
field it does not know, so it needs both layouts. Declaring the settings here,
below both the detector (``detect.py``) and the loader (``detections.py``,
``bulk.py``), lets both read one declaration without an import cycle: this
module imports only ``params``.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass

from ..params import Knobs, knob

FILE_SETTINGS = ("objects", "poses", "hands", "hand_landmarks", "classes", "class_map")  # settings that name files


@dataclass(frozen=True)
class DetectSettings(Knobs):
    objects: str | None = knob(None, help="object detector: YOLOX / ultralytics ONNX, or a Darknet .cfg "
                                          "(its .weights beside it)")
    poses: str | None = knob(None, help="pose model: MoveNet MultiPose or ultralytics-pose ONNX")
    hands: str | None = knob(None, help="palm detector: MediaPipe's palm_detection_full ONNX (hands "
                                        "without a body, as in close-ups)")
    hand_landmarks: str | None = knob(None, help="hand-landmark model beside the palm detector: MediaPipe's "
                                                 "hand_landmark_full ONNX (21 keypoints, handedness, and "
                                                 "hands followed between frames without the palm detector)")
    classes: str | None = knob(None, help="class names of the object model, one per line "
                                          "(default: the model's metadata, else COCO's 80)")
    class_map: str | None = knob(None, help="TOML file mapping model classes to pipeline labels "
                                            "(default: the shipped COCO kitchen map)")
    object_score: float = knob(0.3, min=0.0, max=1.0, step=0.05, help="minimum object score")
    person_score: float = knob(0.25, min=0.0, max=1.0, step=0.05, help="minimum person score")
    keypoint_score: float = knob(0.2, min=0.0, max=1.0, step=0.05, help="minimum wrist/elbow confidence")
    hand_score: float = knob(0.5, min=0.0, max=1.0, step=0.05, help="minimum palm score of the palm detector")
    hand_presence: float = knob(0.5, min=0.0, max=1.0, step=0.05,
                                help="minimum hand presence the landmark model gives; below it a hand is lost")
    palm_interval: int = knob(10, min=0, max=100_000, step=1,
                              help="look for new hands every N frames while fewer than max_hands are "
                                   "followed by their landmarks (1: every frame, 0: only when one is lost)")
    max_hands: int = knob(4, min=1, max=64, step=1, help="most hands the hand detector follows at once")
    wrist_reach: float = knob(1.0, min=0.0, max=10.0, step=0.1,
                              help="a detected hand takes a pose wrist at most this many hand sizes away")
    persons: int = knob(0, min=0, max=64, step=1,
                        help="hands that no pose wrist claims belong to this many persons (0: as many as "
                             "their tracks and handedness need; 1: a single cook)")
    max_frames: int = knob(0, min=0, max=10_000_000, step=1, help="stop after this many frames (0: all)")

    @property
    def has_models(self) -> bool:
        """Whether any detector model is named (else there is nothing to detect with)."""
        return bool(self.objects or self.poses or self.hands)


def _setting_types() -> dict[str, type]:
    """Each setting's value type as it lands in the header, where an unset (None) setting is
    left out: ``str | None`` is a ``str``."""
    hints = typing.get_type_hints(DetectSettings)
    out = {}
    for f in dataclasses.fields(DetectSettings):
        kinds = [t for t in typing.get_args(hints[f.name]) or (hints[f.name],) if t is not type(None)]
        if len(kinds) != 1 or kinds[0] not in (str, int, float, bool):
            raise TypeError(f"DetectSettings.{f.name}: a header keeps str, int, float or bool, not {hints[f.name]}")
        out[f.name] = kinds[0]
    return out


#: every setting's name and value type, in field order (``bulk``'s schema of ``detector`` is built from it)
SETTING_TYPES: dict[str, type] = _setting_types()


#: a cache entry's stamp, ``{"cache": {"key": ..., "input": ...}}``, its fields' types
CACHE_STAMP_TYPES: dict[str, type] = {"key": str, "input": str}


def cache_stamp(key: str, input_digest: str) -> dict[str, dict[str, str]]:
    """The stamp a cache entry starts with: the key it was written under and the input's digest."""
    return {"cache": dict(zip(CACHE_STAMP_TYPES, (key, input_digest)))}
