"""Where an importer's clip folders go: inside ``--out``, whole, checked, never over a stranger's.

A dataset's video ids are strings from a downloaded file: ``../../escaped``,
``/etc``, ``.``, ``a`` beside ``./a``. ``folder_name`` maps any id to one safe
name inside ``--out``; ``write_clips`` writes every clip into a temporary
folder beside its place, checks each file with the loader that will read it
(the v1 detections loader, the contact loader), and only then renames it into
place, all clips or none:

* a folder an earlier import wrote (it holds ``MARKER``) is replaced whole, so
  no old truth or video is left beside the new boxes;
* any other existing folder of that name is refused, before anything is written.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import tempfile
from pathlib import Path
from typing import Callable

from ..errors import UserError

#: names this file in every clip folder an import wrote (its content: the importer's name)
MARKER = ".collabviz-import"
#: the longest folder name made from an id (file systems allow 255 bytes)
MAX_NAME = 96
_KEEP = re.compile(r"[^A-Za-z0-9._-]+")


def folder_name(clip_id: str) -> str:
    """A name for ``clip_id``'s folder: the id itself when it is a plain name, else its
    safe characters and a digest of the whole id (two ids never share a folder)."""
    plain = _KEEP.sub("_", clip_id)[:MAX_NAME].strip(".") or "_"
    if plain == clip_id:
        return plain
    return f"{plain[:MAX_NAME - 9]}-{hashlib.sha1(clip_id.encode('utf-8', 'surrogatepass')).hexdigest()[:8]}"


#: a clip's files: file name → text; and a check per file name (raises ValueError naming the problem)
Files = dict[str, str]
Checks = dict[str, Callable[[Path], object]]


def write_clips(out: Path, clips: dict[str, Files], checks: Checks, importer: str) -> dict[str, Path]:
    """Write ``clips`` (id → files) as folders of ``out``; returns id → folder. All or nothing."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: not a folder")
    places: dict[str, Path] = {}
    for clip_id in clips:
        name = folder_name(clip_id)
        clash = next((other for other, p in places.items() if p.name.lower() == name.lower()), None)
        if clash is not None:  # only ids differing in case alone (a case-blind file system)
            raise UserError(f"{importer}: videos {clash!r} and {clip_id!r} would share the folder {name!r}")
        place = out / name
        if place.exists() and not (place / MARKER).is_file():
            raise UserError(f"--out {out}: {name}/ exists and was not written by collabviz import; "
                            f"remove it or choose another --out")
        places[clip_id] = place
    out.mkdir(parents=True, exist_ok=True)
    staged: dict[str, Path] = {}
    try:
        for clip_id, files in clips.items():
            staged[clip_id] = _stage(out, places[clip_id].name, files, checks, importer)
        for clip_id, tmp in staged.items():
            _swap(tmp, places[clip_id])
    finally:
        for tmp in staged.values():
            shutil.rmtree(tmp, ignore_errors=True)
    return places


def _stage(out: Path, name: str, files: Files, checks: Checks, importer: str) -> Path:
    tmp = Path(tempfile.mkdtemp(prefix=f".{name[:40]}.", suffix=".tmp", dir=out))
    for file_name, text in files.items():
        (tmp / file_name).write_text(text, encoding="utf-8")
    (tmp / MARKER).write_text(json.dumps({"importer": importer}) + "\n")
    for file_name, check in checks.items():
        if file_name in files:
            try:
                check(tmp / file_name)
            except (ValueError, UserError) as exc:  # the importer made a file its reader refuses: say why
                raise UserError(f"{importer}: the clip {name} it would write does not load: "
                                f"{str(exc).splitlines()[0]}") from None
    return tmp


def _swap(tmp: Path, place: Path) -> None:
    """``tmp`` becomes ``place``; an earlier import's folder there goes, whole."""
    if place.exists():
        old = place.with_name(f".{place.name[:40]}.{tmp.name[-12:]}.old")
        place.rename(old)
        tmp.rename(place)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(place)


__all__ = ["MARKER", "folder_name", "write_clips"]
