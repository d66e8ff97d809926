"""The folder an export writes into: what it may replace, and the stamp that proves it wrote it.

An export writes ``export.hash``: the first line is the digest of what it exported, the other
lines the files it wrote (relative paths). The rule of replacement, for ``export`` and
``export_rti`` alike:

* a missing or empty folder is written;
* a folder without the stamp is never touched, ``force`` or not: it is not ours;
* a stamped folder holding files the export did not write (a user's ``main.c``, ``src/``) is
  never replaced either; the build products of the export's own Makefile (objects, the example
  binaries, the static library) and a CMake ``build/`` folder are the export's;
* a stamped folder of the same digest is rewritten; of another digest only with ``force``.

The new folder is written beside the old one and renamed into place, so a failed export leaves
the old folder as it was.
"""

from __future__ import annotations

import fnmatch
import os
import re
import shutil
from pathlib import Path

from .._validate import writable_folder
from ..errors import ArtifactMismatchError

__all__ = ["STAMP", "claim_folder", "stamp_text", "replace_folder"]

STAMP = "export.hash"
_DIGEST = re.compile(r"^[0-9a-f]{16}$")
#: what the export's Makefile and a CMake build leave in its folder (``make clean``'s list)
_BUILD_PRODUCTS = ("*.o", "*.a", "*.su", "*.elf", "example", "example_counted", "example_single", "example.exe", "build",
                   "build/*")


def _stamp(folder: Path) -> tuple[str, list[str] | None] | None:
    """(digest, files or None for a stamp written before the file list) or None: not ours."""
    path = folder / STAMP
    if not path.is_file():
        return None
    lines = path.read_text(errors="replace").splitlines()
    if not lines or not _DIGEST.match(lines[0].strip()):
        return None
    return lines[0].strip(), [ln for ln in lines[1:] if ln] or None


def _foreign_files(folder: Path, written: list[str]) -> list[str]:
    mine = set(written) | {STAMP}
    foreign = []
    for path in sorted(folder.rglob("*")):
        rel = path.relative_to(folder).as_posix()
        if path.is_dir() or rel in mine or any(fnmatch.fnmatch(rel, pat) for pat in _BUILD_PRODUCTS):
            continue
        foreign.append(rel)
    return foreign


def claim_folder(out_dir, name: str, digest: str, force: bool) -> Path:
    """``out_dir/name`` checked for an export of ``digest`` (the rule of the module docstring);
    ArtifactMismatchError names why a folder is refused. ``out_dir`` is made and must be writable."""
    folder = writable_folder(out_dir, "export folder") / name
    if not folder.exists():
        return folder
    if not folder.is_dir():
        raise ArtifactMismatchError(f"{folder} is a file, not an export folder; choose another name or folder")
    if not any(folder.iterdir()):
        return folder
    stamp = _stamp(folder)
    if stamp is None:
        raise ArtifactMismatchError(
            f"{folder} exists and is not a casadi_rmpc export (it has no {STAMP} stamp); its files are left as they "
            "are, --force or not. Choose another folder (--out) or another name")
    old, written = stamp
    if written is not None:
        foreign = _foreign_files(folder, written)
        if foreign:
            shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
            raise ArtifactMismatchError(
                f"{folder} holds files the export did not write ({shown}); they are left as they are, --force or not. "
                "Move them out, or export to another folder")
    if old != digest and not force:
        raise ArtifactMismatchError(f"{folder} holds the export of another declaration (hash {old}, not {digest}); "
                                    "pass --force (force=True in Python) to replace it")
    return folder


def stamp_text(digest: str, folder: Path) -> str:
    """The stamp of a folder written under a temporary name: the digest and every file in it."""
    files = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
    return "\n".join([digest, *[f for f in files if f != STAMP]]) + "\n"


def replace_folder(tmp: Path, folder: Path, digest: str) -> Path:
    """Stamp ``tmp`` and move it to ``folder`` (which ``claim_folder`` accepted)."""
    (tmp / STAMP).write_text(stamp_text(digest, tmp))
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(tmp, folder)
    return folder
