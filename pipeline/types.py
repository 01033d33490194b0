"""The hand–object vocabulary shared by every stage.

Hands are identified by (person, side) and written as tokens such as
``LH_P1`` (left hand of person index 0); the token is what the grammar and
the commands speak, so it is defined once here.
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass

#: The ten actions of both papers, in the papers' order.
ACTIONS: tuple[str, ...] = (
    "Cut", "Pour", "Transfer", "Spread", "Grip", "Stir", "Sprinkle", "Chop", "Peel", "Mix",
)

#: Yang et al.'s six grasp types (Table 1 and Table 4 abbreviations).
GRASP_TYPES: tuple[str, ...] = ("PoS", "PoL", "PoP", "PrS", "PrL", "Rest")

#: A hand-object detector's contact state per hand (100DOH, Shan et al. 2020; the letters
#: EPIC-KITCHENS publishes): no contact, self, other person, portable object, stationary
#: (fixed) object. ``Detections.hand_contact`` holds an index into it.
CONTACT_STATES: tuple[str, ...] = ("N", "S", "O", "P", "F")

#: How a detected hand got its person and side (``hands[].assigned``, decided by
#: ``pipeline.perception.owners``); ``Detections.hand_assigned`` holds an index into it.
HAND_OWNER_RULE_TEXT: dict[str, str] = {
    "wrist-inside": "its box contains the pose's wrist",
    "wrist-nearest": "the pose's nearest wrist within reach",
    "wrist-box": "the box the pose extrapolates from its wrist (no detected hand took it)",
    "tracks": "grouped by track and handedness (no pose wrist for it)",
    "persons": "grouped by track and handedness into the --persons count"}
HAND_OWNER_RULES: tuple[str, ...] = tuple(HAND_OWNER_RULE_TEXT)

#: A hand's keypoints (``hands[].keypoints``): MediaPipe's 21 landmarks, as (x, y) pixels.
HAND_KEYPOINTS = 21

#: How a hand is spelled (``Hand.token``): side letter, ``H_P``, person number from 1.
#: The one definition: tokens are parsed with it, and texts searched for hands.
HAND_TOKEN = re.compile(r"(?P<side>[LR])H_P(?P<person>\d+)")
#: ``HAND_TOKEN`` as a word inside a longer text (a sentence, a command list).
HAND_IN_TEXT = re.compile(rf"\b{HAND_TOKEN.pattern}\b")

#: No object slot: a ``[frame, hand]`` table's entry where a hand holds (or a tool reaches) nothing.
NONE = -1

#: Collaboration terminals of the collaborative grammar (Fig. 3, rule 5).
COLLABORATIONS: tuple[str, ...] = ("Holding", "Handover")


class Side(enum.Enum):
    LEFT = "left"
    RIGHT = "right"

    @property
    def letter(self) -> str:
        return "L" if self is Side.LEFT else "R"


class SentenceKind(enum.Enum):
    """The four visual-sentence forms of Alg. 2 (paper items 1–4)."""

    HOLDING = "holding"
    HANDOVER = "handover"
    TWO_HANDS = "two_hands"
    ONE_HAND = "one_hand"


@dataclass(frozen=True)
class Hand:
    """A hand as an identity; ``sort_key`` orders person, then left before right."""

    person: int
    side: Side

    @property
    def token(self) -> str:
        return f"{self.side.letter}H_P{self.person + 1}"

    @classmethod
    def from_token(cls, token: str) -> "Hand":
        """Parse ``LH_P1``-style tokens; raises ValueError on anything else."""
        m = HAND_TOKEN.fullmatch(token) if isinstance(token, str) else None
        if m is None:
            raise ValueError(f"not a hand token: {token!r} (expected e.g. LH_P1)")
        person = int(m["person"]) - 1
        if person < 0:
            raise ValueError(f"person numbers start at 1: {token!r}")
        return cls(person, Side.LEFT if m["side"] == "L" else Side.RIGHT)

    def sort_key(self) -> tuple[int, int]:
        return (self.person, 0 if self.side is Side.LEFT else 1)


def is_hand_token(token: str) -> bool:
    try:
        Hand.from_token(token)
    except ValueError:
        return False
    return True


#: How strongly a label acts as a tool rather than as the thing acted on.
#: Used only to decide which of two mutually touching objects is the tool
#: (docs/pipeline.md, "Which object is the tool"): utensils 2, things that are
#: poured or sprinkled from 1, everything else 0.
TOOL_STRENGTH: dict[str, float] = {
    **dict.fromkeys(
        ["knife", "spoon", "spatula", "whisk", "tongs", "brush", "spreader", "fork",
         "ladle", "peeler", "grater", "scissors", "chopsticks", "masher", "blender",
         "mixer", "rolling pin", "scoop", "cleaver"], 2.0),
    **dict.fromkeys(
        ["oil", "pepper", "salt", "sugar", "flour", "milk", "bottle", "pitcher",
         "jug", "cup", "mustard", "sauce", "vinegar", "honey", "wine glass",
         "jelly", "butter", "peanutbutter", "creamcheese", "yogurt"], 1.0),
}
