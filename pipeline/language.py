"""P(Action | Object1, Object2) from a text corpus (Yang et al. 2015; Zhang et al. eq. 1).

Each sentence is reduced to the words of the object vocabulary O and the
verb set V (docs/actions.md):

1. lower-case words; multi-word names first (``frying pan`` → pan,
   ``peanut butter`` → peanutbutter, ``food processor`` → blender, ...);
2. inflections folded to their lemma (lemminflect, offline);
3. verbs through a small synonym set per action (slice → Cut, dice → Chop);
   generic verbs (put, place, hold, grab, take) are deliberately absent: they
   would swamp Transfer and Grip. A word that is both an object and a verb
   synonym (whisk, brush, peel) counts as the verb at the start of a clause
   (sentence start, after ``and``/``then``/``to``/``,``) and as the object
   elsewhere.

Trigrams: for every verb, every ordered pair of distinct object mentions
within ``WINDOW`` reduced tokens on either side. Text does not mark which
noun is the instrument ("cut the tomato with a knife", "use a knife to cut
the tomato"), so both orders are counted and the pipeline's tool rule
decides direction. Scores: Dunning's log-likelihood ratio G² of each
(pair, action) cell against all other pairs and actions, positive
associations only, normalised over actions. Pairs never seen (or seen only
with negative associations, or fewer than ``MIN_PAIR_COUNT`` times) back
off to verb–object bigrams: the mean of
each object's own normalised-LLR action distribution.
"""

from __future__ import annotations

import gzip
import io
import re
import time
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import numpy as np

from .types import ACTIONS

WINDOW = 4
MIN_PAIR_COUNT = 2  # a pair seen once is one sentence's word choice, not evidence

#: Yang et al. Table 2 (48 objects; brocolli → broccoli, doughnut → donut as COCO spells it).
YANG_OBJECTS = (
    "apple", "blender", "bowl", "bread", "broccoli", "brush", "butter", "carrot", "chicken",
    "chocolate", "corn", "creamcheese", "croutons", "cucumber", "cup", "donut", "egg", "fish",
    "flour", "fork", "hen", "jelly", "knife", "lemon", "lettuce", "meat", "milk", "mustard", "oil",
    "onion", "pan", "peanutbutter", "pepper", "pitcher", "plate", "pot", "salmon", "salt",
    "spatula", "spoon", "spreader", "steak", "sugar", "tomato", "tongs", "turkey", "whisk", "yogurt")
#: Zhang et al.'s clips add these.
ZHANG_OBJECTS = ("lasagne", "cabbage", "food", "tofu", "sauce", "cheese", "noodle", "rice")
#: COCO kitchen classes the bundled detectors emit.
COCO_OBJECTS = ("bottle", "wine glass", "banana", "sandwich", "orange", "pizza", "donut", "cake")

OBJECTS: tuple[str, ...] = tuple(dict.fromkeys(YANG_OBJECTS + ZHANG_OBJECTS + COCO_OBJECTS))

#: Surface phrases (already lower-case, single spaces) → object.
PHRASES: dict[str, str | None] = {
    "peanut butter": "peanutbutter", "cream cheese": "creamcheese", "frying pan": "pan",
    "fry pan": "pan", "skillet": "pan", "wok": "pan", "saucepan": "pot", "sauce pan": "pot",
    "stockpot": "pot", "stock pot": "pot", "dutch oven": "pot", "casserole": "pot",
    "food processor": "blender", "mixing bowl": "bowl", "wooden spoon": "spoon",
    "olive oil": "oil", "vegetable oil": "oil", "canola oil": "oil", "sesame oil": "oil",
    "black pepper": "pepper", "white pepper": "pepper", "wine glass": "wine glass",
    "lasagna": "lasagne", "doughnut": "donut", "brocolli": "broccoli", "noodles": "noodle",
    "chicken breast": "chicken", "ground beef": "meat", "beef": "meat", "pork": "meat",
    "bell pepper": None, "red pepper": None, "green pepper": None,
    "chili pepper": None, "peppercorn": "pepper", "pepper flakes": None, "hot dog": None,
    "pitcher": "pitcher", "jug": "pitcher", "ladle": "spoon", "cleaver": "knife",
}

#: Action → verb lemmas that express it in recipes.
VERB_SYNONYMS: dict[str, tuple[str, ...]] = {
    "Cut": ("cut", "slice", "carve", "halve", "trim"),
    "Pour": ("pour", "drizzle", "drain"),
    "Transfer": ("transfer", "scoop", "ladle", "spoon"),
    "Spread": ("spread", "smear", "brush", "coat", "butter"),
    "Grip": ("grip", "grasp", "clamp"),
    "Stir": ("stir", "whisk", "beat"),
    "Sprinkle": ("sprinkle", "season", "dust", "scatter", "salt"),
    "Chop": ("chop", "dice", "mince"),
    "Peel": ("peel", "pare"),
    "Mix": ("mix", "combine", "blend", "toss", "fold"),
}
CLAUSE_STARTS = frozenset({"and", "then", "to", "or", ",", "<s>", "please", "now", "gently",
                           "just", "first", "next", "finally", "also"})


