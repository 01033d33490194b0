"""Eq. (1): P(Action) = Σ_{O1,O2} P(Action | O1, O2) · P_O1 · P_O2.

An ActionModel holds P(Action | O1, O2) over its own object vocabulary,
loaded from a table file (``collabviz.actions`` v1, docs/actions.md).
``aligned(labels)`` reindexes it once to a clip's label vocabulary, after
which eq. (1) is one ``einsum`` over full belief vectors.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .types import ACTIONS

FORMAT = "collabviz.actions"
VERSION = 1
DEFAULT_TABLE = "action_table.json"
#: Object vocabulary of a table: its [O, O, actions] array must fit in memory.
MAX_OBJECTS = 2000


class ActionTableError(ValueError):
    pass


#: Other spellings of the same object (Yang's "brocolli", "doughnut" for COCO's "donut").
ALIASES = {"brocolli": "broccoli", "doughnut": "donut", "lasagna": "lasagne",
           "frying pan": "pan", "saucepan": "pot", "wineglass": "wine glass",
           "peanut butter": "peanutbutter", "cream cheese": "creamcheese"}


def canonical(label: str) -> str:
    """Labels compare case- and spacing-insensitively ("Wine glass" = "wine_glass")."""
    key = " ".join(label.strip().lower().replace("_", " ").replace("-", " ").split())
    return ALIASES.get(key, key)


@dataclass(frozen=True, eq=False)
class ActionModel:
    """``table[i, j]`` = P(Action | objects[i], objects[j]) over ``actions``.

    ``observed[i, j]`` says whether the pair had corpus evidence; the others
    are back-off estimates. ``counts[i, j]`` is the pair's trigram count.
    """

    objects: tuple[str, ...]
    actions: tuple[str, ...]
    table: np.ndarray
    observed: np.ndarray
    counts: np.ndarray
    prior: np.ndarray
    provenance: dict[str, Any]

    @classmethod
    def from_dict(cls, doc: Any, source: str = "<table>") -> "ActionModel":
        """Validate a table document; every problem is one ActionTableError line
        naming ``source`` and the field."""
        def fail(where: str, message: str):
            raise ActionTableError(f"{source}: {where}: {message}")

        if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("version") != VERSION:
            raise ActionTableError(f"{source}: not a {FORMAT} v{VERSION} table")
        actions = doc.get("actions", list(ACTIONS))
        if not _names(actions) or not actions or len(set(actions)) != len(actions):
            fail("actions", "expected a non-empty list of distinct action names")
        raw_objects = doc.get("objects")
        if not _names(raw_objects) or not raw_objects:
            fail("objects", "expected a non-empty list of object names")
        if len(raw_objects) > MAX_OBJECTS:
            fail("objects", f"{len(raw_objects)} objects, more than the limit of {MAX_OBJECTS}")
        actions = tuple(actions)
        objects = tuple(canonical(o) for o in raw_objects)
        index = {o: i for i, o in enumerate(objects)}
        A, O = len(actions), len(objects)

        def vector(values, where) -> np.ndarray:
            try:
                v = np.asarray(values, dtype=float)
            except (TypeError, ValueError, OverflowError):
                v = np.zeros(0)
            if v.shape != (A,) or not np.all(np.isfinite(v)) or np.any(v < 0) or v.sum() <= 0:
                fail(where, f"expected {A} non-negative scores")
            return v / v.sum()

        def object_index(name, where) -> int:
            if not isinstance(name, str) or canonical(name) not in index:
                fail(where, f"names an object not in objects: {str(name)[:40]!r}")
            return index[canonical(name)]

        backoff = doc.get("backoff", {})
        if not isinstance(backoff, dict):
            fail("backoff", "expected an object")
        prior = vector(backoff["prior"], "backoff.prior") if "prior" in backoff else np.full(A, 1.0 / A)
        alone = {}
        for side in ("first", "second"):
            given = backoff.get(side, {})
            if not isinstance(given, dict):
                fail(f"backoff.{side}", "expected an object of object name: scores")
            alone[side] = {object_index(o, f"backoff.{side}"): vector(p, f"backoff.{side}.{o}")
                           for o, p in given.items()}
        table = backoff_table(O, alone["first"], alone["second"], prior)
        observed = np.zeros((O, O), dtype=bool)
        counts = np.zeros((O, O), dtype=np.int64)
        pairs = doc.get("pairs", [])
        if not isinstance(pairs, list):
            fail("pairs", "expected a list")
        for n, entry in enumerate(pairs):
            where = f"pairs[{n}]"
            if not isinstance(entry, dict):
                fail(where, "expected an object with first, second, probs")
            i = object_index(entry.get("first"), f"{where}.first")
            j = object_index(entry.get("second"), f"{where}.second")
            table[i, j] = vector(entry.get("probs"), f"{where}.probs")
            observed[i, j] = True
            counts[i, j] = _count(entry.get("count", 0), f"{where}.count", fail)
        rare = doc.get("rare", [])
        if not isinstance(rare, list):
            fail("rare", "expected a list of [first, second, count]")
        for n, entry in enumerate(rare):
            if not isinstance(entry, list) or len(entry) != 3:
                fail(f"rare[{n}]", "expected [first, second, count]")
            i = object_index(entry[0], f"rare[{n}]")
            j = object_index(entry[1], f"rare[{n}]")
            counts[i, j] = _count(entry[2], f"rare[{n}]", fail)
        provenance = doc.get("provenance", {})
        return cls(objects, actions, table, observed, counts, prior,
                   dict(provenance) if isinstance(provenance, dict) else {})

    @classmethod
    def load(cls, path: str | Path) -> "ActionModel":
        from .inputfile import InputFileError, read_json
        try:
            doc = read_json(path)
        except InputFileError as exc:
            raise ActionTableError(f"{exc.path}: action table: {exc.problem}") from None
        return cls.from_dict(doc, source=str(path))

    @classmethod
    def default(cls) -> "ActionModel":
        return _default_model()

    def aligned(self, labels: Sequence[str]) -> "AlignedActions":
        """The table over a clip's labels; labels it does not know get the prior."""
        idx = np.array([self.objects.index(canonical(l)) if canonical(l) in self.objects else -1
                        for l in labels], dtype=int)
        known = idx >= 0
        L = len(labels)
        table = np.broadcast_to(self.prior, (L, L, len(self.actions))).copy()
        ki = np.flatnonzero(known)
        table[np.ix_(ki, ki)] = self.table[np.ix_(idx[ki], idx[ki])]
        observed = np.zeros((L, L), dtype=bool)
        observed[np.ix_(ki, ki)] = self.observed[np.ix_(idx[ki], idx[ki])]
        return AlignedActions(tuple(labels), self.actions, table, observed)


