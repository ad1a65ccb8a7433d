"""The two kernels of every compiled per-frame loop (the compiled robot step; DESIGN, "what a simulated second
costs"): ``numba``, the default, and ``numpy``, the reference each compiled loop is tested against.  One list
and one check for every stage that has both (perception, the filters, MPPI, grid A*, the virtual scans)."""
from __future__ import annotations

from fprepro.errors import FpreproError

KERNELS = ("numba", "numpy")


def check_kernel(kernel: str, what: str) -> str:
    """``kernel`` if it is one of :data:`KERNELS`, else one line saying so (``what``: whose kernel)."""
    if kernel not in KERNELS:
        raise FpreproError(f"unknown {what} kernel {kernel!r}; use one of {', '.join(KERNELS)}")
    return kernel
