"""Console helpers shared by the command line and the simulator."""
from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def quiet_fds(stdout: bool = True, stderr: bool = True):
    """Silence C-level prints on file descriptors 1 and/or 2 for a moment.

    pybullet announces its build time on import and ``argv[0]=`` on connect,
    straight to the C streams, past ``sys.stdout``; the CLI prints one JSON
    object, so those lines must not reach it.  Where the descriptors cannot be
    duplicated (an unusual embedding), nothing is silenced.
    """
    fds = [fd for fd, on in ((1, stdout), (2, stderr)) if on]
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(fd) for fd in fds]
    except (OSError, ValueError):
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(null, fd)
        yield
    finally:
        for fd, s in zip(fds, saved):
            os.dup2(s, fd)
            os.close(s)
        os.close(null)
