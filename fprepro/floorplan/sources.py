"""One floorplan argument for every command: a file, a shipped map name, or a generated plan.

``open_floorplan(source)`` accepts

- ``hm3d_1`` ... ``hm3d_9`` or ``hm3d:hm3d_N`` -- ir-sim's HM3D-derived maps (hatching filled);
- ``generated:SEED`` -- a plan of :mod:`fprepro.floorplan.generator` (its parameters drawn from the
  seed), or ``generated:SEED,name=value,...`` with :class:`~fprepro.floorplan.generator.PlanSpec`
  fields set (pixels; e.g. ``generated:7,height=187,width=310,rooms=5,outside=10``);
- anything else -- an image file (any OpenCV-readable file, free space bright), relative to
  ``base`` when given and the file is not found as written, cleaned up for the things real plans
  draw (:mod:`fprepro.floorplan.cleanup`), or read as a line drawing when its walls are double lines
  (:mod:`fprepro.floorplan.line_drawing`; ``line:PATH`` / ``solid:PATH`` force either reader);
  ``raw:PATH`` reads it as it is.

A file that exists wins over a map name, so a user's ``hm3d_1`` file is read as a file.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from fprepro.errors import FpreproError
from fprepro.floorplan.generator import PlanSpec, generated_plans
from fprepro.floorplan.hm3d import HM3D_SCENES, load_hm3d
from fprepro.floorplan.io import Floorplan, load_floorplan
from fprepro.floorplan.line_drawing import READERS

SOURCE_HELP = ("floorplan image (free space bright), hm3d_1 ... hm3d_9 for ir-sim's HM3D-derived maps, "
               "or generated:SEED")


def _generated_args(arg: str) -> tuple[int, dict]:
    """``SEED[,name=value...]`` -> (seed, PlanSpec overrides), every value an integer (booleans 0/1)."""
    head, *rest = arg.split(",")
    try:
        seed = int(head)
    except ValueError:
        raise FpreproError(f"generated:SEED needs an integer seed, got {head!r}") from None
    fields = {f.name: f.type for f in dataclasses.fields(PlanSpec)}
    overrides = {}
    for item in rest:
        name, _, value = item.partition("=")
        if name not in fields or name == "seed":
            raise FpreproError(f"generated: unknown plan parameter {name!r}; use {', '.join(f for f in fields if f != 'seed')}")
        try:
            overrides[name] = bool(int(value)) if fields[name] in (bool, "bool") else int(value)
        except ValueError:
            raise FpreproError(f"generated: {name} needs an integer, got {value!r}") from None
    return seed, overrides


RAW = "raw:"        # a source prefix: the image file as it is, without the clean-up


READER_PREFIXES = {"line:": "line", "solid:": "solid"}     # an image file read by the reader named


def source_file(source: str) -> str:
    """``source`` without its ``raw:`` / ``line:`` / ``solid:`` prefix."""
    for prefix in (RAW, *READER_PREFIXES):
        if str(source).startswith(prefix):
            return str(source)[len(prefix):]
    return str(source)


READER_HELP = ("how an image file is read: solid walls (fprepro.floorplan.cleanup), line drawings with double-line "
               "walls (fprepro.floorplan.line_drawing), or auto (default: by its paired-stroke share)")


def add_reader_argument(parser) -> None:
    """``--reader auto|solid|line`` (the line-drawing reader's choice), for every command that reads a plan."""
    parser.add_argument("--reader", choices=READERS, default="auto", help=READER_HELP)


def reader_source(path: str, cleanup: bool = True, reader: str = "auto") -> str:
    """The source naming ``path`` read as asked: ``raw:`` without the clean-up, ``line:`` / ``solid:`` with
    a reader forced, the path itself where the reader is chosen automatically."""
    if reader not in READERS:
        raise FpreproError(f"unknown reader {reader!r}; use {', '.join(READERS)}")
    if not cleanup:
        if reader != "auto":
            raise FpreproError("--no-cleanup reads the image as it is; it takes no --reader")
        return RAW + str(path)
    return str(path) if reader == "auto" else f"{reader}:{path}"


def open_floorplan(source: str, threshold: float | None = None, base: Path | str | None = None) -> Floorplan:
    """The floorplan ``source`` names (see the module docstring); ``threshold`` applies to image files only."""
    source = str(source)
    cleanup = not source.startswith(RAW)
    reader = next((r for p, r in READER_PREFIXES.items() if source.startswith(p)), "auto")
    source = source_file(source)
    if Path(source).exists():
        return load_floorplan(source, threshold, cleanup, reader)
    kind, _, arg = source.partition(":")
    name = arg if kind == "hm3d" and arg else source
    if name in HM3D_SCENES or (kind == "generated" and arg):
        if threshold is not None:
            raise FpreproError(f"--threshold does not apply to {source} (a shipped map, already binary)")
        if kind == "generated":
            seed, overrides = _generated_args(arg)
            return generated_plans([seed], **overrides)[0]
        return load_hm3d(name)
    if base is not None and (Path(base) / source).exists():
        return load_floorplan(Path(base) / source, threshold, cleanup, reader)
    return load_floorplan(source, threshold, cleanup, reader)


def add_world_arguments(parser, scene_help: str, generated: str) -> None:
    """``--scene NAME | --floorplan IMAGE`` (one of them) and ``--meters-per-pixel S``, for the commands that
    drive a robot in a world; ``generated`` says what is made up for a user's floorplan."""
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--scene", help=scene_help)
    where.add_argument("--floorplan", metavar="IMAGE", help=f"{SOURCE_HELP}; {generated}")
    parser.add_argument("--meters-per-pixel", dest="sim_scale", type=float, metavar="S",
                        help="true scale of --floorplan (simulator and evaluator only)")


def check_world_arguments(args) -> None:
    """A user floorplan needs the world's true scale (for the simulator and the evaluator only)."""
    if args.floorplan and args.sim_scale is None:
        raise FpreproError("--floorplan needs --meters-per-pixel (the world's true scale, for the simulator)")
