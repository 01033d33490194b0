"""Where an importer's clip folders go: inside ``--out``, whole, checked, never over a stranger's.

A dataset's video ids are strings from a downloaded file: ``../../escaped``,
``/etc``, ``.``, ``a`` beside ``./a``. ``folder_name`` maps any id to one safe
name inside ``--out``; ``write_clips`` writes every clip into a temporary
folder beside its place, checks each file with the loader that will read it
(the v1 detections loader, the contact loader), and only then renames it into
place, all clips or none:

* a folder an earlier import wrote (its ``MARKER`` lists the files it wrote)
  is replaced whole, so no old boxes or contact truth are left beside the new;
* a folder that holds anything else (a ``truth.json`` or video a user added, a
  symlink) is refused, before anything is written: a re-import never deletes
  a file the tool did not write, and never leaves it beside boxes it no
  longer describes.

``write_clip`` is the one-clip case (``--out CLIP_DIR`` is the clip folder
itself, often a folder that already holds the user's video): the same
staging and checks, but only the importer's own files are put in place, so a
video or notes beside them stay; a ``detections.json`` an import did not
write is another clip, refused unless ``force``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Callable

from ..errors import UserError
from .base import Imported  # noqa: F401 (named in annotations)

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


#: a clip's files: file name → text (or its UTF-8 bytes); and a check per file name (raises ValueError naming the problem)
Files = dict[str, str | bytes]
Checks = dict[str, Callable[[Path], object]]


def checks() -> Checks:
    """Every file an importer may write, checked by the reader that will read it."""
    from pipeline.detections import load_detections
    from ..contact_eval import load_contact
    return {"detections.json": load_detections, "contact.json": load_contact}


def write_imported(clips: "list[Imported]", out: Path, importer: str, one_clip: bool,
                   force: bool = False) -> dict[str, Path]:
    """An importer's clips as v1 files (``detections.document``: the one header), written by
    ``write_clip`` (``out`` is the clip folder) or ``write_clips`` (a folder per clip)."""
    files = {c.clip["name"]: {"detections.json": _detections_bytes(c), **c.extra} for c in clips}
    checked = checks()
    if all(_checked_in_memory(c, importer) for c in clips):
        checked = {**checked, "detections.json": lambda path: None}   # the same checks, done on the columns
    if one_clip:
        (name, clip_files), = files.items()
        return {name: write_clip(out, clip_files, checked, importer, force=force)}
    return write_clips(out, files, checked, importer)


def _checked_in_memory(clip: "Imported", importer: str) -> bool:
    """Whether the v1 loader's bulk checks pass on the clip's columns (``Imported.columns``):
    True, or False when it has none or they are in doubt (the written file is read back then,
    and the careful path names the problem); a refusal is raised as ``_stage`` raises it."""
    from pipeline.detections import DetectionsError, detections_from_columns, document
    if clip.columns is None:
        return False
    header = document(clip.clip, clip.labels, [], source=clip.source)   # what the file's header says
    try:
        return detections_from_columns(header, clip.columns, f"{clip.clip['name']}/detections.json") is not None
    except DetectionsError as exc:
        raise UserError(f"{importer}: the clip {clip.clip['name']} it would write does not load: "
                        f"{str(exc).splitlines()[0]}") from None


def _detections_bytes(clip: "Imported") -> bytes:
    """The clip's ``detections.json``: its frames, or its columns (``v1_text``) where it has no frames."""
    from pipeline.detections import document
    from .v1_text import document_bytes
    if clip.frames is not None:
        return _json_bytes(document(clip.clip, clip.labels, clip.frames, source=clip.source))
    return document_bytes(_json_bytes(document(clip.clip, clip.labels, [], source=clip.source)), clip.columns)


def _json_bytes(doc: dict) -> bytes:
    """``doc`` as compact JSON: orjson (an 18,000-frame clip in a tenth of a second, where
    ``json.dumps`` takes a second), or ``json`` for what orjson refuses (a name holding an
    undecodable byte of a file name, as a lone surrogate)."""
    import orjson
    try:
        return orjson.dumps(doc) + b"\n"
    except (orjson.JSONEncodeError, TypeError):
        return (json.dumps(doc, separators=(",", ":")) + "\n").encode("utf-8", "surrogatepass")


def write_clips(out: Path, clips: dict[str, Files], checks: Checks, importer: str) -> dict[str, Path]:
    """Write ``clips`` (id → files) as folders of ``out``; returns id → folder. All or nothing."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: not a folder")
    places: dict[str, Path] = {}
    by_name: dict[str, str] = {}
    for clip_id in clips:
        name = folder_name(clip_id)
        clash = by_name.get(name.lower())
        if clash is not None:  # only ids differing in case alone (a case-blind file system)
            raise UserError(f"{importer}: videos {clash!r} and {clip_id!r} would share the folder {name!r}")
        by_name[name.lower()] = clip_id
        places[clip_id] = out / name
        _refuse_foreign(out, out / name, checks)
    out.mkdir(parents=True, exist_ok=True)
    staged: dict[str, Path] = {}
    try:
        for clip_id, files in clips.items():
            staged[clip_id] = _stage(out, places[clip_id].name, files, checks, importer)
        _swap_all([(staged[c], places[c]) for c in clips])
    finally:
        for tmp in staged.values():
            shutil.rmtree(tmp, ignore_errors=True)
    return places


def _refuse_foreign(out: Path, place: Path, checks: Checks) -> None:
    """``place`` may be replaced only if it is absent, or an import's folder holding only what it wrote."""
    if not os.path.lexists(place):
        return
    if place.is_symlink() or not place.is_dir():
        raise UserError(f"--out {out}: {place.name} exists and is not a folder import wrote; "
                        f"remove it or choose another --out")
    earlier = _imported_files(place)
    if earlier is None:
        raise UserError(f"--out {out}: {place.name}/ exists and was not written by collabviz import; "
                        f"remove it or choose another --out")
    ours = (set(earlier) & set(checks)) | {MARKER}
    others = sorted(p.name for p in place.iterdir() if p.name not in ours)
    if others:
        raise UserError(f"--out {out}: {place.name}/ holds files import did not write ({', '.join(others[:3])}"
                        f"{', ...' if len(others) > 3 else ''}); re-importing would leave them beside new "
                        f"boxes: move them out first, or choose another --out")


