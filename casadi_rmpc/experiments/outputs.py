"""A run's output folder: written atomically, locked while a run writes into it, and self-describing.

``RunFolder(path, scenario, seed, fast)`` is a context manager used by ``casadi-rmpc run``:

* it refuses a path that is a file or cannot be created, and a folder that another run is
  writing into right now (an exclusive lock on ``.lock``), with a ``RunFolderError``;
* it refuses a folder that holds another scenario's outputs unless ``force=True``;
* ``run.json`` says which scenario, seed, mode and package version wrote the folder and whether
  the run is ``running``, ``complete``, ``failed`` or ``interrupted``; a previous
  ``results.json`` is kept as ``results.previous.json`` until the new run completes, so an
  interrupted run never leaves an old result looking like the new one;
* ``write_json`` writes a temporary file and renames it into place.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import os
from pathlib import Path

from .._validate import writable_folder
from ..errors import RunFolderError

__all__ = ["RunFolder", "write_json", "check_writable", "now_iso"]


def check_writable(path: Path, what: str) -> None:
    """RunFolderError before any work when ``path`` (a folder, made if missing) cannot be written."""
    writable_folder(path, what)


def write_json(path, obj) -> Path:
    """json.dumps(obj) written to a temporary file in the same folder and renamed into place."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)
    return path


def now_iso() -> str:
    """The time as run.json records it (UTC, seconds)."""
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


class RunFolder:
    """See the module docstring."""

    def __init__(self, path, scenario: str, seed: int, fast: bool, force: bool = False):
        self.path = Path(path)
        self.scenario, self.seed, self.fast, self.force = scenario, int(seed), bool(fast), bool(force)
        self._lock = None
        self.record = {}

    def __enter__(self) -> "RunFolder":
        from .. import __version__

        if self.path.exists() and not self.path.is_dir():
            raise RunFolderError(f"--out {self.path} is a file, not a folder")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunFolderError(f"--out {self.path} cannot be created ({exc.strerror})") from None
        self._lock = open(self.path / ".lock", "w")
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock.close()
            raise RunFolderError(f"--out {self.path}: another run is writing into this folder") from None
        previous = self._read()
        if previous and previous.get("scenario") != self.scenario and not self.force:
            self._release()
            raise RunFolderError(f"--out {self.path} holds the outputs of {previous.get('scenario')!r}; use another "
                                 "folder or --force to mix them")
        results = self.path / "results.json"
        if results.exists():
            os.replace(results, self.path / "results.previous.json")
        self.record = {"scenario": self.scenario, "seed": self.seed, "fast": self.fast, "version": __version__,
                       "status": "running", "started": now_iso(), "pid": os.getpid()}
        write_json(self.path / "run.json", self.record)
        return self

    def complete(self, results: dict) -> Path:
        """Write results.json and mark the run complete."""
        out = write_json(self.path / "results.json", results)
        prev = self.path / "results.previous.json"
        if prev.exists():
            prev.unlink()
        self._finish("complete")
        return out

    def __exit__(self, exc_type, exc, tb):
        if self.record.get("status") == "running":
            status = "interrupted" if exc_type is not None and issubclass(exc_type, KeyboardInterrupt) else "failed"
            self._finish(status, f"{exc_type.__name__}: {exc}" if exc_type is not None else "")
        self._release()
        return False

    def _finish(self, status: str, error: str = "") -> None:
        self.record.update({"status": status, "finished": now_iso()})
        if error:
            self.record["error"] = error[:2000]
        write_json(self.path / "run.json", self.record)

    def _read(self) -> dict:
        try:
            return json.loads((self.path / "run.json").read_text())
        except (OSError, ValueError):
            return {}

    def _release(self) -> None:
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None
