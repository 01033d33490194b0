"""``collabviz scenes``: (re)generate the sample clips, deterministically.

Per clip directory: ``video.mp4`` (H.264), ``detections.json`` (through the
detector-noise model, seed = the clip's position in (a)–(l)), ``truth.json``.
Every file is written to a temporary name and renamed, so an interrupted run
leaves the previous clip intact.
"""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.atomic import atomic_path, write_text_atomic

from ..truth import Expected, Truth
from .clips import LABELS, SCENES
from .model import Scene
from .noise import detect


def seed_of(scene: Scene) -> int:
    return "abcdefghijkl".index(scene.key)


def truth_document(scene: Scene) -> dict:
    return Truth(scene.name, tuple(Expected(tuple(e.tokens), tuple(e.actions)) for e in scene.expected),
                 scene.caption, scene.category, scene.failure).to_dict()


def dumps_detections(doc: dict) -> str:
    """Compact JSON, one frame per line: small, yet diffable and readable."""
    head = {k: v for k, v in doc.items() if k != "frames"}
    lines = [json.dumps(fr, separators=(",", ":")) for fr in doc["frames"]]
    text = json.dumps(head, separators=(",", ":"))[:-1]
    return text + ',"frames":[\n' + ",\n".join(lines) + "\n]}\n"


def generate(scene: Scene, out: Path, video: bool = True) -> Path:
    clip_dir = out / scene.name
    clip_dir.mkdir(parents=True, exist_ok=True)
    if video:
        from .render import encode_h264, render_frame  # cv2 and PyAV: only when rendering
        with atomic_path(clip_dir / "video.mp4") as tmp:  # the muxer is named, not guessed
            encode_h264((render_frame(scene, f) for f in range(scene.frames)), tmp)
    write_text_atomic(clip_dir / "detections.json", dumps_detections(detect(scene, LABELS, seed_of(scene))))
    write_text_atomic(clip_dir / "truth.json", json.dumps(truth_document(scene), indent=1) + "\n")
    return clip_dir


def add_commands(sub) -> None:
    p = sub.add_parser("scenes", help="regenerate the twelve sample clips (video, detections, truth)")
    p.add_argument("--out", default="sample_clips", help="directory (default: sample_clips)")
    p.add_argument("--only", metavar="KEYS", help="comma-separated clip letters, e.g. a,l")
    p.add_argument("--no-video", action="store_true", help="skip rendering and encoding")
    p.set_defaults(handler=cmd_scenes)


def cmd_scenes(args) -> int:
    from ..errors import UserError, require_extra
    keys = args.only.split(",") if args.only else list(SCENES)
    unknown = [k for k in keys if k not in SCENES]
    if unknown:
        raise UserError(f"--only: unknown clip(s) {', '.join(unknown)}; known: {', '.join(SCENES)}")
    if not args.no_video:  # before any folder is made: a missing encoder leaves nothing behind
        require_extra("av", "scenes", "scenes needs PyAV to encode the videos (--no-video skips them)")
    for key in keys:
        path = generate(SCENES[key], Path(args.out), video=not args.no_video)
        size = sum(p.stat().st_size for p in path.iterdir())
        print(f"{path}  ({size / 1024:.0f} KiB)")
    return 0
