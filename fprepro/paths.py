"""Where the kit reads and writes: repository, shipped data, results, cache.

- ``data/`` -- small shipped artifacts (trained encoder, the paper's numbers).
- ``results/`` (``FPREPRO_RESULTS``) -- executed notebooks, figures, tables; ignored by git.
- cache (``FPREPRO_CACHE``, default ``~/.cache/fprepro``) -- datasets keyed by a config hash.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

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


def config_hash(config: dict) -> str:
    """A short stable hash of a JSON-serialisable config, for cache keys."""
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:16]


def profile(default: str = "quick") -> str:
    """The run profile, ``quick`` or ``full``, from ``FPREPRO_PROFILE``."""
    p = os.environ.get("FPREPRO_PROFILE", default)
    if p not in ("quick", "full"):
        from fprepro.errors import FpreproError
        raise FpreproError(f"FPREPRO_PROFILE must be 'quick' or 'full', got {p!r}")
    return p
