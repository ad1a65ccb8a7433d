"""Command line of the kit: ``python -m fprepro COMMAND ...``.

The commands live in :mod:`fprepro.commands`, one module per stage (``add_commands(subparsers)``), the
benchmarks in :mod:`fprepro.commands.bench`, one module per target (``add_arguments(parser)`` and
``run(args) -> dict``); the robot-side stages hold no command-line code.
Bad input raises :class:`fprepro.errors.FpreproError`; the CLI prints its one
line and exits with status 2.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys

from fprepro.console import quiet_fds
from fprepro.errors import FpreproError

COMMAND_MODULES = (
    "fprepro.commands.interpret",
    "fprepro.commands.perceive",
    "fprepro.commands.localize",
    "fprepro.commands.navigate",
    "fprepro.commands.run",
    "fprepro.commands.sweep",
    "fprepro.commands.gallery",
    "fprepro.reproduce",
)
BENCH_TARGETS = ("interpreter", "perception", "retrieval", "localization", "navigation", "sim")
BENCH_MODULES = {target: f"fprepro.commands.bench.{target}" for target in BENCH_TARGETS}


def _optional_module(name: str):
    """Import a stage's module; a stage that is not built yet contributes nothing."""
    try:
        with quiet_fds():   # pybullet announces its build time on import
            return importlib.import_module(name)
    except ModuleNotFoundError as err:
        if err.name and name.startswith(err.name):
            return None
        raise


def _bench(args) -> int:
    mod = _optional_module(BENCH_MODULES[args.target])
    if mod is None:
        raise FpreproError(f"the {args.target} benchmark is not part of this version of the kit")
    result = mod.run(args)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>24}: {value}")
    return 0


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (what is wrong, where to look) and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole command line; the benchmarks' modules (which load the simulator) are imported only when
    ``argv`` asks for ``bench`` (``None``: build everything), so every other command and its errors start fast."""
    parser = OneLineParser(prog="python -m fprepro", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        mod = _optional_module(name)
        if mod is not None:
            mod.add_commands(sub)
    bench = sub.add_parser("bench", help="time a stage against a peer in the same run (medians)",
                           description="Benchmarks: our code and a peer timed in one run; medians of repeats.")
    bench_sub = bench.add_subparsers(dest="target", required=True, metavar="TARGET")
    for target, name in BENCH_MODULES.items():
        if argv is not None and argv[:1] != ["bench"]:
            break
        mod = _optional_module(name)
        if mod is None:
            continue
        p = bench_sub.add_parser(target, help=(mod.__doc__ or target).strip().splitlines()[0])
        p.add_argument("--json", action="store_true", help="print one JSON object")
        mod.add_arguments(p)
        p.set_defaults(func=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except FpreproError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
