"""The ``collabviz.detections`` v1 format as a JSON Schema (draft 2020-12).

For people writing their own converters: ``collabviz schema`` prints it, any
JSON Schema validator checks a file against it. It is built from the
loader's own constants (format, version, limits, grasp types), so it cannot
drift from them. What a schema cannot say — ``probs`` has one entry per
label and sums to 1, ``index`` is below ``num_frames``, a hand or track
appears once per frame — the loader checks (``pipeline/detections.py``) and
the descriptions say.
"""

from __future__ import annotations

from typing import Any

from .detections import FORMAT, MAX_COORDINATE, MAX_SIDE, PROB_SUM_TOLERANCE, VERSION
from .types import CONTACT_STATES, GRASP_TYPES, HAND_KEYPOINTS, HAND_OWNER_RULES


def detections_schema() -> dict[str, Any]:
    number = {"type": "number", "minimum": -MAX_COORDINATE, "maximum": MAX_COORDINATE}
    box = {"type": "array", "items": number, "minItems": 4, "maxItems": 4,
           "description": "[x1, y1, x2, y2] in pixels, x1 <= x2 and y1 <= y2"}
    score = {"type": "number", "minimum": 0}
    probability = {"type": "number", "minimum": 0}
    hand = {"type": "object", "required": ["person", "side", "box", "score"], "properties": {
        "person": {"type": "integer", "minimum": 0, "description": "person number (P1 is person 0)"},
        "side": {"enum": ["left", "right"], "description": "the person's own left or right"},
        "box": box, "score": score,
        "grasp": {"type": "object", "additionalProperties": False,
                  "properties": {g: probability for g in GRASP_TYPES},
                  "description": f"grasp type distribution (sums to 1 ± {PROB_SUM_TOLERANCE})"},
        "contact": {"enum": list(CONTACT_STATES), "description": "a hand-object detector's contact state "
                    "(100DOH: N none, S self, O other person, P portable object, F stationary object), as "
                    "`collabviz import epic-hoa` writes it; absent or null: no state. Read by the "
                    "`detector_contact` cue (docs/pipeline.md)"},
        "keypoints": {"type": ["array", "null"], "items": number, "minItems": 2 * HAND_KEYPOINTS,
                      "maxItems": 2 * HAND_KEYPOINTS,
                      "description": f"a hand detector's {HAND_KEYPOINTS} landmarks, flattened as x0, y0, x1, y1, "
                      "... in pixels, in MediaPipe's order (0 wrist, then each finger from its base to its tip: "
                      "thumb 1-4, index 5-8, middle 9-12, ring 13-16, little 17-20); `collabviz detect "
                      "--hand-landmarks` writes them; absent or null: none"},
        "assigned": {"enum": [*HAND_OWNER_RULES, None], "description": "which rule gave this hand its person "
                     "and side (docs/format.md, Whose hand): wrist-inside / wrist-nearest (a pose wrist), "
                     "wrist-box (a pose wrist's extrapolated box, no hand detected there), tracks (grouped by "
                     "track and handedness), persons (--persons N); absent or null: not said"}}}
    obj = {"type": "object", "required": ["track", "box", "score", "probs"], "properties": {
        "track": {"type": "integer", "description": "track id: the same object over frames"},
        "box": box, "score": score,
        "probs": {"type": "array", "items": probability,
                  "description": f"belief over `labels`: one entry per label, sums to 1 ± {PROB_SUM_TOLERANCE}"}}}
    person = {"type": "object", "required": ["id", "box", "score"], "properties": {
        "id": {"type": "integer", "minimum": 0}, "box": box, "score": score}}
    frame = {"type": "object", "required": ["index"], "properties": {
        "index": {"type": "integer", "minimum": 0, "description": "0-based, below clip.num_frames; each frame "
                  "listed at most once (an unlisted frame has no detections)"},
        "hands": {"type": "array", "items": hand, "description": "each (person, side) at most once per frame"},
        "objects": {"type": "array", "items": obj, "description": "each track at most once per frame"},
        "persons": {"type": "array", "items": person}}}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://collabviz.invalid/schemas/detections-v1.json",
        "title": "collabviz.detections v1",
        "description": "Per-frame hands and tracked objects of one clip (docs/format.md).",
        "type": "object", "required": ["format", "version", "clip", "labels", "frames"],
        "properties": {
            "format": {"const": FORMAT}, "version": {"const": VERSION},
            "clip": {"type": "object", "required": ["name", "fps", "width", "height", "num_frames"], "properties": {
                "name": {"type": "string"},
                "fps": {"type": "number", "exclusiveMinimum": 0},
                "width": {"type": "integer", "minimum": 1, "maximum": MAX_SIDE},
                "height": {"type": "integer", "minimum": 1, "maximum": MAX_SIDE},
                "num_frames": {"type": "integer", "minimum": 1},
                "video": {"type": "string", "minLength": 1, "description": "the video, relative to this file's folder"}}},
            "labels": {"type": "array", "minItems": 1, "uniqueItems": True,
                       "items": {"type": "string", "minLength": 1}},
            "frames": {"type": "array", "items": frame},
        },
    }
