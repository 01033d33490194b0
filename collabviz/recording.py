"""Every stage of a run as one Rerun recording.

Entity tree (one function below per branch):

    scene/video                         the clip (AssetVideo + frame references, or JPEG frames)
    scene/hands, scene/objects          per-frame boxes, labelled
    scene/persons                       person boxes, when the detections carry them (real video)
    scene/links/hand_object/{kept,dropped}   round 1 pairs (Alg. 1), kept vs removed by K1
    scene/links/tool_object/{kept,dropped}   round 2 pairs, kept vs removed by K2
    ownership/<label>_<track>           which hand holds each object, frame by frame
    distance/{hand_object,tool_object}/<hand>, .../threshold   nearest-object distance
    cues/<cue>/<hand>                   each contact cue's value (pipeline/cues/), per hand
    sentences/lanes/<n>                 each sentence's frame span on the timeline
    sentences/events                    a log line at each sentence's start
    sentences/<n>/tree, /actions, /summary   parse tree, eq. (1) distribution, text
    sentences/<n>/explain               the chain of evidence (pipeline.explain), one text document
    run/missing                         each expected sentence the run lacks: the stage that rejected it
    run/params, run/verdict             this run's parameters; truth and verdict

Per-frame data goes out with ``send_columns``: one call per entity for the
whole clip. Frame ``f`` is the ``frame`` sequence timeline; an empty batch
at a frame clears what the previous frame showed.

What is logged splits by what it depends on (``log_result`` writes all of it):
``log_clip`` — the video and the detected boxes, the same for every parameter
set; ``log_pairing_layers`` — what Alg. 1's parameters decide (links,
ownership, distances); ``log_sentence`` per sentence; ``log_run``. Each takes
a ``root`` entity prefix, so the live tuning session (``session.py``) can send
the clip once and each run's layers under ``runs/<n>/``, re-using the layers an
earlier run already sent; ``blueprint(..., roots=...)`` points the views there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from pipeline.boxes import centres, half_sizes
from pipeline import markup
from pipeline.atomic import atomic_path
from pipeline.detections import Detections
from pipeline.pairing import NONE
from pipeline.result import Result

from .compat.rerun import BlueprintSender, line_strip_type
from .truth import Verdict
from .video import TIMELINE, frame_index, log_video

APP_ID = "collabviz"
# Red means "not in the truth" everywhere (the window's list, the sentence bars): no person is red.
PERSON_COLOURS = [(70, 130, 230), (60, 180, 90), (240, 170, 40), (170, 90, 210), (40, 190, 200), (230, 120, 180)]
WRONG_COLOUR = (179, 38, 30)   # #b3261e, the window's red
OBJECT_COLOUR = (250, 250, 250)
DROPPED = (150, 150, 150, 110)


def person_colour(person: int) -> tuple[int, int, int]:
    return PERSON_COLOURS[person % len(PERSON_COLOURS)]


def sentence_colour(person: int, wrong: bool) -> tuple[int, int, int]:
    """A sentence's colour, in the viewer's bars and the window's list alike: red when
    the truth does not expect it, else its (first) hand's person's."""
    return WRONG_COLOUR if wrong else person_colour(person)


def new_recording(name: str) -> rr.RecordingStream:
    """A fresh recording per run: Rerun's Clear is not retroactive, so a re-run
    with new parameters must not share a recording with the old one."""
    import uuid
    rec = rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid4()), send_properties=False)
    rec.set_log_time_enabled(False)  # the frame timeline is the only clock that means anything here
    rec.send_recording_name(name)
    return rec


def log_result(rec: rr.RecordingStream, result: Result, video: Path | None = None,
               truth: Verdict | None = None) -> None:
    """One complete, self-contained recording of a run."""
    log_clip(rec, result.detections, video)
    log_pairing_layers(rec, result)
    log_sentences(rec, result, wrong=truth.extra if truth else ())
    if not result.sentences:   # the sentences view shows this note instead of an empty timeline
        log_sentences_document(rec, result)
    log_explanations(rec, result, truth)
    log_run(rec, result, truth)
    from .bands import log_known_bands  # the clip's sweep, when its bands are known
    log_known_bands(rec, result)


def log_clip(rec: rr.RecordingStream, det: Detections, video: Path | None = None) -> None:
    """What no parameter changes: the video and the detections (once per clip)."""
    log_video(rec, det.num_frames, video)
    log_detections(rec, det)


def clip_chunks(det: Detections, video: Path | None = None) -> list:
    """``log_clip``'s data as Rerun chunks, built once and sent to any number of
    recordings with ``send_chunks`` (18,000 frames: 0.1 s to send, against
    1.3 s to build the box columns again)."""
    import tempfile
    from rerun.chunk import RrdReader
    with tempfile.TemporaryDirectory(prefix="collabviz-clip-") as tmp:
        path = Path(tmp) / "clip.rrd"
        rec = rr.RecordingStream(APP_ID, send_properties=False)
        rec.set_log_time_enabled(False)
        rec.save(path)
        log_clip(rec, det, video)
        rec.flush()
        rec.disconnect()
        return RrdReader(str(path)).store().stream().to_chunks()


def log_pairing_layers(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """What Alg. 1's parameters decide: links, ownership lanes, distances."""
    log_links(rec, result, root)
    log_ownership(rec, result, root)
    log_distances(rec, result, root)
    log_cues(rec, result, root)


