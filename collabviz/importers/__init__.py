"""``collabviz import FORMAT ...``: other datasets' annotations as clip folders."""

from __future__ import annotations

from pathlib import Path


def add_commands(sub) -> None:
    p = sub.add_parser("import", help="turn another dataset's annotations into clip folders")
    formats = p.add_subparsers(dest="format", metavar="FORMAT", required=True)
    se = formats.add_parser(
        "something-else", help="Something-Else boxes + Real2Sim contact phases → one clip "
        "folder per video (detections.json, contact.json)")
    se.add_argument("annots", metavar="ANNOTS", help="Something-Else annotations JSON")
    se.add_argument("phases", metavar="PHASES", help="phase CSV (video_id, approach, action, leave)")
    se.add_argument("--out", metavar="DIR", required=True, help="where the clip folders go")
    se.set_defaults(handler=cmd_something_else)


def cmd_something_else(args) -> int:
    from ..errors import UserError
    from .something_else import ImportError_, import_something_else
    try:
        videos = import_something_else(Path(args.annots), Path(args.phases), Path(args.out))
    except ImportError_ as exc:
        raise UserError(str(exc)) from None
    renamed = {v: p.name for v, p in videos.items() if p.name != v}
    print(f"wrote {len(videos)} clip folders (detections.json, contact.json) to {args.out}")
    for video, name in renamed.items():
        print(f"  video {video!r} → {name}/ (its id is not a plain folder name)")
    return 0
