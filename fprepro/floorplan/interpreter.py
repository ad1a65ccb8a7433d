"""The Floorplan Interpreter (paper III-A): image -> FTG with a virtual scan per node.

:func:`interpret` runs III-A.1 (binary plan -> GVD -> FTG) and III-A.2 (a
360° virtual scan at every FTG vertex), sharing one distance map between them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fprepro.floorplan.ftg import FTG, extract_ftg
from fprepro.floorplan.gvd import DistanceMap, brushfire_gvd
from fprepro.floorplan.io import Floorplan
from fprepro.floorplan.raycast import default_max_range, virtual_ranges
from fprepro.scan import DEFAULT_BEAMS, Scan
from fprepro.stages import GVDMethod


@dataclass(frozen=True)
class InterpreterConfig:
    """Parameters of the interpreter; lengths in floorplan pixels."""

    prune_radius: float | None = None   # None: 3 % of the larger image side
    beams: int = DEFAULT_BEAMS
    max_range: float | None = None      # None: the image diagonal
    gvd: GVDMethod = brushfire_gvd      # the GVD method (fprepro.stages.GVDMethod); the kit's by default


@dataclass
class Interpretation:
    floorplan: Floorplan
    ftg: FTG
    ranges: np.ndarray                  # (nodes, beams) virtual-scan ranges in pixels
    max_range: float

    @property
    def graph(self):
        return self.ftg.graph

    def scans(self) -> list[Scan]:
        return [Scan(r, self.max_range, "px") for r in self.ranges]


def interpret(plan: Floorplan, config: InterpreterConfig = InterpreterConfig()) -> Interpretation:
    """GVD, FTG and virtual scans of ``plan``."""
    dm = DistanceMap.from_free(plan.free)
    ftg = extract_ftg(plan.free, config.prune_radius, dm, gvd=config.gvd)
    max_range = default_max_range(plan.shape) if config.max_range is None else float(config.max_range)
    xy = ftg.node_xy()
    ranges = (virtual_ranges(plan.free, xy, config.beams, max_range, dm.distance)
              if len(xy) else np.zeros((0, config.beams)))
    return Interpretation(plan, ftg, ranges, max_range)