# --- detections -------------------------------------------------------------

def _boxes_columns(boxes: np.ndarray, present: np.ndarray, labels: np.ndarray, colours: np.ndarray):
    """Boxes of all slots, frame by frame: ``boxes[f, slot]``, kept where ``present``."""
    f_idx, s_idx = np.nonzero(present)
    b = boxes[f_idx, s_idx]
    cols = rr.Boxes2D.columns(centers=centres(b), half_sizes=half_sizes(b),
                              labels=pa.array(labels[f_idx, s_idx], type=pa.string()),  # C, not a Python loop
                              colors=colours[s_idx])
    return cols.partition(present.sum(axis=1))


@dataclass(frozen=True)
class BoxLayer:
    """One kind of box in the scene: ``boxes[f, slot]`` where ``present``, a short
    name per (frame, slot) drawn beside the box and the full text for hover."""

    path: str
    boxes: np.ndarray
    present: np.ndarray
    short: np.ndarray      # [F, slots] object: "P1 RH", "spoon #2"
    full: np.ndarray       # [F, slots] object: "P1 RH 0.84", "spoon 0.56 #2"
    colours: np.ndarray    # [slots, 3] uint8


def box_layers(det: Detections) -> list[BoxLayer]:
    """The scene's boxes, hands first (their labels get the first places)."""
    F, out = det.num_frames, []
    if det.hands:
        tokens = np.array([f"P{h.person + 1} {h.side.letter}H" for h in det.hands], dtype=object)
        scores = np.char.mod("%.2f", np.nan_to_num(det.hand_score)).astype(object)
        short = np.tile(tokens, (F, 1))
        out.append(BoxLayer("scene/hands", det.hand_box, det.hand_present, short, short + " " + scores,
                            np.array([person_colour(h.person) for h in det.hands], dtype=np.uint8)))
    if det.tracks:
        probs = det.object_probs_filled
        top = probs.argmax(axis=2)
        names = np.array(det.labels, dtype=object)[top]
        p = np.char.mod("%.2f", np.take_along_axis(probs, top[..., None], axis=2)[..., 0]).astype(object)
        track = np.array([f" #{t}" for t in det.tracks], dtype=object)[None, :]
        out.append(BoxLayer("scene/objects", det.object_box, det.object_present, names + track,
                            names + " " + p + track,
                            np.tile(np.array(OBJECT_COLOUR, dtype=np.uint8), (len(det.tracks), 1))))
    if det.person_box is not None:
        names = np.array([f"P{pid + 1}" for pid in det.person_ids], dtype=object)
        scores = np.char.mod("%.2f", np.nan_to_num(det.person_score)).astype(object)
        short = np.tile(names, (F, 1))
        out.append(BoxLayer("scene/persons", det.person_box, ~np.isnan(det.person_score), short,
                            short + " " + scores,
                            np.array([person_colour(pid) for pid in det.person_ids], dtype=np.uint8)))
    return out


def log_detections(rec: rr.RecordingStream, det: Detections) -> None:
    """The boxes, their labels off (Rerun puts every label under its box's centre, where
    a hand's and its tool's pile up); the full text stays on the box for hover and
    selection, and ``scene/labels`` draws the short names where ``place_labels`` put them."""
    F = det.num_frames
    layers = box_layers(det)
    for layer in layers:
        rec.send_columns(layer.path, indexes=frame_index(F),
                         columns=_boxes_columns(layer.boxes, layer.present, layer.full, layer.colours))
        rec.log(layer.path, rr.Boxes2D.from_fields(show_labels=False), static=True)
    if det.person_box is not None:
        rec.log("scene/persons", rr.Boxes2D.from_fields(radii=0.5, draw_order=5.0, show_labels=False), static=True)
    if layers:
        log_box_labels(rec, det, layers)


# --- box labels: placed so that none covers another ------------------------------

#: How Rerun 0.41 draws a label (re_view_spatial ui.rs): a single-line galley, its top
#: 5 px below the anchor, centred, on a background 6 px wider each side and 4 px taller.
LABEL_CHAR_PX = 7.0      # an upper bound of the viewer's label font (12 px Inter) per character
LABEL_LINE_PX = 16.0
LABEL_PAD_PX = (6.0, 4.0)
LABEL_OFFSET_PX = 5.0
#: The scene view's size in the 1280 x 800 window (pixels): labels keep apart from this size up
LABEL_VIEW_PX = (470.0, 264.0)
LABEL_GAP_PX = 2.0


def label_scale(width: float, height: float) -> float:
    """Screen pixels per video pixel in the smallest scene view the layout is made for."""
    return min(LABEL_VIEW_PX[0] / width, LABEL_VIEW_PX[1] / height)


def label_rects(anchors: np.ndarray, chars: np.ndarray, scale: float) -> np.ndarray:
    """``[..., 4]`` (x0, y0, x1, y1) in video pixels of labels of ``chars`` characters
    anchored at ``anchors`` ``[..., 2]``, as the viewer draws them at ``scale``."""
    half = (chars * LABEL_CHAR_PX / 2 + LABEL_PAD_PX[0]) / scale
    top = (LABEL_OFFSET_PX - LABEL_PAD_PX[1]) / scale
    bottom = (LABEL_OFFSET_PX + LABEL_LINE_PX + LABEL_PAD_PX[1]) / scale
    x, y = anchors[..., 0], anchors[..., 1]
    return np.stack([x - half, y + top, x + half, y + bottom], axis=-1)


