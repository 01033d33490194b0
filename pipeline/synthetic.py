"""Detections made in code: hand-written scenes for tests, random clips for the bench.

``ClipBuilder`` writes the v1 JSON document and goes through the real loader,
so a test scene is validated exactly like a user's file. ``random_clip``
builds the arrays directly (an 18,000-frame clip would spend seconds in JSON)
from a simple motion model: hands wander between objects, dwell on them,
carry them, and detections drop out at random.
"""

from __future__ import annotations

from typing import Callable, Iterable, Sequence

import numpy as np

from .detections import Clip, Detections, document, parse_detections
from .types import CONTACT_STATES, Hand, Side

Box = Sequence[float]
BoxAt = Box | Callable[[int], Box]


class ClipBuilder:
    def __init__(self, labels: Sequence[str], num_frames: int, width: int = 640,
                 height: int = 360, name: str = "test", fps: float = 30.0):
        self.labels = list(labels)
        self.clip = {"name": name, "fps": fps, "width": width, "height": height,
                     "num_frames": num_frames}
        self.frames: dict[int, dict] = {}

    def _frame(self, f: int) -> dict:
        return self.frames.setdefault(f, {"index": f, "hands": [], "objects": []})

    def hand(self, person: int, side: str, frames: Iterable[int], box: BoxAt,
             score: float = 0.9, grasp: dict[str, float] | None = None,
             contact: str | None = None) -> "ClipBuilder":
        """``contact``: a detector's contact state (``types.CONTACT_STATES``) in every frame."""
        for f in frames:
            entry = {"person": person, "side": side, "box": list(_at(box, f)), "score": score}
            if grasp is not None:
                entry["grasp"] = grasp
            if contact is not None:
                entry["contact"] = contact
            self._frame(f)["hands"].append(entry)
        return self

    def object(self, track: int, frames: Iterable[int], box: BoxAt,
               label: str | dict[str, float], score: float = 0.9) -> "ClipBuilder":
        probs = self.probs(label)
        for f in frames:
            self._frame(f)["objects"].append(
                {"track": track, "box": list(_at(box, f)), "score": score, "probs": probs})
        return self

    def probs(self, label: str | dict[str, float]) -> list[float]:
        spec = {label: 1.0} if isinstance(label, str) else label
        unknown = set(spec) - set(self.labels)
        if unknown:
            raise ValueError(f"labels not in the vocabulary: {sorted(unknown)}")
        return [float(spec.get(l, 0.0)) for l in self.labels]

    def document(self) -> dict:
        return document(dict(self.clip), self.labels, [self.frames[f] for f in sorted(self.frames)])

    def build(self) -> Detections:
        return parse_detections(self.document(), source=self.clip["name"])


def _at(box: BoxAt, f: int) -> Box:
    return box(f) if callable(box) else box


def random_clip(num_frames: int, persons: int = 2, objects: int = 12, labels: Sequence[str] | None = None,
                seed: int = 0, width: int = 1280, height: int = 720, dropout: float = 0.05,
                hand_pixels: float = 60.0, dwell: tuple[int, int] = (15, 90),
                contact: bool = False, carry: float = 0.3) -> Detections:
    """A plausible random clip: each hand alternates between resting and
    dwelling on (and sometimes carrying) a random object; objects sit on a
    table, jitter, and carried objects follow their hand.

    ``contact``: every hand also carries a detector's contact state
    (``hand_contact``) that is mostly right — P (portable) while it dwells on
    an object, N while it rests — with a fifth of the frames' states wrong or
    missing in runs of a few frames, as a detector errs. The other arrays are
    the same as without it.

    ``carry``: the chance that a dwell carries its object, which is back in its
    place, in one frame, when the dwell ends (a new track for any tracker that
    finds identities itself). The other draws do not depend on it."""
    rng = np.random.default_rng(seed)
    labels = tuple(labels or ("knife", "spoon", "pot", "bowl", "plate", "meat", "tomato", "oil",
                              "cabbage", "lasagne", "food", "spatula", "cup", "bottle", "fork",
                              "carrot"))
    F, T, L = num_frames, objects, len(labels)
    hands = tuple(Hand(p, s) for p in range(persons) for s in (Side.LEFT, Side.RIGHT))
    H = len(hands)

    size = rng.uniform(40, 120, size=(T, 2))
    home = np.column_stack([rng.uniform(100, width - 100, T), rng.uniform(height * 0.4, height - 60, T)])
    centre = np.repeat(home[None], F, axis=0) + rng.normal(0, 1.5, size=(F, T, 2))
    rest = np.column_stack([np.linspace(150, width - 150, H), np.full(H, height * 0.25)])
    hand_c = np.repeat(rest[None], F, axis=0).astype(float)
    dwelling = np.zeros((F, H), dtype=bool)

    for h in range(H):
        f = int(rng.integers(0, 30))
        while f < F:
            length = int(rng.integers(*dwell))
            stop = min(F, f + length)
            if rng.random() < 0.7 and T:
                t = int(rng.integers(T))
                offset = rng.normal(0, 8, size=2)
                if rng.random() < carry:  # carry it somewhere, hand and object together
                    path = np.linspace(centre[f, t], rest[h] + rng.normal(0, 80, 2), stop - f)
                    centre[f:stop, t] = path
                hand_c[f:stop, h] = centre[f:stop, t] + offset
                dwelling[f:stop, h] = True
            f = stop + int(rng.integers(5, 40))

    box = lambda c, s: np.concatenate([c - s / 2, c + s / 2], axis=-1)  # noqa: E731
    object_box = box(centre, size[None])
    hand_box = box(hand_c + rng.normal(0, 2, size=(F, H, 2)), np.full((1, H, 2), hand_pixels))

    truth = rng.integers(L, size=T)
    logits = rng.normal(0, 1, size=(F, T, L))
    logits[:, np.arange(T), truth] += 3.0
    probs = np.exp(logits)
    probs /= probs.sum(axis=-1, keepdims=True)

    hand_score = rng.uniform(0.5, 1.0, size=(F, H))
    object_score = rng.uniform(0.5, 1.0, size=(F, T))
    hand_score[rng.random((F, H)) < dropout] = np.nan
    object_score[rng.random((F, T)) < dropout] = np.nan
    hand_box[np.isnan(hand_score)] = np.nan
    object_box[np.isnan(object_score)] = np.nan
    probs[np.isnan(object_score)] = np.nan
    hand_contact = _contact_states(rng, dwelling, hand_score) if contact else None  # drawn last: the rest alike
    clip = Clip(f"random-{F}", 30.0, width, height, F)
    return Detections(clip, labels, hands, tuple(range(T)), hand_box, hand_score, object_box,
                      object_score, probs, None, np.arange(F), source=clip.name, hand_contact=hand_contact)


def _contact_states(rng: np.random.Generator, dwelling: np.ndarray, hand_score: np.ndarray) -> np.ndarray:
    """A detector's contact state per ``[frame, hand]``: P while dwelling, N otherwise,
    then runs of 1-8 frames (a fifth of all frames) made some other state or none."""
    states = np.where(dwelling, float(CONTACT_STATES.index("P")), float(CONTACT_STATES.index("N")))
    F, H = states.shape
    for h in range(H):
        f = 0
        while f < F:
            f += int(rng.integers(0, 20))
            run = int(rng.integers(1, 9))
            states[f:f + run, h] = np.nan if rng.random() < 0.3 else float(rng.integers(len(CONTACT_STATES)))
            f += run
    states[np.isnan(hand_score)] = np.nan
    return states
