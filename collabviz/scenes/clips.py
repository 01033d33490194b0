"""The twelve test clips of Zhang et al. Fig. 4 (a)–(l), as scene scripts.

Person 1 (``P1``) is the woman (the man in (j)) on the left, person 2 the girl
(the boy) on the right; both face the camera, so a person's right hand is on
the image's left. Coordinates are pixels of a 640×360 frame; the table top is
at y = 228. Each scene says what happens, per its caption, and what a careful
annotator would write as its visual sentences.
"""

from __future__ import annotations

from .model import (Expected, HandTrack, Person, Scene, Thing, follow, path, still, switch,
                    wobble)

WOMAN = Person(0, "woman", 170, 1.0, (190, 80, 90))
GIRL = Person(1, "girl", 470, 0.85, (80, 150, 90))
MAN = Person(0, "man", 170, 1.1, (70, 90, 170))
BOY = Person(1, "boy", 470, 0.8, (200, 150, 60))

# Idle hands hang beside the body, clear of the table.
IDLE = {(0, "right"): (125, 212), (0, "left"): (215, 212),
        (1, "right"): (447, 222), (1, "left"): (493, 222)}

GREY, WOOD, STEEL = (150, 150, 160), (196, 160, 110), (205, 205, 215)
RED, WHITE, BLUE = (190, 60, 55), (238, 238, 232), (90, 130, 200)
YELLOW, GREEN, ORANGE = (225, 190, 40), (110, 175, 80), (225, 130, 50)

CUT = ("Cut", "Chop")
TWO_PERSONS_INDEPENDENT = "Two persons acting independently"
TWO_COLLABORATING = "Two persons collaborating"
ONE_ACTS_ONE_COLLABORATES = "One person doing an action while another person is collaborating"
ONE_PERSON = "Only one person doing an action"
TOGETHER = "Two persons doing an action together, while one person is collaborating"


def idle(person: int, side: str) -> HandTrack:
    return HandTrack(person, side, still(*IDLE[(person, side)]))


def pot(track, x, y):
    return Thing(track, "pot", (96, 58), still(x, y), GREY, "pot")


def utensil(track, label, at, colour=WOOD, size=(10, 60)):
    return Thing(track, label, size, at, colour, "utensil")


def stirring(x, y, period=22, amplitude=13, phase=0.0):
    """The hand at a spoon's top while its bowl end circles in a pot."""
    return wobble(still(x, y), amplitude, 3, period, phase)


def scene_a() -> Scene:
    hand_w = stirring(100, 246)
    knife_hand = wobble(still(408, 246), 0, 5, 18)
    return Scene(
        "a", "stir-and-cut", "The woman is stirring the pot while the girl is cutting the meat.",
        TWO_PERSONS_INDEPENDENT, [WOMAN, GIRL],
        [HandTrack(0, "right", hand_w), idle(0, "left"),
         HandTrack(1, "right", knife_hand), HandTrack(1, "left", still(448, 298))],
        [pot(1, 95, 295), utensil(2, "spoon", follow(hand_w, 0, 28)),
         Thing(3, "meat", (46, 26), still(420, 300), RED, "ellipse"),
         utensil(4, "knife", follow(knife_hand, 0, 27), STEEL, (8, 56))],
        [Expected(("RH_P1", "spoon", "Stir", "pot"), ("Stir",)),
         Expected(("RH_P2", "knife", "Cut", "LH_P2", "meat"), CUT)])


def _handover(label, size, colour, shape, track=5):
    """The girl's right hand brings an object to the middle, the woman's left
    hand takes it, the girl lets go, the woman draws it to her side."""
    obj = path((0, 420, 268), (25, 420, 268), (40, 320, 262), (64, 320, 262), (88, 240, 272))
    girl = switch((0, follow(obj, size[0] / 2 - 8, 0)),
                  (64, path((64, 320 + size[0] / 2 - 8, 262), (76, *IDLE[(1, "right")]))))
    woman = switch((0, path((0, *IDLE[(0, "left")]), (30, *IDLE[(0, "left")]),
                            (40, 320 - size[0] / 2 + 8, 262))),
                   (40, follow(obj, -size[0] / 2 + 8, 0)))
    return Thing(track, label, size, obj, colour, shape), girl, woman


def scene_b() -> Scene:
    plate, girl, woman = _handover("plate", (84, 18), WHITE, "ellipse")
    return Scene(
        "b", "handover-plate", "The girl is handing over the plate to the woman.",
        TWO_COLLABORATING, [WOMAN, GIRL],
        [idle(0, "right"), HandTrack(0, "left", woman), HandTrack(1, "right", girl), idle(1, "left")],
        [plate], [Expected(("RH_P2", "plate", "Handover", "LH_P1", "plate"))])


