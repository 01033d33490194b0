"""The papers' system as a library: detections → pairs → sentences → trees → commands.

Zhang et al., "Learning Collaborative Action Plans from YouTube Videos"
(Alg. 1, Alg. 2, eq. 1, Fig. 3) and Yang et al. 2015 (Table 3 grammar).
This package never imports a viewer; ``collabviz`` does the showing.
"""

from .actions import ActionModel, ActionTableError
from .detections import Clip, Detections, DetectionsError, load_detections, parse_detections
from .grammar import ParseError
from .params import Params, ParamsError
from .result import Result
from .run import run
from .types import ACTIONS, GRASP_TYPES, Hand, SentenceKind, Side

__all__ = [
    "ACTIONS", "GRASP_TYPES", "ActionModel", "ActionTableError", "Clip", "Detections",
    "DetectionsError", "Hand", "ParseError", "Params", "ParamsError", "Result", "SentenceKind",
    "Side", "load_detections", "parse_detections", "run",
]