@dataclass(frozen=True, eq=False)
class AlignedActions:
    labels: tuple[str, ...]
    actions: tuple[str, ...]
    table: np.ndarray
    observed: np.ndarray

    def predict(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """Eq. (1) for one pair of beliefs, or for stacks of them (``[..., L]``).

        Two matrix products: contract O1 against the table viewed as
        ``[L, L·A]``, then O2; a few microseconds for ~70 labels.
        """
        L, A = len(self.labels), len(self.actions)
        by_first = (np.asarray(first) @ self.table.reshape(L, L * A)).reshape(*np.shape(first)[:-1], L, A)
        return np.einsum("...j,...ja->...a", second, by_first)

    def evidence(self, first: np.ndarray, second: np.ndarray) -> float:
        """Belief mass of (O1, O2) pairs that had real corpus evidence (not back-off)."""
        return float(np.einsum("i,j,ij->", first, second, self.observed.astype(float)))


def backoff_table(num_objects: int, first: dict[int, np.ndarray], second: dict[int, np.ndarray],
                  prior: np.ndarray) -> np.ndarray:
    """Every (first, second) pair's back-off distribution at once, ``[O, O, A]``:
    an unseen pair gets the mean of what each object says alone (the prior
    when neither says anything)."""
    O, A = num_objects, len(prior)
    f, s = np.zeros((O, A)), np.zeros((O, A))
    has_f, has_s = np.zeros(O), np.zeros(O)
    for i, v in first.items():
        f[i], has_f[i] = v, 1.0
    for j, v in second.items():
        s[j], has_s[j] = v, 1.0
    n = has_f[:, None] + has_s[None, :]
    mean = (f[:, None, :] + s[None, :, :]) / np.maximum(n, 1.0)[..., None]
    total = mean.sum(axis=2, keepdims=True)
    table = mean / np.where(total > 0, total, 1.0)
    table[n == 0] = prior
    return table


def _names(x: Any) -> bool:
    return isinstance(x, list) and all(isinstance(t, str) and t.strip() for t in x)


def _count(x: Any, where: str, fail) -> int:
    if not isinstance(x, int) or isinstance(x, bool) or not 0 <= x < 2**62:
        fail(where, f"expected a non-negative integer count, got {str(x)[:40]}")
    return x


@lru_cache(maxsize=1)
def _default_model() -> ActionModel:
    ref = resources.files("pipeline") / "data" / DEFAULT_TABLE
    with resources.as_file(ref) as path:
        return ActionModel.load(path)


def action_token(probs: np.ndarray, actions: Sequence[str]) -> str:
    """The most probable action; ties go to the earlier action in ``actions``."""
    return actions[int(np.argmax(probs))]