def _overlaps(a: np.ndarray, b: np.ndarray, gap: float) -> np.ndarray:
    return ((a[..., 0] < b[..., 2] + gap) & (b[..., 0] < a[..., 2] + gap)
            & (a[..., 1] < b[..., 3] + gap) & (b[..., 1] < a[..., 3] + gap))


def place_labels(boxes: np.ndarray, present: np.ndarray, chars: np.ndarray, width: float, height: float,
                 scale: float) -> np.ndarray:
    """``[F, n, 2]`` label anchors for ``n`` boxes ``[F, n, 4]`` (NaN where absent): each
    label, in order, takes the first place that keeps it clear of the labels placed before
    it in its frame and inside the picture: under its box, above it, inside its top, beside
    it, then further down or up a line at a time. All frames at once (numpy), a label at a time."""
    F, n = present.shape
    anchors = np.full((F, n, 2), np.nan)
    placed = np.full((F, n, 4), np.nan)
    line = (LABEL_OFFSET_PX + LABEL_LINE_PX + LABEL_PAD_PX[1] + LABEL_GAP_PX) / scale
    gap = LABEL_GAP_PX / scale
    for i in range(n):
        b = boxes[:, i]
        cx, cy = (b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2 - line / 2
        half = (chars[:, i] * LABEL_CHAR_PX / 2 + LABEL_PAD_PX[0] + LABEL_GAP_PX) / scale
        below, above = b[:, 3], b[:, 1] - line
        places = [(cx, below), (cx, above), (cx, b[:, 1]), (b[:, 2] + half, cy), (b[:, 0] - half, cy)]
        places += [(cx, y) for k in range(1, 8) for y in (below + k * line, above - k * line)]
        chosen = np.full(F, np.nan)
        for x, y in places:
            rect = label_rects(np.stack([x, y], axis=1), chars[:, i], scale)
            inside = (rect[:, 1] >= 0) & (rect[:, 3] <= height)
            # stay in the picture sideways by sliding, not by skipping the place
            shift = np.clip(-rect[:, 0], 0, None) - np.clip(rect[:, 2] - width, 0, None)
            rect = rect + np.stack([shift, np.zeros(F), shift, np.zeros(F)], axis=1)
            free = inside & ~_overlaps(rect[:, None], placed[:, :i], gap).any(axis=1)
            take = free & np.isnan(chosen) & present[:, i]
            chosen = np.where(take, y, chosen)
            anchors[take, i] = np.stack([x + shift, y], axis=1)[take]
            placed[take, i] = rect[take]
        crowded = present[:, i] & np.isnan(chosen)     # no free place: under its box, as Rerun would
        anchors[crowded, i] = np.stack([cx, below], axis=1)[crowded]
        placed[crowded, i] = label_rects(anchors[crowded, i], chars[crowded, i], scale)
    return anchors


def box_label_texts(layers: Sequence[BoxLayer]) -> tuple[np.ndarray, np.ndarray]:
    """``[F, n]`` label texts of every box layer side by side, and their first lines'
    lengths (the viewer shows the first line, with "…" when there are more)."""
    texts = np.concatenate([layer.short + "\n" + layer.full for layer in layers], axis=1)
    chars = np.concatenate([np.vectorize(len, otypes=[float])(layer.short) + 1 for layer in layers], axis=1)
    return texts, chars


def log_box_labels(rec: rr.RecordingStream, det: Detections, layers: Sequence[BoxLayer]) -> None:
    """``scene/labels``: each box's short name at its placed anchor (an invisible point);
    the hover shows the full text (its second line)."""
    boxes = np.concatenate([layer.boxes for layer in layers], axis=1)
    present = np.concatenate([layer.present for layer in layers], axis=1)
    colours = np.concatenate([layer.colours for layer in layers], axis=0)
    texts, chars = box_label_texts(layers)
    w, h = det.clip.width, det.clip.height
    anchors = place_labels(np.where(present[..., None], boxes, np.nan), present, chars, w, h, label_scale(w, h))
    f_idx, s_idx = np.nonzero(present)
    cols = rr.Points2D.columns(positions=anchors[f_idx, s_idx],
                               labels=pa.array(texts[f_idx, s_idx], type=pa.string()), colors=colours[s_idx])
    rec.send_columns("scene/labels", indexes=frame_index(det.num_frames), columns=cols.partition(present.sum(axis=1)))
    rec.log("scene/labels", rr.Points2D.from_fields(radii=0.0, show_labels=True, draw_order=40.0), static=True)


def _links_columns(start: np.ndarray, end: np.ndarray, mask: np.ndarray, colours: np.ndarray):
    """One two-point line strip per masked (frame, hand), coloured ``colours[hand]``."""
    f_idx, h_idx = np.nonzero(mask)
    strips = np.stack([start[f_idx, h_idx], end[f_idx, h_idx]], axis=1)
    cols = rr.LineStrips2D.columns(strips=_two_point_strips(strips), colors=colours[h_idx])
    return cols.partition(mask.sum(axis=1))


_STRIPS = line_strip_type()


def _two_point_strips(strips: np.ndarray) -> pa.Array:
    """``[n, 2, 2]`` points as the Arrow line-strip array, built directly: the SDK's
    own conversion walks the strips in Python (76 ms for 40,000 links, this 2 ms)."""
    points = pa.FixedSizeListArray.from_arrays(pa.array(strips.reshape(-1), type=pa.float32()),
                                               type=_STRIPS.value_type)
    offsets = pa.array(np.arange(0, 2 * len(strips) + 1, 2, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, points, type=_STRIPS)


def log_links(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    log_hand_links(rec, result, root)
    log_tool_links(rec, result, root)


def _link_colours(det: Detections) -> tuple[np.ndarray, np.ndarray]:
    """Kept links in their person's colour, dropped ones dimmed, per hand."""
    colours = np.array([(*person_colour(h.person), 255) for h in det.hands], dtype=np.uint8)
    return colours, np.tile(np.array(DROPPED, dtype=np.uint8), (len(det.hands), 1))


def log_hand_links(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """Round 1: hand → object, kept (K1) and dropped."""
    det, p = result.detections, result.pairing
    if det.hands and det.tracks:
        _log_round_links(rec, det, f"{root}scene/links/hand_object", det.hand_centre,
                         _object_at(det, p.raw_object), p.raw_object, p.kept_object, radius=2.5)


def log_tool_links(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """Round 2: held tool → the object it acts on, kept (K2) and dropped."""
    det, p = result.detections, result.pairing
    if det.hands and det.tracks:
        _log_round_links(rec, det, f"{root}scene/links/tool_object", _object_at(det, p.kept_object),
                         _object_at(det, p.raw_target), p.raw_target, p.kept_target, radius=2.0)


def _object_at(det: Detections, slots: np.ndarray) -> np.ndarray:
    """``[frame, hand, 2]`` centres of the objects in ``slots`` (any object where -1: masked later)."""
    return det.object_centre[np.arange(det.num_frames)[:, None], np.maximum(slots, 0)]


def _log_round_links(rec: rr.RecordingStream, det: Detections, path: str, start: np.ndarray, end: np.ndarray,
                     raw: np.ndarray, kept: np.ndarray, radius: float) -> None:
    colours, dim = _link_colours(det)
    for name, mask, colour in (("kept", kept != NONE, colours), ("dropped", (raw != NONE) & (kept == NONE), dim)):
        rec.send_columns(f"{path}/{name}", indexes=frame_index(det.num_frames),
                         columns=_links_columns(start, end, mask, colour))
    rec.log(f"{path}/kept", rr.LineStrips2D.from_fields(radii=radius), static=True)
    rec.log(f"{path}/dropped", rr.LineStrips2D.from_fields(radii=1.0), static=True)


# --- ownership and distances ------------------------------------------------

def log_ownership(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """One lane per object: the hand(s) holding it, set only where it changes."""
    det = result.detections
    hand_tokens = [h.token for h in det.hands]
    for t, track in enumerate(det.tracks):
        codes = result.holders[:, t]
        if not np.any(codes):
            continue
        change = np.flatnonzero(np.diff(codes, prepend=-1))
        state = {int(c): "+".join(tok for h, tok in enumerate(hand_tokens) if c >> h & 1)
                 for c in np.unique(codes[change])}
        held = sorted(c for c in state if c)
        first_hand = [det.hands[int(c & -c).bit_length() - 1] for c in held]  # lowest set bit
        label = det.labels[int(result.pairing.belief[t].argmax())]
        path = f"{root}ownership/{label.replace(' ', '_')}_{track}"
        rec.log(path, rr.StateConfiguration(
            values=[state[c] for c in held], labels=[state[c] for c in held],
            colors=np.array([_rgba(person_colour(h.person)) for h in first_hand], dtype=np.uint32)),
            static=True)
        rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, sequence=change)],
                         columns=rr.StateChange.columns(state=[state[int(c)] for c in codes[change]]))


def _rgba(rgb: Sequence[int]) -> int:
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


DISTANCE_BRANCHES = ("hand_object", "tool_object")


def log_distances(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    for branch in DISTANCE_BRANCHES:
        log_distance_branch(rec, result, branch, root)


def branch_distances(result: Result, branch: str) -> tuple[np.ndarray, float]:
    """``[frame, hand]`` nearest-object distances (pixels) of one round, and its threshold."""
    p, params = result.pairing, result.params
    if branch == "hand_object":
        return p.hand_distance, params.hand_object_threshold
    return p.tool_distance, params.tool_object_threshold


def log_distance_branch(rec: rr.RecordingStream, result: Result, branch: str, root: str = "") -> None:
    """Each hand's (round 2: held tool's) nearest-object distance, in frame-diagonal
    units like the thresholds, with the threshold drawn as a line."""
    det = result.detections
    F, diag = det.num_frames, det.clip.diagonal
    distances, threshold = branch_distances(result, branch)
    _log_hand_series(rec, det, f"{root}distance/{branch}", distances / diag)
    path = f"{root}distance/{branch}/threshold"
    rec.log(path, rr.SeriesLines(colors=[(255, 255, 255)], names=["threshold"], widths=[1.0]), static=True)
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, sequence=[0, max(F - 1, 0)])],
                     columns=rr.Scalars.columns(scalars=[threshold, threshold]))


def log_cues(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """Every cue's value per hand (``Pairing.cues``): what the cues saw between
    each hand and the object it paired with (or its nearest), whether or not
    the cue was switched on."""
    for name in result.pairing.cues:
        log_cue(rec, result, name, root)


def log_cue(rec: rr.RecordingStream, result: Result, name: str, root: str = "") -> None:
    """One cue's values, one series per hand."""
    _log_hand_series(rec, result.detections, f"{root}cues/{name}", result.pairing.cues[name])


def _log_hand_series(rec: rr.RecordingStream, det: Detections, path: str, values: np.ndarray) -> None:
    """``values[frame, hand]`` as one line per hand (``path/<hand>``) in its person's colour, where finite."""
    for h, hand in enumerate(det.hands):
        v = values[:, h]
        frames = np.flatnonzero(np.isfinite(v))
        if not len(frames):
            continue
        rec.log(f"{path}/{hand.token}", rr.SeriesLines(colors=[person_colour(hand.person)], names=[hand.token]),
                static=True)
        rec.send_columns(f"{path}/{hand.token}", indexes=[rr.TimeColumn(TIMELINE, sequence=frames)],
                         columns=rr.Scalars.columns(scalars=v[frames]))


# --- sentences and trees ----------------------------------------------------

def tree_layout(tree) -> tuple[list[str], list[str], list[tuple[float, float]], list[tuple[str, str]]]:
    """Node ids, labels, positions and edges of a parse tree, laid out as a tree:
    leaves left to right 90 px apart, parents centred over their children, 80 px per level."""
    ids, labels, positions, edges = [], [], [], []
    next_leaf = [0]

    def visit(node, depth: int, path: str) -> float:
        if isinstance(node, str):
            x = next_leaf[0] * 90.0
            next_leaf[0] += 1
        else:
            xs = [visit(child, depth + 1, f"{path}.{i}") for i, child in enumerate(node)]
            x = sum(xs) / len(xs)
            for i, _ in enumerate(node):
                edges.append((path, f"{path}.{i}"))
        ids.append(path)
        labels.append(node if isinstance(node, str) else node.label())
        positions.append((x, depth * 80.0))
        return x

    visit(tree, 0, "n")
    return ids, labels, positions, edges


def log_sentences(rec: rr.RecordingStream, result: Result, root: str = "", wrong=()) -> None:
    for row in lane_rows(result.sentences, wrong):
        log_lane_row(rec, row, root)
    for n, s in enumerate(result.sentences, 1):
        log_sentence_details(rec, sentence_view(n, s, result.actions.actions), root)
    log_sentence_events(rec, result, root)


@dataclass(frozen=True)
class SentenceView:
    """What one sentence looks like in a recording; equal views log the same
    entities, so the tuning session sends a sentence only when its view is new."""

    n: int
    text: str
    start: int
    end: int
    person: int
    markdown: str
    tree: tuple | None = field(compare=False, default=None)  # (ids, labels, positions, edges)
    bracketed: str | None = None
    probs: bytes | None = None  # float32 action distribution


def sentence_view(n: int, s, actions: Sequence[str]) -> SentenceView:
    tree = tree_layout(s.parse.tree) if s.parse is not None else None
    probs = s.action_probs.astype(np.float32).tobytes() if s.action_probs is not None else None
    return SentenceView(n, " ".join(s.tokens), s.start, s.end, s.hands[0].person,
                        sentence_markdown(n, s, actions), tree,
                        s.parse.bracketed if s.parse is not None else None, probs)


@dataclass(frozen=True)
class LaneSpan:
    n: int
    text: str
    start: int
    end: int
    person: int
    wrong: bool = False    # not in the truth

    @property
    def label(self) -> str:
        return f"[{self.n}] {self.text}"

    @property
    def colour(self) -> tuple[int, int, int]:
        return sentence_colour(self.person, self.wrong)


@dataclass(frozen=True)
class LaneRow:
    """One row of the sentences timeline: sentences that never overlap, in order."""

    row: int
    spans: tuple[LaneSpan, ...]


def lane_rows(sentences, wrong=()) -> list[LaneRow]:
    """The sentences packed into as few timeline rows as keep them apart (first
    fit, by start): a long clip's hundreds of sentences read as a few rows, not
    hundreds of mostly empty ones, and a run sends a few entities, not one per
    sentence. ``wrong``: token lists the truth does not expect (``Verdict.extra``)."""
    wrong = {tuple(t) for t in wrong}
    ends: list[int] = []
    rows: list[list[LaneSpan]] = []
    for n, s in sorted(enumerate(sentences, 1), key=lambda ns: (ns[1].start, ns[0])):
        row = next((r for r, end in enumerate(ends) if end < s.start), len(ends))
        if row == len(ends):
            ends.append(-1)
            rows.append([])
        ends[row] = s.end
        rows[row].append(LaneSpan(n, " ".join(s.tokens), s.start, s.end, s.hands[0].person,
                                  tuple(s.tokens) in wrong))
    return [LaneRow(r, tuple(spans)) for r, spans in enumerate(rows, 1)]


def log_lane_row(rec: rr.RecordingStream, row: LaneRow, root: str = "") -> None:
    """A row's sentence spans on the sentences timeline (``sentences/lanes/<row>``)."""
    path = f"{root}sentences/lanes/{row.row}"
    labels = list(dict.fromkeys(span.label for span in row.spans))
    colours = {span.label: _rgba(span.colour) for span in row.spans}
    rec.log(path, rr.StateConfiguration(values=labels, labels=labels,
                                        colors=np.array([colours[x] for x in labels], dtype=np.uint32)),
            static=True)
    frames, states = [], []
    for i, span in enumerate(row.spans):
        frames.append(span.start)
        states.append(span.label)
        if i + 1 == len(row.spans) or row.spans[i + 1].start != span.end + 1:
            frames.append(span.end + 1)
            states.append("")
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, sequence=frames)],
                     columns=rr.StateChange.columns(state=states))


