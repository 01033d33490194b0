"""A v1 document's bytes written straight from its columns (``pipeline.bulk.Bulk``).

An importer that holds an 18,000-frame clip as columns used to turn them into a
dict per frame and per entry (and a Python float per number: 3.3 million for
200,000 objects' class beliefs) only for orjson to walk them again: 1.5 times
the cost of opening the written file. Here orjson formats each column at once
from numpy (``OPT_SERIALIZE_NUMPY``: the same shortest text as for a Python
float of the same value), the text is split into one piece per entry, and the
pieces are joined frame by frame: the same bytes as ``orjson.dumps`` of the dicts
(``tests/test_import_fast.py`` compares them).

Every listed frame is written with ``index``, ``hands``, ``objects`` and
``persons`` (empty lists where it has none); entries keep their columns' order
within a frame; a hand's ``contact`` is written when it has one.
"""

from __future__ import annotations

import numpy as np

from pipeline.types import CONTACT_STATES

_SIDE = (b'"left"', b'"right"')
_CONTACT = [b',"contact":"%s"' % s.encode() for s in CONTACT_STATES]


def document_bytes(head: bytes, columns) -> bytes:
    """``head`` (a v1 document's compact JSON with ``"frames":[]``, as ``output._json_bytes``
    writes it) with the frames of ``columns`` in place of the empty list."""
    marker = b'"frames":[]'
    if head.count(marker) != 1:   # a key's quote inside a string is escaped: only the key itself matches
        raise ValueError("the header must hold one empty frames list")
    at = head.index(marker) + len(marker) - 1
    return head[:at] + frames_bytes(columns) + head[at:]


def frames_bytes(c) -> bytes:
    """The ``frames`` list's text (without its brackets) of a ``Bulk``'s columns."""
    contact = [_CONTACT[int(k)] if k == k else b"" for k in c.hand_contact.tolist()]   # NaN: no state
    hands = [b'{"person":%b,"side":%b,"box":[%b],"score":%b%b}' % row
             for row in zip(_texts(c.hand_person), [_SIDE[r] for r in c.hand_right.tolist()],
                            _texts(c.hand_box), _texts(c.hand_score), contact)]
    objects = [b'{"track":%b,"box":[%b],"score":%b,"probs":[%b]}' % row
               for row in zip(_texts(c.object_track), _texts(c.object_box), _texts(c.object_score),
                              _texts(c.object_probs))]
    persons = [b'{"id":%b,"box":[%b],"score":%b}' % row
               for row in zip(_texts(c.person_id), _texts(c.person_box), _texts(c.person_score))]
    listed = np.asarray(c.listed)
    slices = [_by_frame(entries, frame, listed) for entries, frame in
              ((hands, c.hand_frame), (objects, c.object_frame), (persons, c.person_frame))]
    return b",".join(b'{"index":%d,"hands":[%b],"objects":[%b],"persons":[%b]}'
                     % (index, b",".join(h), b",".join(o), b",".join(p))
                     for index, h, o, p in zip(listed.tolist(), *slices))


def _texts(a: np.ndarray) -> list[bytes]:
    """Each element (1-D) or row (2-D, without its brackets) of ``a`` as JSON text."""
    import orjson
    a = np.ascontiguousarray(a)
    if not len(a):
        return []
    if a.ndim == 2 and a.shape[1] == 0:
        return [b""] * len(a)
    text = orjson.dumps(a, option=orjson.OPT_SERIALIZE_NUMPY)
    return text[1:-1].split(b",") if a.ndim == 1 else text[2:-2].split(b"],[")


def _by_frame(entries: list[bytes], frame: np.ndarray, listed: np.ndarray) -> list[list[bytes]]:
    """The entries of each listed frame, in their columns' order within it."""
    frame = np.asarray(frame)
    order = np.argsort(frame, kind="stable")            # already in frame order for every importer so far
    ordered = entries if (order == np.arange(len(order))).all() else [entries[i] for i in order.tolist()]
    frame = frame[order]
    lo, hi = np.searchsorted(frame, listed, "left").tolist(), np.searchsorted(frame, listed, "right").tolist()
    if sum(b - a for a, b in zip(lo, hi)) != len(frame):
        raise ValueError("an entry's frame is not listed")
    return [ordered[a:b] for a, b in zip(lo, hi)]
