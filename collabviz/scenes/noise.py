"""What a real detector would report for a scene: the detector-noise model.

Modelled on what YOLO-family detectors and OpenPose hand crops do on
cooking video: boxes jitter a few percent of their size from frame to frame;
detections drop out now and then, sometimes for a few frames in a row; the
class scores are a full distribution in which look-alike classes (pot/pan/
bowl, spoon/fork/spatula, oil/bottle, ...) take a share and now and then win
a frame; hand boxes are loose crops around the wrist, larger than the hand,
so they overlap whatever lies near the hand, held or not.
"""

from __future__ import annotations

import numpy as np

from pipeline.detections import document

from .model import Scene

#: Look-alike classes a detector confuses each label with.
CONFUSIONS = {
    "pot": ("pan", "bowl"), "pan": ("pot",), "bowl": ("pot", "cup", "plate"),
    "plate": ("bowl",), "cup": ("bowl", "bottle"), "spoon": ("fork", "spatula"),
    "fork": ("spoon",), "knife": ("spatula", "fork"), "spatula": ("spoon", "knife"),
    "meat": ("food", "bread"), "cabbage": ("lettuce",), "lettuce": ("cabbage",),
    "oil": ("bottle",), "bottle": ("oil", "cup"), "lasagne": ("bread", "food"),
    "bread": ("food",), "food": ("meat",), "tomato": ("food",),
}

HAND_BOX = 32.0        # px, a hand crop for an adult at scale 1
JITTER = 0.03          # box coordinate noise, fraction of the box size
MISS = 0.02            # chance a detection is missing in a frame
BURST = 0.008          # chance a multi-frame dropout starts
TRUE_MASS = (0.55, 0.92)


def detect(scene: Scene, labels: tuple[str, ...], seed: int, noise: bool = True) -> dict:
    """The scene as a ``collabviz.detections`` v1 document."""
    rng = np.random.default_rng(seed)
    people = {p.index: p for p in scene.people}
    frames = [{"index": f, "hands": [], "objects": []} for f in range(scene.frames)]
    for hand in scene.hands:
        size = HAND_BOX * people[hand.person].scale
        misses = _dropouts(rng, scene.frames) if noise else np.zeros(scene.frames, bool)
        for f in range(scene.frames):
            if misses[f]:
                continue
            x, y = hand.at(f)
            s = size * (1 + rng.normal(0, 0.06)) if noise else size
            if noise:
                x, y = x + rng.normal(0, 1.5), y + rng.normal(0, 1.5)
            frames[f]["hands"].append({
                "person": hand.person, "side": hand.side,
                "box": _round([x - s / 2, y - s / 2, x + s / 2, y + s / 2]),
                "score": round(float(rng.uniform(0.55, 0.95)) if noise else 0.9, 3)})
    for thing in scene.things:
        misses = _dropouts(rng, scene.frames) if noise else np.zeros(scene.frames, bool)
        for f in range(scene.frames):
            if misses[f]:
                continue
            x1, y1, x2, y2 = thing.box(f)
            if noise:
                w, h = x2 - x1, y2 - y1
                x1, x2 = x1 + rng.normal(0, JITTER * w), x2 + rng.normal(0, JITTER * w)
                y1, y2 = y1 + rng.normal(0, JITTER * h), y2 + rng.normal(0, JITTER * h)
                x1, x2 = min(x1, x2), max(x1, x2)
                y1, y2 = min(y1, y2), max(y1, y2)
            frames[f]["objects"].append({
                "track": thing.track, "box": _round([x1, y1, x2, y2]),
                "score": round(float(rng.uniform(0.5, 0.95)) if noise else 0.9, 3),
                "probs": _probs(rng, thing.label, labels) if noise else
                [1.0 if l == thing.label else 0.0 for l in labels]})
    return document({"name": scene.name, "fps": 30.0, "width": 640, "height": 360,
                     "num_frames": scene.frames, "video": "video.mp4"},
                    list(labels), [fr for fr in frames if fr["hands"] or fr["objects"]])


def _dropouts(rng: np.random.Generator, frames: int) -> np.ndarray:
    miss = rng.random(frames) < MISS
    for start in np.flatnonzero(rng.random(frames) < BURST):
        miss[start:start + int(rng.integers(2, 6))] = True
    return miss


def _probs(rng: np.random.Generator, label: str, labels: tuple[str, ...]) -> list[float]:
    """A full class distribution: most mass on the truth, a share on look-alikes,
    a little everywhere; one frame in twenty a look-alike wins."""
    p = rng.dirichlet(np.full(len(labels), 0.3)) * 0.04
    true_mass = rng.uniform(*TRUE_MASS)
    partners = [labels.index(c) for c in CONFUSIONS.get(label, ()) if c in labels]
    share = (1 - true_mass) * 0.96
    if partners:
        p[partners] += rng.dirichlet(np.ones(len(partners))) * share
    else:
        p += rng.dirichlet(np.ones(len(labels))) * share
    p[labels.index(label)] += true_mass
    if partners and rng.random() < 0.05:  # a look-alike wins this frame
        j = partners[int(rng.integers(len(partners)))]
        i = labels.index(label)
        p[i], p[j] = p[j], p[i]
    p /= p.sum()
    out = [round(float(v), 5) for v in p]
    out[int(np.argmax(out))] += round(1.0 - sum(out), 5)  # exact sum after rounding
    return out


def _round(box):
    return [round(float(v), 2) for v in box]