def log_sentence_details(rec: rr.RecordingStream, v: SentenceView, root: str = "") -> None:
    """Sentence ``v.n``'s parse tree, eq. (1) bars and summary."""
    if v.tree is not None:
        ids, labels, positions, edges = v.tree
        rec.log(f"{root}sentences/{v.n}/tree", rr.GraphNodes(ids, labels=labels, positions=positions),
                rr.GraphEdges(edges, graph_type="directed"), static=True)
    if v.probs is not None:
        rec.log(f"{root}sentences/{v.n}/actions", rr.BarChart(np.frombuffer(v.probs, dtype=np.float32)),
                static=True)
    rec.log(f"{root}sentences/{v.n}/summary", rr.TextDocument(v.markdown, media_type="text/markdown"),
            static=True)


NO_SENTENCES = "no sentences in this run"


def log_sentences_document(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """Every sentence's summary in one scrollable document (the live layout gives
    only the first few sentences tabs of their own)."""
    actions = result.actions.actions
    parts = [sentence_markdown(n, s, actions) for n, s in enumerate(result.sentences, 1)]
    rec.log(f"{root}sentences/all", rr.TextDocument("\n\n---\n\n".join(parts) or NO_SENTENCES,
                                                    media_type="text/markdown"), static=True)


def log_sentence_events(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """A log line at each sentence's start (one column for the whole run)."""
    starts = [s.start for s in result.sentences]
    events = [f"[{n}] {s.kind.value}: {' '.join(s.tokens)} (frames {s.start}-{s.end})"
              for n, s in enumerate(result.sentences, 1)]
    if events:
        rec.send_columns(f"{root}sentences/events", indexes=[rr.TimeColumn(TIMELINE, sequence=starts)],
                         columns=rr.TextLog.columns(text=events, level=["INFO"] * len(events)))


def sentence_markdown(n: int, s, actions: Sequence[str]) -> str:
    lines = [f"### [{n}] {markup.code(' '.join(s.tokens))}", "",
             f"{s.kind.value.replace('_', ' ')}, frames {s.start}–{s.end}", ""]
    if s.action_probs is not None:
        order = np.argsort(-s.action_probs, kind="stable")[:5]
        lines += ["| action | P |", "|---|---|"] + [f"| {markup.text(actions[i])} | {s.action_probs[i]:.3f} |" for i in order]
        lines.append("")
    if s.parse is not None:
        lines += [f"**tree** ({s.parse.grammar}, log p = {s.parse.log_prob:.3f})", "",
                  markup.code(s.parse.bracketed), "", "**commands**", ""]
        lines += [f"1. {markup.code(c)}" for c in s.parse.commands]
    else:
        lines.append(f"no parse: {markup.text(s.parse_error)}")
    return "\n".join(lines)


def log_explanations(rec: rr.RecordingStream, result: Result, truth: Verdict | None = None) -> None:
    """Why each sentence exists (``sentences/N/explain``) and why each missing one does not
    (``run/missing``): ``pipeline.explain`` as markdown text documents."""
    from pipeline.explain import explain, markdown, miss_markdown
    expl = explain(result, truth.missing if truth else (), truth.extra if truth else ())
    for s in expl.sentences:
        rec.log(f"sentences/{s.index}/explain", rr.TextDocument(markdown(s), media_type="text/markdown"),
                static=True)
    if expl.missing:
        rec.log("run/missing", rr.TextDocument("\n\n".join(miss_markdown(m) for m in expl.missing),
                                               media_type="text/markdown"), static=True)


def log_run(rec: rr.RecordingStream, result: Result, truth: Verdict | None, root: str = "") -> None:
    from pipeline import params as params_mod
    rows = ["| parameter | value | unit |", "|---|---|---|"]
    for f in params_mod.fields():
        rows.append(f"| {f.name} | {getattr(result.params, f.name)} | {f.metadata['unit']} |")
    det = result.detections
    head = f"**{markup.text(det.clip.name)}** — {det.num_frames} frames, {len(result.sentences)} sentences\n\n"
    rec.log(f"{root}run/params", rr.TextDocument(head + "\n".join(rows), media_type="text/markdown"), static=True)
    if truth is None:
        return
    verdict = "correct" if truth.correct else "**incorrect**"
    lines = [f"**{markup.text(truth.caption)}** — {verdict}", "", "expected:", ""]
    lines += [f"* {markup.code(' '.join(t))}" for t in truth.expected]
    lines += ["", "generated:", ""] + [f"* {markup.code(' '.join(s.tokens))}" for s in result.sentences]
    if truth.missing:
        lines += ["", "missing:", ""] + [f"* {markup.code(' '.join(t))}" for t in truth.missing]
    if truth.extra:
        lines += ["", "not in the truth:", ""] + [f"* {markup.code(' '.join(t))}" for t in truth.extra]
    rec.log(f"{root}run/verdict", rr.TextDocument("\n".join(lines), media_type="text/markdown"), static=True)


# --- layout and files -------------------------------------------------------

@dataclass(frozen=True)
class Roots:
    """Where one run's layers live in a live recording that holds many runs.

    ``layers`` maps a layer's name (``collabviz.layers``: ``links/hand_object``,
    ``ownership``, ``lanes/2``, ``sentence/3`` …) to the root it was logged
    under, which is an earlier run's when this run would have logged the same;
    ``run`` is this run's own root (its parameters, verdict, events and the
    all-sentences document). A one-run recording (``write_rrd``) has every
    layer at the top (``Roots()``)."""

    label: str = ""
    run: str = ""
    layers: Mapping[str, str] = field(default_factory=dict)

    def of(self, layer: str) -> str:
        return self.layers.get(layer, self.run)

    @property
    def live(self) -> bool:
        return bool(self.layers)


def blueprint(result: Result, truth: Verdict | None = None, roots: Roots | None = None,
              previous: tuple[Result, Roots] | None = None, sentence_tabs: int | None = None,
              sweep: bool = False) -> rrb.Blueprint:
    """The default layout. With ``roots`` (a live recording), the views point at
    that run's layers, at most ``sentence_tabs`` sentences get tree/command tabs
    (a blueprint costs ~0.5 ms and ~5 KB per view to send), and ``previous`` —
    the run before — gets a compact tab of its own, one click away. ``sweep``:
    the recording holds the panel's sweep (``bands.py``), which gets a view per
    parameter."""
    layout = _layout(result, truth, roots or Roots(), sentence_tabs, sweep)
    if previous is not None:
        before, before_roots = previous
        layout = rrb.Tabs(layout, _compact_layout(before, before_roots), active_tab=0)
    return rrb.Blueprint(layout, rrb.TimePanel(state="expanded", timeline=TIMELINE,  # plays at the clip's rate
                                               fps=result.detections.clip.fps), collapse_panels=False)


def _scene_view(roots: Roots) -> rrb.Spatial2DView:
    if not roots.live:
        return rrb.Spatial2DView(origin="scene", name="detections and pairs")
    links = [f"+ /{roots.of(f'links/{r}')}scene/links/{r}/**" for r in ("hand_object", "tool_object")]
    return rrb.Spatial2DView(origin="/", name="detections and pairs", contents=["+ /scene/**", *links])


def _lanes_view(result: Result, roots: Roots) -> rrb.StateTimelineView:
    if not roots.live:
        if not result.sentences:
            return rrb.TextDocumentView(origin=f"{roots.run}sentences/all", name="sentences")
        return rrb.StateTimelineView(origin=f"{roots.run}sentences/lanes", name="sentences")
    rows = len(lane_rows(result.sentences))
    if not rows:   # Rerun's empty timeline says "No state data. Drag a state entity…"
        return rrb.TextDocumentView(origin=f"{roots.run}sentences/all", name="sentences")
    lanes = [f"+ /{roots.of(f'lanes/{r}')}sentences/lanes/{r}" for r in range(1, rows + 1)]
    return rrb.StateTimelineView(origin="/", name="sentences", contents=lanes)


def _pairing_views(result: Result, roots: Roots) -> list:
    distance = dict(origin="distance") if not roots.live else \
        dict(origin="/", contents=[f"+ /{roots.of(f'distance/{b}')}distance/{b}/**" for b in DISTANCE_BRANCHES])
    return [rrb.StateTimelineView(origin=f"{roots.of('ownership')}ownership", name="who holds what"),
            rrb.TimeSeriesView(name="distance to nearest object (× diagonal)",
                               # zoomed on the thresholds: far-away hands would flatten them
                               axis_y=rrb.ScalarAxis(range=(0.0, _distance_axis_top(result.params))),
                               # a legend of 4-8 lines covers a third of a short plot; hover names each line
                               plot_legend=rrb.PlotLegend(visible=False),
                               **distance)]


def _layout(result: Result, truth: Verdict | None, roots: Roots, sentence_tabs: int | None, sweep: bool):
    shown = result.sentences[:sentence_tabs] if sentence_tabs is not None else result.sentences
    trees = []
    for i, s in enumerate(shown, 1):
        at = roots.of(f"sentence/{i}")
        trees.append(rrb.GraphView(origin=f"{at}sentences/{i}/tree", name=f"[{i}] tree"))
        if s.action_probs is not None:  # bars in ACTIONS order: Cut, Pour, Transfer, ...
            trees.append(rrb.BarChartView(origin=f"{at}sentences/{i}/actions", name=f"[{i}] P(action)"))
    # the explanations are in one-run recordings (write_rrd); a live run's are in the window
    why = [] if roots.live else \
        [rrb.TextDocumentView(origin=f"sentences/{i}/explain", name=f"[{i}] why") for i in range(1, len(shown) + 1)] + \
        ([rrb.TextDocumentView(origin="run/missing", name="missing")] if truth and truth.missing else [])
    texts = ([rrb.TextDocumentView(origin=f"{roots.run}run/verdict", name="verdict")] if truth else []) + why + \
        ([rrb.TextDocumentView(origin=f"{roots.run}sentences/all", name="all sentences")] if roots.live else []) + \
        [rrb.TextDocumentView(origin=f"{roots.of(f'sentence/{i}')}sentences/{i}/summary", name=f"[{i}] commands")
         for i in range(1, len(shown) + 1)] + \
        [rrb.TextDocumentView(origin=f"{roots.run}run/params", name="parameters")]
    if sweep:
        from .bands import sweep_views
        texts += sweep_views()
    right = [_lanes_view(result, roots)]
    if trees:
        right.append(rrb.Tabs(*trees, name="trees"))
    right.append(rrb.Tabs(*texts, name="results"))
    return rrb.Horizontal(
        rrb.Vertical(_scene_view(roots), *_pairing_views(result, roots), row_shares=[3, 1.3, 1.3]),
        rrb.Vertical(*right, row_shares=[1, 2.2, 1.6][: len(right)]),
        column_shares=[3, 2], **({"name": roots.label} if roots.label else {}))


def _compact_layout(result: Result, roots: Roots):
    """A run to compare against: the scene, its lanes and timelines, its parameters."""
    return rrb.Horizontal(
        rrb.Vertical(_scene_view(roots), *_pairing_views(result, roots), row_shares=[3, 1.3, 1.3]),
        rrb.Vertical(_lanes_view(result, roots),
                     rrb.TextDocumentView(origin=f"{roots.run}run/params", name="parameters"),
                     row_shares=[1, 1]),
        column_shares=[3, 2], name=roots.label or "previous run")


def blueprint_sender(rec: rr.RecordingStream) -> BlueprintSender:
    """The one blueprint stream of a live recording (``compat.rerun.BlueprintSender``: flat
    in threads and memory however many layouts a tuning session sends)."""
    return BlueprintSender(rec, APP_ID)


def _distance_axis_top(params) -> float:
    return max(0.05, 4 * max(params.hand_object_threshold, params.tool_object_threshold))


def rrd_bytes(result: Result, video: Path | None = None, truth: Verdict | None = None) -> bytes:
    """The recording as ``.rrd`` bytes, encoded in memory.

    Python, not Rerun's file sink, then writes them: that sink reports a full
    disk only as "File-writer thread shut down prematurely" on stderr and then
    stalls for seconds, where a Python write is an OSError naming the file."""
    rec = new_recording(result.detections.clip.name)
    stream = rec.binary_stream()
    # active as well as default: in the stream the recording comes first, and a viewer that
    # has already laid it out by its own heuristics does not switch to a later default
    from .bands import known_bands
    rec.send_blueprint(blueprint(result, truth, sweep=known_bands(result) is not None),
                       make_active=True, make_default=True)
    log_result(rec, result, video, truth)
    data = stream.read(flush=True)
    rec.disconnect()
    return data or b""


def write_rrd(result: Result, path: Path, video: Path | None = None, truth: Verdict | None = None) -> Path:
    """Write the recording headless, atomically (temporary file, then rename)."""
    path = Path(path)
    data = rrd_bytes(result, video, truth)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


# --- the window's focus ----------------------------------------------------

FOCUS_COLOUR = (255, 200, 0)


def log_focus(rec: rr.RecordingStream, result: Result, n: int) -> None:
    """Highlight sentence ``n``'s hands and objects (``scene/focus``) over its frames.

    Sent into the live recording when the window chooses a sentence: one row per
    frame of the clip (empty outside the sentence), so the newest focus replaces
    the previous one at every frame."""
    det, s = result.detections, result.sentences[n - 1]
    F = det.num_frames
    hands = [det.hands.index(h) for h in s.hands]
    objects = [det.tracks.index(t) for t in (s.tool, s.target) if t is not None]
    span = np.zeros(F, dtype=bool)
    span[s.start:s.end + 1] = True
    boxes = np.concatenate([det.hand_box[:, hands], det.object_box[:, objects]], axis=1)
    present = np.concatenate([det.hand_present[:, hands], det.object_present[:, objects]], axis=1) & span[:, None]
    names = [f"[{n}] {det.hands[h].token}" for h in hands] + \
        [f"[{n}] {det.labels[int(result.pairing.belief[o].argmax())]}_{det.tracks[o]}" for o in objects]
    labels = np.tile(np.array(names, dtype=object), (F, 1))
    colours = np.tile(np.array(FOCUS_COLOUR, dtype=np.uint8), (len(names), 1))
    rec.send_columns("scene/focus", indexes=frame_index(F), columns=_boxes_columns(boxes, present, labels, colours))
    # outlined only: its labels (for hover) would sit on the placed ones
    rec.log("scene/focus", rr.Boxes2D.from_fields(radii=3.0, draw_order=30.0, show_labels=False), static=True)
