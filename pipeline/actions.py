"""Eq. (1): P(Action) = Σ_{O1,O2} P(Action | O1, O2) · P_O1 · P_O2.

An ActionModel holds P(Action | O1, O2) over its own object vocabulary,
loaded from a table file (``collabviz.actions`` v1, docs/actions.md).
``aligned(labels)`` reindexes it once to a clip's label vocabulary, after
which eq. (1) is one ``einsum`` over full belief vectors.
"""

from __future__ import annotations

import json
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
    def from_dict(cls, doc: dict[str, Any], source: str = "<table>") -> "ActionModel":
        if doc.get("format") != FORMAT or doc.get("version") != VERSION:
            raise ActionTableError(f"{source}: not a {FORMAT} v{VERSION} table")
        actions = tuple(doc.get("actions", ACTIONS))
        objects = tuple(canonical(o) for o in doc["objects"])
        index = {o: i for i, o in enumerate(objects)}
        A, O = len(actions), len(objects)

        def vector(values, where) -> np.ndarray:
            v = np.asarray(values, dtype=float)
            if v.shape != (A,) or not np.all(np.isfinite(v)) or np.any(v < 0) or v.sum() <= 0:
                raise ActionTableError(f"{source}: {where}: expected {A} non-negative scores")
            return v / v.sum()

        backoff = doc.get("backoff", {})
        prior = vector(backoff["prior"], "backoff.prior") if "prior" in backoff else np.full(A, 1.0 / A)
        first = {index[canonical(o)]: vector(p, f"backoff.first.{o}")
                 for o, p in backoff.get("first", {}).items()}
        second = {index[canonical(o)]: vector(p, f"backoff.second.{o}")
                  for o, p in backoff.get("second", {}).items()}
        table = np.empty((O, O, A))
        for i in range(O):
            for j in range(O):
                table[i, j] = backoff_estimate(first.get(i), second.get(j), prior)
        observed = np.zeros((O, O), dtype=bool)
        counts = np.zeros((O, O), dtype=np.int64)
        for entry in doc.get("pairs", []):
            try:
                i, j = index[canonical(entry["first"])], index[canonical(entry["second"])]
            except KeyError as exc:
                raise ActionTableError(f"{source}: pair names unknown object {exc}") from None
            table[i, j] = vector(entry["probs"], f"pair {entry['first']}/{entry['second']}")
            observed[i, j] = True
            counts[i, j] = int(entry.get("count", 0))
        for first_name, second_name, n in doc.get("rare", []):
            counts[index[canonical(first_name)], index[canonical(second_name)]] = int(n)
        return cls(objects, actions, table, observed, counts, prior, dict(doc.get("provenance", {})))

    @classmethod
    def load(cls, path: str | Path) -> "ActionModel":
        path = Path(path)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise ActionTableError(f"{path}: cannot read action table: {exc}") from None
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


def backoff_estimate(first: np.ndarray | None, second: np.ndarray | None,
                     prior: np.ndarray) -> np.ndarray:
    """An unseen pair's distribution: the mean of what each object says alone."""
    parts = [p for p in (first, second) if p is not None]
    if not parts:
        return prior.copy()
    mean = np.mean(parts, axis=0)
    return mean / mean.sum()


@lru_cache(maxsize=1)
def _default_model() -> ActionModel:
    ref = resources.files("pipeline") / "data" / DEFAULT_TABLE
    with resources.as_file(ref) as path:
        return ActionModel.load(path)


def action_token(probs: np.ndarray, actions: Sequence[str]) -> str:
    """The most probable action; ties go to the earlier action in ``actions``."""
    return actions[int(np.argmax(probs))]
