"""DAQP's own C sources for the self-contained export, from its source distribution on PyPI.

The export (``codegen.export``) ships the solver it was tested with: DAQP 0.5.1 (D. Arnström,
MIT licence), the version whose headers and library the CasADi wheel carries and which the
real-time backend (``codegen.warm``) links. Its sources are not part of this repository; they
come from the sdist ``daqp-0.5.1.post1.tar.gz`` on PyPI, pinned by its SHA-256, fetched once
into a cache folder and copied into every export with DAQP's LICENSE.

Where they come from, first match wins:

1. ``$CASADI_RMPC_DAQP_SDIST``: a path to that tarball (an offline machine, a firmware team's
   mirror); its hash is checked like a download's;
2. the cache ``$XDG_CACHE_HOME/casadi_rmpc`` (default ``~/.cache/casadi_rmpc``);
3. the package index pip is configured with (``$PIP_INDEX_URL``, default PyPI's simple index).
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import tarfile
import tempfile
import urllib.request
from pathlib import Path

from ..errors import BackendError

__all__ = ["DAQP_VERSION", "DAQP_SDIST_SHA256", "daqp_sources", "DaqpSources", "user_cache_dir"]

DAQP_VERSION = "0.5.1.post1"
DAQP_SDIST = f"daqp-{DAQP_VERSION}.tar.gz"
DAQP_SDIST_SHA256 = "f314f7405fca36d74ac0ed0f2b289d9aa9f8c56768f3103bdc3459fde8b61f6c"
#: the solver's translation units the export compiles (bnb and the proximal solver are linked by
#: daqp_solve's dispatch; DAQP's Python and Julia bindings are not copied)
DAQP_C_FILES = ("api.c", "auxiliary.c", "bnb.c", "daqp.c", "daqp_prox.c", "factorization.c", "utils.c")


class DaqpSources:
    """An extracted, verified copy: ``src`` (the .c files), ``include`` (the headers), ``license``."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.src = self.root / "csrc" / "src"
        self.include = self.root / "csrc" / "include"
        self.license = self.root / "LICENSE"
        missing = [f for f in DAQP_C_FILES if not (self.src / f).exists()]
        if missing or not self.license.exists():
            raise BackendError(f"{self.root} is not DAQP {DAQP_VERSION}'s source tree (missing {missing or 'LICENSE'})")

    @property
    def headers(self) -> list[Path]:
        return sorted(self.include.glob("*.h"))

    @property
    def c_files(self) -> list[Path]:
        return [self.src / f for f in DAQP_C_FILES]


def user_cache_dir() -> Path:
    """The user's cache of this library: ``$XDG_CACHE_HOME/casadi_rmpc`` (default ``~/.cache``)."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "casadi_rmpc"


def _checked(data: bytes, origin: str) -> bytes:
    digest = hashlib.sha256(data).hexdigest()
    if digest != DAQP_SDIST_SHA256:
        raise BackendError(f"{origin}: SHA-256 {digest} is not that of {DAQP_SDIST} ({DAQP_SDIST_SHA256})")
    return data


def _download() -> bytes:
    index = os.environ.get("PIP_INDEX_URL", "https://pypi.org/simple").rstrip("/")
    page_url = f"{index}/daqp/"
    try:
        with urllib.request.urlopen(page_url, timeout=60) as page:
            html = page.read().decode("utf-8", "replace")
        links = re.findall(r'href="([^"]*' + re.escape(DAQP_SDIST) + r')(?:#[^"]*)?"', html)
        if not links:
            raise BackendError(f"{page_url} lists no {DAQP_SDIST}")
        url = urllib.request.urljoin(page_url, links[0])
        with urllib.request.urlopen(url, timeout=120) as fh:
            return _checked(fh.read(), url)
    except OSError as exc:  # URLError, timeouts
        raise BackendError(f"DAQP's sources could not be fetched from {page_url} ({exc}); download {DAQP_SDIST} "
                           "and point CASADI_RMPC_DAQP_SDIST at it") from exc


def _local_sdist(path: str) -> bytes:
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise BackendError(f"CASADI_RMPC_DAQP_SDIST={path}: cannot be read ({exc.strerror or exc}); point it at "
                           f"{DAQP_SDIST} or unset it to use the cache or PyPI") from None
    return _checked(data, f"CASADI_RMPC_DAQP_SDIST={path}")


def _extract(data: bytes, into: Path) -> None:
    top = f"daqp-{DAQP_VERSION}/"
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        for member in tar.getmembers():
            name = member.name
            if not member.isfile() or not name.startswith(top):
                continue
            rel = name[len(top):]
            if not (rel == "LICENSE" or rel.startswith("csrc/")) or ".." in Path(rel).parts:
                continue
            target = into / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(tar.extractfile(member).read())


def daqp_sources(cache: Path | None = None) -> DaqpSources:
    """DAQP's verified sources (see the module docstring); fetched and extracted at most once."""
    root = Path(cache) if cache is not None else user_cache_dir()
    folder = root / f"daqp-{DAQP_VERSION}"
    local = os.environ.get("CASADI_RMPC_DAQP_SDIST")
    data = _local_sdist(local) if local else None  # the variable wins: checked even when the cache exists
    if (folder / ".verified").exists():
        return DaqpSources(folder)  # the same verified bytes as the variable's tarball, if one is set
    if data is None:
        data = _download()
    root.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        staged = Path(tmp) / folder.name
        _extract(data, staged)
        DaqpSources(staged)  # complete?
        (staged / ".verified").write_text(DAQP_SDIST_SHA256 + "\n")
        if not (folder / ".verified").exists():
            if folder.exists():
                import shutil

                shutil.rmtree(folder)
            os.replace(staged, folder)
    return DaqpSources(folder)
