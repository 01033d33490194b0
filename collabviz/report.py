"""Plain-text views of a result, for the terminal."""

from __future__ import annotations

from pipeline.grammar import Parse
from pipeline.result import Result


def print_parse(parse: Parse, indent: str = "") -> None:
    print(f"{indent}tree ({parse.grammar}, log p = {parse.log_prob:.3f}):")
    for line in parse.tree.pformat(margin=100).splitlines():
        print(f"{indent}  {line}")
    print(f"{indent}commands:")
    for c in parse.commands:
        print(f"{indent}  {c}")


def print_result(result: Result) -> None:
    det = result.detections
    n = len(result.sentences)
    print(f"{det.clip.name}: {det.num_frames} frames, {len(det.persons)} persons, "
          f"{len(det.hands)} hands, {len(det.tracks)} object tracks -> {n} sentence{'s' * (n != 1)}")
    for i, s in enumerate(result.sentences, 1):
        print(f"\n[{i}] {' '.join(s.tokens)}   ({s.kind.value}, frames {s.start}-{s.end})")
        if s.action_probs is not None:
            top = sorted(zip(result.actions.actions, s.action_probs), key=lambda x: -x[1])[:3]
            print("    actions: " + ", ".join(f"{a} {p:.2f}" for a, p in top))
        if s.parse is not None:
            print_parse(s.parse, indent="    ")
        else:
            print(f"    no parse: {s.parse_error}")
