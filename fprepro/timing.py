"""Timing for the benchmarks (``python -m fprepro bench ...``): medians of repeats; the cores a run may fill.

The machines are noisy, so every benchmark reports medians, and times a peer
in the same run so that the ratio, not the absolute number, is what counts.
"""
from __future__ import annotations

import os
import time
from typing import Callable

import numpy as np

from fprepro.errors import FpreproError

WORKERS_ENV = "FPREPRO_WORKERS"      # the worker processes of a table or sweep not told a number


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 1) -> float:
    """Median wall-clock seconds of ``fn()`` over ``repeats`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(max(1, int(repeats))):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def cores() -> int:
    """The cores this process may run on (its CPU affinity; every core busy is the default of the sweeps and
    of ``reproduce``)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def default_workers() -> int:
    """One worker process per core (every core busy; ``--workers`` or ``workers=`` sets another number), or
    ``FPREPRO_WORKERS`` when set: ``bash run.sh test`` and a quick ``reproduce`` with notebooks side by side set
    1, as their own processes already fill the cores and a notebook's LocalCluster beside them would only add
    processes to start and set-ups to load."""
    value = os.environ.get(WORKERS_ENV, "").strip()
    if not value:
        return cores()
    if not value.isdigit() or int(value) < 1:
        raise FpreproError(f"{WORKERS_ENV} must be a whole number of worker processes (1 or more), got {value!r}; "
                           f"unset it for one per core")
    return int(value)


def threads_per_process() -> int:
    """The intra-op threads one process should use: ``OMP_NUM_THREADS`` when set (``reproduce`` with notebooks
    side by side and the test runner set it to 1), else every core."""
    value = os.environ.get("OMP_NUM_THREADS", "")
    return int(value) if value.isdigit() and int(value) > 0 else cores()
