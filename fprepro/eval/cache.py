"""The on-disk cache (``FPREPRO_CACHE``, :func:`fprepro.paths.cache_dir`) kept bounded: its size, and a prune
of the entries no run of this checkout can read again.

Every versioned entry's file name is led by the version of the code that made it
(:func:`fprepro.paths.versioned_name`), and each kind of entry has its own version:

- ``prepared/``, ``fits/`` -- prepared floorplans (tens of MB each) and ours' per-frame fits
  (:meth:`fprepro.experiments.sweep.SetupCache._on_disk`): the kit's version, :func:`fprepro.paths.kit_version`;
- ``recordings/`` -- recorded routes (:func:`fprepro.eval.recording.record_route`): the version of the
  recording code, :func:`fprepro.eval.recording.recording_version` (a recording outlives edits elsewhere);
- ``retrieval/`` -- the encoder's training scans (:func:`fprepro.localization.dataset.build_dataset`):
  :func:`fprepro.localization.dataset.dataset_version`.

:func:`prune_cache` removes the entries of any other version, and those named before entries carried
their version (which no version of the code reads now).  It removes files only, never a folder, only
in those four folders and only files whose names it recognises (not a half-written ``.tmp`` file, not
the gallery's sheets, nothing it does not know); a folder that is a link, leading out of the cache, is
left alone.  An entry a running process of this version reads or writes is of the current version, so
it is kept; a process of another version that loses an entry builds it again.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from fprepro.eval.recording import recording_version
from fprepro.localization.dataset import dataset_version
from fprepro.paths import cache_dir, kit_version, name_version


@dataclass(frozen=True)
class CacheKind:
    """One folder of the cache: its entries' file suffix, the current version of the code that makes them, and
    the names its entries had before they carried their version."""

    folder: str
    suffix: str
    version: Callable[[], str]
    unversioned: re.Pattern


CACHE_KINDS = (
    CacheKind("prepared", ".pkl", kit_version, re.compile(r"[0-9a-f]{16}\.pkl")),
    CacheKind("fits", ".pkl", kit_version, re.compile(r"[0-9a-f]{16}\.pkl")),
    CacheKind("recordings", ".npz", recording_version, re.compile(r".+-[0-9a-f]{16}\.npz")),
    CacheKind("retrieval", ".npz", dataset_version, re.compile(r"scans-[0-9a-f]{16}\.npz")),
)


def stale(name: str, kind: CacheKind, current: str) -> bool:
    """Whether the file ``name`` of ``kind``'s folder is an entry no run of version ``current`` reads: another
    version's, or one named before entries carried their version (never a ``.tmp`` file being written)."""
    if not name.endswith(kind.suffix) or ".tmp" in name:
        return False
    version = name_version(name)
    return version != current if version is not None else bool(kind.unversioned.fullmatch(name))


def prune_cache(root: Path | str | None = None) -> tuple[int, int]:
    """Remove the cache's stale entries (:func:`stale`; ``root``: the cache, by default ``FPREPRO_CACHE``);
    returns (entries removed, bytes freed)."""
    root = Path(root) if root is not None else cache_dir()
    removed, freed = 0, 0
    for kind in CACHE_KINDS:
        folder = root / kind.folder
        if folder.is_symlink() or not folder.is_dir():
            continue
        current = kind.version()
        for entry in os.scandir(folder):
            if entry.is_file(follow_symlinks=False) and stale(entry.name, kind, current):
                try:
                    size = entry.stat(follow_symlinks=False).st_size
                    os.unlink(entry.path)
                except FileNotFoundError:          # removed meanwhile by another process's prune
                    continue
                removed, freed = removed + 1, freed + size
    return removed, freed


def cache_size(root: Path | str | None = None) -> int:
    """Bytes of every file under the cache (``root``, by default ``FPREPRO_CACHE``; links not followed)."""
    total = 0
    for folder, _, files in os.walk(root if root is not None else cache_dir()):
        for name in files:
            try:
                total += os.lstat(os.path.join(folder, name)).st_size
            except FileNotFoundError:              # removed while walking
                continue
    return total


def prune_report(root: Path | str | None = None) -> str:
    """:func:`prune_cache`, said in one line (the reproduce command prints it at its start)."""
    removed, freed = prune_cache(root)
    return f"cache {root or cache_dir()}: {removed} file(s) of other versions pruned, {freed / 1e6:.1f} MB freed"


def size_report(root: Path | str | None = None) -> str:
    """:func:`cache_size`, said in one line (the reproduce command prints it at its end)."""
    return f"cache {root or cache_dir()}: {cache_size(root) / 1e6:.1f} MB"
