"""Console helpers shared by the command line and the simulator."""
from __future__ import annotations

import contextlib
import json
import os
import sys
import time

from fprepro.errors import FpreproError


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


def run_table_command(args, make, markdown, write) -> int:
    """The ``table2`` / ``table3`` commands: ``make(profile, seeds, progress=)`` timed, written, printed
    (``--json``: one JSON object on stdout, progress on stderr)."""
    if args.seeds < 1:
        raise FpreproError(f"--seeds must be at least 1, got {args.seeds}")
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if args.json else print
    t0 = time.time()
    if args.workers is not None and args.workers < 1:
        raise FpreproError(f"--workers must be at least 1, got {args.workers}")
    table = make(args.profile, args.seeds, progress=log, workers=args.workers, scheduler=args.scheduler)
    table["seconds"] = round(time.time() - t0, 1)
    paths = write(table)
    if args.json:
        print(json.dumps(table))
    else:
        print(markdown(table))
        print(f"written to {paths[0]} and {paths[1]} in {table['seconds']:.0f} s")
    return 0


HEADLESS_ENV = "FPREPRO_HEADLESS"


def headless() -> bool:
    """Whether notebooks run headless (``python -m fprepro reproduce`` and the notebook tests set
    ``FPREPRO_HEADLESS=1``): live widgets are then skipped.  papermill can wait forever on a cell that
    opens an ``ipywidgets.interact`` (nteract/papermill#723; seen here twice, under load)."""
    return os.environ.get(HEADLESS_ENV) == "1"


def interact(function, **controls):
    """``ipywidgets.interact(function, **controls)`` in JupyterLab; nothing when :func:`headless` (the
    notebook calls ``function`` itself for the headless record)."""
    if headless():
        return None
    import ipywidgets   # notebook-only dependency, loaded when a widget is really shown
    return ipywidgets.interact(function, **controls)


def add_table_arguments(parser) -> None:
    """``--profile``, ``--seeds``, ``--workers``, ``--scheduler`` and ``--json`` of the table commands
    (:func:`run_table_command`; the episodes run as in ``python -m fprepro sweep``)."""
    parser.add_argument("--profile", choices=("quick", "full"), default="quick")
    parser.add_argument("--seeds", type=int, default=1, metavar="N",
                        help="seeds (SeedSequence(0).spawn(N)); the table reports mean ± std over them")
    parser.add_argument("--workers", type=int, default=None, metavar="W",
                        help="Dask LocalCluster worker processes (default: 1 for one seed, else 2)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run the episodes on an existing Dask cluster, e.g. tcp://host:8786")
    parser.add_argument("--json", action="store_true", help="print the table as one JSON object")