def scene_c() -> Scene:
    spoon_hand = stirring(330, 244)
    return Scene(
        "c", "hold-pot-for-stir", "The woman is holding the pot for the girl to stir.",
        ONE_ACTS_ONE_COLLABORATES, [WOMAN, GIRL],
        [idle(0, "right"), HandTrack(0, "left", still(268, 286)),
         HandTrack(1, "right", spoon_hand), idle(1, "left")],
        [pot(1, 320, 292), utensil(2, "spoon", follow(spoon_hand, 0, 28))],
        [Expected(("LH_P1", "pot", "Holding", "RH_P2", "spoon", "Stir", "pot"), ("Stir",))])


def scene_d() -> Scene:
    hand = path((0, 150, 238), (100, 150, 238))
    tilt = lambda f: min(110.0, 110.0 * f / 20) if f < 85 else max(0.0, 110.0 * (100 - f) / 15)  # noqa: E731
    return Scene(
        "d", "pour-oil", "The woman is pouring oil to the pot.", ONE_PERSON, [WOMAN, GIRL],
        [HandTrack(0, "right", hand), idle(0, "left"), idle(1, "right"), idle(1, "left")],
        [pot(1, 110, 296), Thing(2, "oil", (22, 60), follow(hand, -26, 12), YELLOW, "bottle", tilt)],
        [Expected(("RH_P1", "oil", "Pour", "pot"), ("Pour",))])


def scene_e() -> Scene:
    woman_spoon = wobble(still(300, 236), 6, 4, 26)
    girl_spoon = wobble(still(336, 236), 6, 4, 24, 0.5)
    return Scene(
        "e", "hold-plate-both-transfer",
        "The woman is holding the plate, while herself and the girl are transferring food.",
        TOGETHER, [WOMAN, GIRL],
        [HandTrack(0, "right", still(268, 286)), HandTrack(0, "left", woman_spoon),
         HandTrack(1, "right", girl_spoon), idle(1, "left")],
        [Thing(5, "plate", (84, 18), still(310, 285), WHITE, "ellipse"),
         utensil(2, "spoon", follow(woman_spoon, 0, 27)),
         utensil(3, "spoon", follow(girl_spoon, 0, 27), STEEL)],
        [Expected(("RH_P1", "plate", "Holding", "RH_P2", "spoon", "Transfer", "plate"), ("Transfer",)),
         Expected(("LH_P1", "spoon", "Transfer", "RH_P1", "plate"), ("Transfer",))])


def scene_f() -> Scene:
    spoon_hand = wobble(still(335, 236), 7, 4, 26)
    return Scene(
        "f", "hold-plate-for-transfer", "The girl is holding the plate for the woman to transfer food.",
        ONE_ACTS_ONE_COLLABORATES, [WOMAN, GIRL],
        [idle(0, "right"), HandTrack(0, "left", spoon_hand),
         HandTrack(1, "right", still(392, 286)), idle(1, "left")],
        [Thing(5, "plate", (84, 18), still(350, 285), WHITE, "ellipse"),
         utensil(2, "spoon", follow(spoon_hand, 0, 27))],
        [Expected(("RH_P2", "plate", "Holding", "LH_P1", "spoon", "Transfer", "plate"), ("Transfer",))])


def scene_g() -> Scene:
    spoon_hand = stirring(298, 246, amplitude=9)
    return Scene(
        "g", "stir-and-mix-in", "The woman is stirring the pot while the girl is mixing the food to the pot.",
        TWO_PERSONS_INDEPENDENT, [WOMAN, GIRL],
        [idle(0, "right"), HandTrack(0, "left", spoon_hand),
         HandTrack(1, "right", still(394, 246)), idle(1, "left")],
        [pot(1, 320, 295), utensil(2, "spoon", follow(spoon_hand, 0, 28)),
         Thing(6, "bowl", (62, 34), still(362, 250), BLUE, "bowl", lambda f: -60.0)],
        [Expected(("LH_P1", "spoon", "Stir", "pot"), ("Stir",)),
         # adding food from a bowl into a pot reads as mixing, pouring or transferring it
         Expected(("RH_P2", "bowl", "Mix", "pot"), ("Mix", "Pour", "Transfer"))])