@dataclass
class Vocabulary:
    """Word → (kind, lemma) lookups, inflections included."""

    objects: tuple[str, ...] = OBJECTS
    phrases: dict[str, str | None] = field(default_factory=lambda: dict(PHRASES))
    verbs: dict[str, tuple[str, ...]] = field(default_factory=lambda: dict(VERB_SYNONYMS))

    def __post_init__(self):
        try:
            import lemminflect  # noqa: F401
        except ImportError:  # pragma: no cover - the build command checks first
            raise RuntimeError("building the action table needs lemminflect "
                               "(pip install 'collabviz[corpus]')") from None
        self.object_forms: dict[str, str] = {}
        self.verb_forms: dict[str, str] = {}
        for obj in self.objects:
            if " " not in obj:
                for form in _noun_forms(obj):
                    self.object_forms.setdefault(form, obj)
        for action, lemmas in self.verbs.items():
            for lemma in lemmas:
                for form in _verb_forms(lemma):
                    self.verb_forms.setdefault(form, action)
        # single-word phrase entries (skillet → pan) and their plurals
        for phrase, obj in self.phrases.items():
            if " " not in phrase:
                for form in _noun_forms(phrase):
                    if obj is None:
                        self.object_forms.pop(form, None)
                    else:
                        self.object_forms[form] = obj
        multi = sorted((p for p in self.phrases if " " in p), key=len, reverse=True)
        plural = ("", "s", "es")
        pattern = "|".join(re.escape(p) + "(?:s|es)?" for p in multi)
        self._phrase_re = re.compile(r"\b(" + pattern + r")\b") if multi else None
        self._phrase_lookup = {p + end: self.phrases[p] for p in multi for end in plural}

    def reduce(self, sentence: str) -> list[tuple[str, str]]:
        """The sentence as a list of ("O", object) / ("V", action) tokens."""
        text = sentence.lower()
        if self._phrase_re is not None:
            text = self._phrase_re.sub(lambda m: _phrase_token(self._phrase_lookup[m.group(1)]), text)
        out: list[tuple[str, str]] = []
        prev = "<s>"
        for word in _WORD.findall(text):
            if word.startswith("\x00"):
                obj = word[1:].replace("_", " ")
                if obj:
                    out.append(("O", obj))
                prev = word
                continue
            obj = self.object_forms.get(word)
            act = self.verb_forms.get(word)
            if obj is not None and act is not None:
                out.append(("V", act) if prev in CLAUSE_STARTS else ("O", obj))
            elif act is not None:
                out.append(("V", act))
            elif obj is not None:
                out.append(("O", obj))
            prev = word
        return out


_WORD = re.compile(r"\x00[a-z_]*|[a-z]+|,")


def _phrase_token(obj: str | None) -> str:
    return " \x00" + ("" if obj is None else obj.replace(" ", "_")) + " "


def _noun_forms(lemma: str) -> set[str]:
    from lemminflect import getInflection
    return {lemma, *getInflection(lemma, tag="NNS")}


def _verb_forms(lemma: str) -> set[str]:
    from lemminflect import getInflection
    forms = {lemma}
    for tag in ("VBD", "VBG", "VBN", "VBZ"):
        forms.update(getInflection(lemma, tag=tag))
    return forms


class CorpusError(ValueError):
    """A corpus that cannot be read or holds no evidence; one line naming the file."""


def read_sentences(paths: Sequence[str | Path]) -> Iterator[str]:
    """Lines of plain or gzipped files (gzip detected by content, not name)."""
    for path in paths:
        with open(path, "rb") as raw:
            magic = raw.read(2)
        opener = gzip.open if magic == b"\x1f\x8b" else open
        lines = 0
        try:
            with opener(path, "rb") as fh:
                for line in io.TextIOWrapper(fh, encoding="utf-8", errors="replace"):
                    lines += 1
                    line = line.strip()
                    if line:
                        yield line
        except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
            raise CorpusError(f"{path}: truncated or corrupt gzip data after {lines} lines "
                              f"({exc or type(exc).__name__})") from None


@dataclass
class Counts:
    trigrams: Counter = field(default_factory=Counter)  # (o1, action, o2) -> n
    bigrams: Counter = field(default_factory=Counter)   # (action, o) -> n
    sentences: int = 0


