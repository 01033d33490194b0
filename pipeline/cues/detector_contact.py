"""Detector contact: what a hand-object detector said about the hand.

Some detectors judge contact themselves: 100DOH (Shan et al., CVPR 2020),
whose EPIC-KITCHENS-100 detections ``collabviz import epic-hoa`` reads, gives
every hand a state — N no contact, S self, O other person, P portable object,
F stationary (fixed) object — kept on the hand as ``contact``
(``Detections.hand_contact``). Box geometry cannot tell a hand touching a pot
from one passing in front of it; a detector that saw the pixels can.

The value is the hand's state at the frame (an index into
``types.CONTACT_STATES``; NaN where the detector gave none). ``detector_contact``
says which states admit a hand–object link: ``object`` — any contact but with
nothing or the hand's own body (O, P, F admit; N, S refuse); ``portable`` —
only a portable object (P), for clips where hands on the counter or on each
other are not what is looked for. A hand with no state (a v1 file without the
field, a frame the detector skipped) admits: no evidence, as with the other
cues' NaN. ``off`` (the default, and in the ``paper`` and ``contact``
presets) ignores the states.
"""

from __future__ import annotations

import math

import numpy as np

from ..types import CONTACT_STATES
from .base import Cells, Cue, Knob

#: ``detector_contact`` → the states that admit a link
ADMITTING = {"object": ("O", "P", "F"), "portable": ("P",)}
_CODES = {choice: np.array([CONTACT_STATES.index(s) for s in states], dtype=float)
          for choice, states in ADMITTING.items()}


def measure(cells: Cells, params):
    contact = cells.pairs.anchor_contact
    if contact is None:
        return np.full(len(cells), np.nan)
    return contact[cells.f, cells.a]


def measure_at(a, b, f, params, diagonal, fps):
    state = a.contact[f]
    return math.nan if state is None else float(state)


def admits(value, params):
    """NaN (no state) or one of the states the setting names; floats or arrays alike."""
    value = np.asarray(value, dtype=float)
    return np.isnan(value) | np.isin(value, _CODES[params.detector_contact])


CUES = (Cue(
    "detector_contact", 1, "the hand's contact state from its detector (100DOH: N, S, O, P, F; NaN: none)",
    measure, measure_at, admits,
    active=lambda params: params.detector_contact != "off",
    states=CONTACT_STATES,
    params={"detector_contact": Knob(
        str, "off", choices=("off", *ADMITTING), first_read_by="pairing",
        help="round 1: trust a hand-object detector's contact state (hands[].contact, e.g. "
             "collabviz import epic-hoa): object — in contact with an object or person (O, P, F) "
             "admits, no contact or self (N, S) refuses; portable — only a portable object (P) "
             "admits; a hand without a state admits; off: ignored")}),)