def scene_h() -> Scene:
    spoon_hand = stirring(225, 246)
    return Scene(
        "h", "stir", "The woman is stirring the pot.", ONE_PERSON, [WOMAN, GIRL],
        [idle(0, "right"), HandTrack(0, "left", spoon_hand), idle(1, "right"), idle(1, "left")],
        [pot(1, 230, 295), utensil(2, "spoon", follow(spoon_hand, 0, 28))],
        [Expected(("LH_P1", "spoon", "Stir", "pot"), ("Stir",))])


def scene_i() -> Scene:
    spoon_hand = stirring(100, 246)
    bowl, girl, woman = _handover("bowl", (62, 34), BLUE, "bowl", track=6)
    return Scene(
        "i", "handover-bowl-while-stirring",
        "The girl is handing over a bowl to the woman who is stirring the pot.",
        ONE_ACTS_ONE_COLLABORATES, [WOMAN, GIRL],
        [HandTrack(0, "right", spoon_hand), HandTrack(0, "left", woman),
         HandTrack(1, "right", girl), idle(1, "left")],
        [pot(1, 95, 295), utensil(2, "spoon", follow(spoon_hand, 0, 28)), bowl],
        [Expected(("RH_P1", "spoon", "Stir", "pot"), ("Stir",)),
         Expected(("RH_P2", "bowl", "Handover", "LH_P1", "bowl"))])


def scene_j() -> Scene:
    man_knife = wobble(still(132, 246), 0, 5, 16)
    boy_knife = wobble(still(432, 252), 0, 5, 19)
    return Scene(
        "j", "both-cut-cabbage", "The man and the boy are cutting cabbage.",
        TWO_PERSONS_INDEPENDENT, [MAN, BOY],
        [HandTrack(0, "right", man_knife), HandTrack(0, "left", still(178, 300)),
         HandTrack(1, "right", boy_knife), HandTrack(1, "left", still(478, 305))],
        [Thing(1, "cabbage", (50, 44), still(150, 300), GREEN, "ellipse"),
         utensil(2, "knife", follow(man_knife, 0, 27), STEEL, (8, 56)),
         Thing(3, "cabbage", (50, 44), still(450, 305), GREEN, "ellipse"),
         utensil(4, "knife", follow(boy_knife, 0, 27), STEEL, (8, 56))],
        [Expected(("RH_P1", "knife", "Cut", "LH_P1", "cabbage"), CUT),
         Expected(("RH_P2", "knife", "Cut", "LH_P2", "cabbage"), CUT)])


def scene_k() -> Scene:
    spoon_hand = wobble(still(262, 236), 18, 2, 30)
    return Scene(
        "k", "spread-meat-on-lasagne", "Failure case: the woman is spreading meat on the lasagne.",
        "Failure (corpus action)", [WOMAN, GIRL],
        [idle(0, "right"), HandTrack(0, "left", spoon_hand), idle(1, "right"), idle(1, "left")],
        [Thing(7, "lasagne", (130, 40), still(260, 300), ORANGE, "rect"),
         Thing(8, "meat", (52, 18), still(260, 283), RED, "ellipse"),
         utensil(2, "spoon", follow(spoon_hand, 0, 28))],
        [Expected(("LH_P1", "spoon", "Spread", "meat"), ("Spread",))],
        failure="the action the corpus predicts for a spoon on meat is not the one she performs (spreading)")


def scene_l() -> Scene:
    spoon_hand = stirring(115, 246)
    resting = path((0, *IDLE[(0, "left")]), (10, 206, 268), (92, 206, 268), (100, *IDLE[(0, "left")]))
    return Scene(
        "l", "not-touching-the-bowl", "Failure case: The woman is not touching the bowl.",
        "Failure (apparent contact)", [WOMAN, GIRL],
        [HandTrack(0, "right", spoon_hand), HandTrack(0, "left", resting, behind=True),
         idle(1, "right"), idle(1, "left")],
        [pot(1, 110, 295), utensil(2, "spoon", follow(spoon_hand, 0, 28)),
         Thing(6, "bowl", (62, 34), still(192, 292), BLUE, "bowl")],
        [Expected(("RH_P1", "spoon", "Stir", "pot"), ("Stir",))],
        failure="her left hand rests on the counter behind the bowl: in the image the boxes "
                "overlap, so the bowl is paired with a hand that never touches it")


SCENES = {s.key: s for s in (scene_a(), scene_b(), scene_c(), scene_d(), scene_e(), scene_f(),
                             scene_g(), scene_h(), scene_i(), scene_j(), scene_k(), scene_l())}

#: The object vocabulary of every clip (the detector's classes).
LABELS = ("pot", "pan", "bowl", "plate", "cup", "spoon", "fork", "knife", "spatula", "meat",
          "cabbage", "lettuce", "oil", "bottle", "lasagne", "bread", "food", "tomato")