def _stage(out: Path, name: str, files: Files, checks: Checks, importer: str) -> Path:
    tmp = Path(tempfile.mkdtemp(prefix=f".{name[:40]}.", suffix=".tmp", dir=out))
    for file_name, text in files.items():
        if isinstance(text, bytes):
            (tmp / file_name).write_bytes(text)
        else:
            (tmp / file_name).write_text(text, encoding="utf-8")
    marker = {"importer": importer, "files": sorted(files)}   # what a re-import may replace
    (tmp / MARKER).write_text(json.dumps(marker) + "\n")
    for file_name, check in checks.items():
        if file_name in files:
            try:
                check(tmp / file_name)
            except (ValueError, UserError) as exc:  # the importer made a file its reader refuses: say why
                raise UserError(f"{importer}: the clip {name} it would write does not load: "
                                f"{str(exc).splitlines()[0]}") from None
    return tmp


def write_clip(clip_dir: Path, files: Files, checks: Checks, importer: str, force: bool = False) -> Path:
    """Write ``files`` into the clip folder ``clip_dir`` (created if absent); returns it.

    Every file is staged in a hidden folder inside ``clip_dir`` and checked
    before any is moved into place; files an earlier import wrote there and
    this one does not are removed (the marker lists them), anything else stays.
    """
    clip_dir = Path(clip_dir)
    if clip_dir.exists() and not clip_dir.is_dir():
        raise UserError(f"--out {clip_dir}: not a folder")
    earlier = _imported_files(clip_dir)
    theirs = [name for name in files if os.path.lexists(clip_dir / name) and name not in (earlier or ())]
    if not force and theirs:
        raise UserError(f"--out {clip_dir}: holds another clip ({theirs[0]} not written by collabviz import); "
                        f"--force replaces its files, or choose another --out")
    created = _first_missing(clip_dir)
    clip_dir.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        tmp = _stage(clip_dir, clip_dir.name or "clip", files, checks, importer)
        for name in files:
            os.replace(tmp / name, clip_dir / name)
        for name in (set(earlier or ()) & set(checks)) - set(files):  # only what an importer writes
            if (clip_dir / name).is_file() and not (clip_dir / name).is_symlink():
                (clip_dir / name).unlink()
        os.replace(tmp / MARKER, clip_dir / MARKER)  # last: it names what is now in place
    except BaseException:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            tmp = None
        if created is not None:
            shutil.rmtree(created, ignore_errors=True)
        raise
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return clip_dir


def _imported_files(clip_dir: Path) -> list[str] | None:
    """The files an earlier import lists in ``clip_dir``'s marker; None when no import wrote
    there, or the marker cannot be read (a marker is data: it travels with a copied folder,
    so it is only ever trusted for names an importer writes)."""
    marker = clip_dir / MARKER
    if not marker.is_file() or marker.is_symlink():
        return None
    try:
        listed = json.loads(marker.read_text(encoding="utf-8")).get("files")
    except (OSError, ValueError, AttributeError):
        return None
    return [n for n in listed if isinstance(n, str)] if isinstance(listed, list) else None


def _first_missing(path: Path) -> Path | None:
    """The outermost folder of ``path`` that does not exist yet (removed again on failure)."""
    missing = None
    for p in (path, *path.parents):
        if p.exists():
            break
        missing = p
    return missing


def _swap_all(moves: list[tuple[Path, Path]]) -> None:
    """Each staged ``tmp`` becomes its ``place``, all or none: earlier imports' folders are
    moved aside first and put back if any rename fails; deleted only once every clip is in."""
    aside: list[tuple[Path, Path]] = []
    done: list[Path] = []
    try:
        for tmp, place in moves:
            if os.path.lexists(place):
                old = place.with_name(f".{place.name[:40]}.{tmp.name[-12:]}.old")
                place.rename(old)
                aside.append((old, place))
        for tmp, place in moves:
            tmp.rename(place)
            done.append(place)
    except OSError as exc:
        for place in done:
            shutil.rmtree(place, ignore_errors=True)
        for old, place in aside:
            old.rename(place)
        raise UserError(f"--out {moves[0][1].parent}: cannot put the clip folders in place: "
                        f"{exc.strerror or exc}") from None
    for old, _ in aside:
        shutil.rmtree(old, ignore_errors=True)


__all__ = ["MARKER", "checks", "folder_name", "write_clip", "write_clips", "write_imported"]