def count(sentences: Iterable[str], vocab: Vocabulary, window: int = WINDOW) -> Counts:
    c = Counts()
    for sentence in sentences:
        c.sentences += 1
        reduced = vocab.reduce(sentence)
        if len(reduced) < 2:
            continue
        for i, (kind, action) in enumerate(reduced):
            if kind != "V":
                continue
            near = [(j, w) for j, (k, w) in enumerate(reduced[max(0, i - window): i + window + 1],
                                                      start=max(0, i - window)) if k == "O"]
            for _, obj in {w: (j, w) for j, w in near}.values():
                c.bigrams[(action, obj)] += 1
            for a_index, (ja, oa) in enumerate(near):
                for jb, ob in near[a_index + 1:]:
                    if ja != jb:
                        c.trigrams[(oa, action, ob)] += 1
                        c.trigrams[(ob, action, oa)] += 1
    return c


def llr(k11: np.ndarray, k12: np.ndarray, k21: np.ndarray, k22: np.ndarray) -> np.ndarray:
    """Dunning's G² for 2×2 tables, signed: negative where k11 is below expectation."""
    k = np.stack([k11, k12, k21, k22]).astype(float)
    n = k.sum(axis=0)
    rows = np.stack([k11 + k12, k11 + k12, k21 + k22, k21 + k22]).astype(float)
    cols = np.stack([k11 + k21, k12 + k22, k11 + k21, k12 + k22]).astype(float)
    expected = rows * cols / np.where(n > 0, n, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(k > 0, k * np.log(k / expected), 0.0)
    g2 = 2 * terms.sum(axis=0)
    sign = np.where(k11 >= expected[0], 1.0, -1.0)
    return np.maximum(g2, 0.0) * sign


def association_table(counts: np.ndarray) -> np.ndarray:
    """``counts[row, action]`` → positive LLR per cell, each row against all others."""
    total = counts.sum()
    row = counts.sum(axis=1, keepdims=True)
    col = counts.sum(axis=0, keepdims=True)
    k11 = counts
    k12 = row - counts
    k21 = col - counts
    k22 = total - row - col + counts
    return np.maximum(llr(k11, k12, k21, k22), 0.0)


def build_table(counts: Counts, objects: Sequence[str] = OBJECTS,
                actions: Sequence[str] = ACTIONS, provenance: dict | None = None) -> dict:
    """The ``collabviz.actions`` v1 document from corpus counts."""
    objects, actions = list(objects), list(actions)
    o_index = {o: i for i, o in enumerate(objects)}
    a_index = {a: i for i, a in enumerate(actions)}
    O, A = len(objects), len(actions)
    tri = np.zeros((O * O, A))
    for (o1, a, o2), n in counts.trigrams.items():
        tri[o_index[o1] * O + o_index[o2], a_index[a]] += n
    bi = np.zeros((O, A))
    for (a, o), n in counts.bigrams.items():
        bi[o_index[o], a_index[a]] += n

    tri_score = association_table(tri) if tri.sum() else tri
    bi_score = association_table(bi) if bi.sum() else bi
    prior = bi.sum(axis=0) if bi.sum() else np.ones(A)

    pairs = []
    for cell in np.flatnonzero(tri.sum(axis=1) >= MIN_PAIR_COUNT):
        score = tri_score[cell]
        if score.sum() <= 0:
            continue  # seen, but with no positive association: back off
        o1, o2 = objects[cell // O], objects[cell % O]
        pairs.append({"first": o1, "second": o2, "count": int(tri[cell].sum()),
                      "counts": [int(x) for x in tri[cell]],
                      "probs": [round(float(x), 6) for x in score / score.sum()]})
    rare = [[objects[c // O], objects[c % O], int(tri[c].sum())]
            for c in np.flatnonzero((tri.sum(axis=1) > 0) & (tri.sum(axis=1) < MIN_PAIR_COUNT))]
    single = {objects[i]: [round(float(x), 6) for x in bi_score[i] / bi_score[i].sum()]
              for i in range(O) if bi_score[i].sum() > 0}
    return {
        "format": "collabviz.actions", "version": 1, "actions": actions, "objects": objects,
        "provenance": dict(provenance or {}, sentences=counts.sentences,
                           trigrams=int(tri.sum() // 2), window=WINDOW,
                           min_pair_count=MIN_PAIR_COUNT,
                           observed_pairs=len(pairs)),
        "backoff": {"prior": [round(float(x / prior.sum()), 6) for x in prior],
                    "first": single, "second": single},
        "pairs": pairs,
        "rare": rare,  # [first, second, count]: seen, but too rarely to trust; backed off
    }


def build_from_files(paths: Sequence[str | Path], command: str = "") -> dict:
    start = time.perf_counter()
    vocab = Vocabulary()
    counts = count(read_sentences(paths), vocab)
    if not counts.trigrams:
        names = ", ".join(str(p) for p in paths)
        raise CorpusError(f"{names}: no trigrams found in {counts.sentences} lines (an action verb near "
                          f"two objects); expected plain or gzipped English text, one sentence per line")
    provenance = {"corpus": [Path(p).name for p in paths], "command": command,
                  "built": time.strftime("%Y-%m-%d"),
                  "seconds": round(time.perf_counter() - start, 2)}
    return build_table(counts, provenance=provenance)
