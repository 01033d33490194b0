"""Colours shared by every view and the window's list."""

from __future__ import annotations

from typing import Sequence

# Red means "not in the truth" everywhere (the window's list, the sentence bars): no person is red.
PERSON_COLOURS = ((70, 130, 230), (60, 180, 90), (240, 170, 40), (170, 90, 210), (40, 190, 200), (230, 120, 180))
WRONG_COLOUR = (179, 38, 30)   # #b3261e, the window's red
OBJECT_COLOUR = (250, 250, 250)
DROPPED = (150, 150, 150, 110)
FOCUS_COLOUR = (255, 200, 0)


def person_colour(person: int) -> tuple[int, int, int]:
    return PERSON_COLOURS[person % len(PERSON_COLOURS)]


def sentence_colour(person: int, wrong: bool) -> tuple[int, int, int]:
    """A sentence's colour, in the viewer's bars and the window's list alike: red when
    the truth does not expect it, else its (first) hand's person's."""
    return WRONG_COLOUR if wrong else person_colour(person)


def rgba(rgb: Sequence[int]) -> int:
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 0xFF
