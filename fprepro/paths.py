"""Where the kit reads and writes: repository, shipped data, results, cache.

- ``data/`` -- small shipped artifacts (trained encoder, the paper's numbers).
- ``results/`` (``FPREPRO_RESULTS``) -- executed notebooks, figures, tables; ignored by git.
- cache (``FPREPRO_CACHE``, default ``~/.cache/fprepro``) -- datasets and recordings keyed by a hash
  of their config *and* of the source code that produced them (:func:`code_version`), so a changed
  raycaster or generator never reuses stale data.
"""
from __future__ import annotations

import hashlib
import inspect
import fcntl
import json
import os
import re
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

from fprepro.errors import FpreproError

REPO = Path(__file__).resolve().parent.parent
DATA = REPO / "data"
ENVIRONMENT = REPO / "environment"
NOTEBOOKS = REPO / "notebooks"


def results_dir(*parts: str) -> Path:
    """A folder under ``results/`` (created)."""
    p = Path(os.environ.get("FPREPRO_RESULTS", REPO / "results")).joinpath(*parts)
    p.mkdir(parents=True, exist_ok=True)
    return p


def cache_dir(*parts: str) -> Path:
    """A folder under the cache (created)."""
    base = os.environ.get("FPREPRO_CACHE") or Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fprepro"
    p = Path(base).joinpath(*parts)
    p.mkdir(parents=True, exist_ok=True)
    return p


@contextmanager
def entry_lock(path: Path):
    """Hold the build of the cache entry ``path``: a process that finds the entry missing takes this lock (an
    ``fcntl`` lock on ``path.lock``), looks again, and builds only if it is still missing, so processes side by
    side (notebooks, Dask workers) that need the same entry build it once and the others read it."""
    with open(path.with_name(path.name + ".lock"), "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def versioned_name(version: str, rest: str) -> str:
    """A cache entry's file name, led by the version of the code that made it (:func:`kit_version` or a
    :func:`code_version`), so that :func:`fprepro.eval.cache.prune_cache` tells another version's entries."""
    return f"{version}-{rest}"


def name_version(name: str) -> str | None:
    """The version that leads a cache entry's file name (:func:`versioned_name`); None for any other name."""
    m = re.fullmatch(r"([0-9a-f]{16})-.+", name)
    return m.group(1) if m else None


def config_hash(config: dict) -> str:
    """A short stable hash of a JSON-serialisable config, for cache keys."""
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:16]


def profile(default: str = "quick") -> str:
    """The run profile, ``quick`` or ``full``, from ``FPREPRO_PROFILE``."""
    p = os.environ.get("FPREPRO_PROFILE", default)
    if p not in ("quick", "full"):
        raise FpreproError(f"FPREPRO_PROFILE must be 'quick' or 'full', got {p!r}")
    return p


def code_version(*sources: ModuleType | object) -> str:
    """A short hash of the source code of modules or functions (``inspect.getsource``), for cache keys.

    Editing any of them -- a student's change to the raycaster, the generator, the simulator --
    changes the key, so nothing cached from the old code is reused.
    """
    h = hashlib.sha256()
    for src in sources:
        h.update(getattr(src, "__qualname__", getattr(src, "__name__", repr(src))).encode())
        h.update(inspect.getsource(src).encode())
    return h.hexdigest()[:16]


def file_sha256(path: Path | str) -> str:
    """SHA-256 of a file (hex), read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def write_table(stem: str, table: dict, markdown: str) -> tuple[Path, Path]:
    """``results/tables/STEM_PROFILE.json`` (the table) and ``.md`` (its Markdown); returns both paths."""
    out = results_dir("tables")
    j, m = out / f"{stem}_{table['profile']}.json", out / f"{stem}_{table['profile']}.md"
    j.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    m.write_text(markdown + "\n")
    return j, m


def kit_version() -> str:
    """A short hash of everything that decides a result: the package's source, ``environment/`` (robot,
    sensors, scenes) and ``data/`` (the shipped encoder, the paper's numbers).  A stage or a result
    cached under it is redone after any edit to any of them."""
    h = hashlib.sha256()
    files = sorted((REPO / "fprepro").rglob("*.py")) + sorted(ENVIRONMENT.glob("*")) + sorted(DATA.glob("*"))
    for f in files:
        if f.is_file():
            h.update(str(f.relative_to(REPO)).encode())
            h.update(file_sha256(f).encode())
    return h.hexdigest()[:16]
