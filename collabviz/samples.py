"""The twelve bundled sample clips, wherever collabviz runs from.

In a checkout they are the repository's top-level ``sample_clips/``; an
installed wheel carries the same files as package data in
``collabviz/sample_clips/`` (pyproject.toml maps the one onto the other). So
``collabviz eval sample_clips``, ``collabviz run sample_clips/c-hold-pot-for-stir``
or just ``collabviz run c-hold-pot-for-stir`` work from any folder: a clip
argument that is not an existing path, but names a bundled clip (with or
without the ``sample_clips/`` prefix), means that clip.
"""

from __future__ import annotations

from pathlib import Path

NAME = "sample_clips"
DEMO_CLIP = "l-not-touching-the-bowl"


def sample_clips_dir() -> Path | None:
    here = Path(__file__).resolve().parent
    for candidate in (here / NAME, here.parent / NAME):  # installed wheel, then checkout
        if candidate.is_dir():
            return candidate
    return None


def bundled_clips() -> dict[str, Path]:
    """Clip folder name → path, for every bundled clip."""
    root = sample_clips_dir()
    if root is None:
        return {}
    return {p.name: p for p in sorted(root.iterdir()) if (p / "detections.json").is_file()}


def resolve(arg: str | Path) -> Path:
    """``arg`` as a path if it exists; else the bundled clip (or the bundled folder)
    it names; else ``arg`` unchanged, for the caller to report as missing."""
    path = Path(arg)
    if path.exists():
        return path
    root = sample_clips_dir()
    if root is None:
        return path
    parts = path.parts
    if parts and parts[0] == NAME:
        parts = parts[1:]
    if not parts:
        return root
    if len(parts) == 1:
        for candidate in (root / parts[0], root / f"{parts[0]}.json"):
            if candidate.exists():
                return candidate
    candidate = root.joinpath(*parts)
    return candidate if candidate.exists() else path
