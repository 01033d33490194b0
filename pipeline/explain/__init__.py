"""Why each sentence exists, and why an expected one does not: the chain of evidence.

A researcher who sees a wrong sentence needs the frames and the rule that
made it. ``explain(result)`` walks each sentence back through the stages
that produced it — the round 1 hand–object links (distance against the
threshold and the cues' verdicts, then the K1 run), the round 2 tool–object
link (threshold, K2), the interaction run (q1 for two persons, q2 for two
hands, K2 free frames for one hand), the objects' labels, eq. (1) and the
tree — with the frames and the numbers each stage saw. For a sentence the
truth expects but the run lacks, ``missing`` walks the same stages and
reports the first one that rejected its best candidate, and by how much
("LH_P1–bowl_6 lasted 4 frames < K1 = 5").

Nothing here re-applies a rule: every number is read from the record the
stage kept of its own decision (``pairing.Round``, ``interactions.Found``),
and every ``passed`` is the comparison of the numbers shown. One cue is not
a stage of the papers but explains their classic failure (Fig. 4 (l)):
whether a linked object ever *moved* while linked. A hand box overlapping a
bowl it never touches pairs with it; the bowl then never moves.

The package, by concern: ``model`` (the dataclasses), ``context`` (names and
the stages' records), ``evidence`` (a generated sentence), ``forms`` (reading
expected tokens), ``miss`` (the nearest miss), ``changes`` (where links
change), ``render`` (markdown and text).
"""

from __future__ import annotations

from typing import Sequence

from ..result import Result
from .changes import link_change_frames, link_changes
from .context import STILL, Context, NoDecisions
from .evidence import cause, sentence_evidence
from .miss import nearest_miss
from .model import STAGES, Evidence, Explanation, Miss, SentenceExplanation
from .render import markdown, miss_markdown, text


def explain(result: Result, missing: Sequence[Sequence[str]] = (),
            extra: Sequence[Sequence[str]] = ()) -> Explanation:
    """The evidence of every sentence of ``result``; the nearest miss of each
    ``missing`` token list (expected, not generated); ``extra`` marks the
    generated sentences the truth does not expect (their cause is spelled out)."""
    ctx = Context(result)
    wrong = {tuple(t) for t in extra}
    sentences = []
    for n, s in enumerate(result.sentences, 1):
        evidence = tuple(sentence_evidence(ctx, s))
        is_wrong = tuple(s.tokens) in wrong
        sentences.append(SentenceExplanation(n, tuple(s.tokens), s.start, s.end, evidence, is_wrong,
                                             cause(s, evidence) if is_wrong else ""))
    misses = tuple(nearest_miss(ctx, tuple(t)) for t in missing)
    return Explanation(tuple(sentences), misses, link_change_frames(result))


__all__ = ["Evidence", "Explanation", "Miss", "NoDecisions", "STAGES", "STILL", "SentenceExplanation", "explain",
           "link_change_frames", "link_changes", "markdown", "miss_markdown", "text"]
