"""``collabviz import FORMAT ...``: other tools' and datasets' outputs as clip folders.

The registry, like ``pipeline/cues/`` and ``pipeline/grammars/``: each module
``MODULES`` names declares one ``IMPORTER`` (``base.py`` says what that is);
adding a format is one new file plus its name here. Every importer's clips
are written the same way: ``pipeline.detections.document`` makes the v1
document, ``output.py`` stages it, the v1 loader (and the contact loader for
a truth) checks it, and only then does it land in ``--out``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

from ..detect_cli import Progress

from .base import BadInput, Imported, Importer
from .output import write_imported

MODULES = ("something_else", "openpose", "epic_hoa")

IMPORTERS: tuple[Importer, ...] = tuple(importlib.import_module(f"{__name__}.{m}").IMPORTER for m in MODULES)
BY_NAME: dict[str, Importer] = {i.name: i for i in IMPORTERS}


def add_commands(sub) -> None:
    p = sub.add_parser("import", help="turn another tool's or dataset's output into clip folders",
                       description="Read detections in another tool's format and write collabviz clip "
                       "folders (detections.json, collabviz.detections v1) that `run`, `tune` and `explain` "
                       "open. Formats: " + "; ".join(f"{i.name}: {i.summary}" for i in IMPORTERS)
                       + ". docs/formats.md says what each reads.")
    formats = p.add_subparsers(dest="format", metavar="FORMAT", required=True,
                               title="formats (one per file of collabviz/importers/)")
    for imp in IMPORTERS:
        fp = formats.add_parser(imp.name, help=imp.summary, description=imp.description or imp.summary,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
        imp.add_arguments(fp)
        if imp.one_clip:
            fp.add_argument("--out", metavar="CLIP_DIR", required=True,
                            help="the clip folder to write (detections.json; created if absent)")
            fp.add_argument("--force", action="store_true",
                            help="replace the detections of a clip folder that collabviz import did not write")
        else:
            fp.add_argument("--out", metavar="DIR", required=True, help="where the clip folders go (one per video)")
        fp.add_argument("--quiet", action="store_true", help="no progress on stderr")
        fp.set_defaults(handler=cmd_import, importer=imp.name)


def run_import(imp: Importer, args: argparse.Namespace, progress=None) -> dict[str, Path]:
    """Read with ``imp`` and write its clips; returns clip name → folder. Raises UserError."""
    from ..errors import UserError
    try:
        clips = imp.read(args, progress or (lambda done, total: None), Path(args.out))
    except BadInput as exc:
        raise UserError(str(exc)) from None
    return write_imported(clips, Path(args.out), f"import {imp.name}", imp.one_clip,
                          force=getattr(args, "force", False))


#: progress shows only once reading has taken this long
QUIET_START_S = 1.0


def cmd_import(args) -> int:
    imp = BY_NAME[args.importer]
    bar = None if args.quiet else Progress(None, sys.stderr, what=f"import {imp.name}", unit="files", every=None)
    first: list = []   # (time, count) of the first report: the rate is of the reading, not of what came before

    def progress(done: int, total: int) -> None:   # an importer counts the files or records it read
        if bar is None:
            return
        now = time.perf_counter()
        first[:] = first or [(now, done)]
        (t0, done0), = first
        if now - t0 < QUIET_START_S:   # a short import, or bad input found at once: one line, no bar
            return
        bar.total = total
        bar(done, (now - t0) * done / (done - done0) if done > done0 else 0.0)
    try:
        written = run_import(imp, args, progress)
    finally:
        if bar is not None:
            bar.close()
    if imp.one_clip:
        (folder,) = written.values()
        print(f"wrote {folder / 'detections.json'}")
        return 0
    kinds = ", ".join(sorted({f.name for p in written.values() for f in p.iterdir() if not f.name.startswith(".")},
                             key=lambda n: (n != "detections.json", n)))
    print(f"wrote {len(written)} clip folders ({kinds}) to {args.out}")
    for clip_id, folder in written.items():
        if folder.name != clip_id:
            print(f"  video {clip_id!r} → {folder.name}/ (its id is not a plain folder name)")
    return 0


__all__ = ["BY_NAME", "BadInput", "IMPORTERS", "Imported", "Importer", "MODULES", "add_commands", "run_import"]
