"""The paper's pipeline (Fig. 1) as data: each stage, its paper section, its home in the kit, its notebook.

This table is the one place the stage list lives: Fig. 1 (:func:`draw_pipeline`),
notebook 00 and the README's table are made from it or checked against it
(``tests/test_architecture.py``).  A stage counts as *built* when its module
and its notebook exist in this checkout; Fig. 1 draws the others as not built.
"""
from __future__ import annotations

import importlib.util
from dataclasses import dataclass

from matplotlib.patches import FancyBboxPatch

from fprepro.paths import NOTEBOOKS


@dataclass(frozen=True)
class Stage:
    section: str
    name: str
    module: str          # the stage's home in the package
    notebook: str        # notebooks/<notebook>.ipynb

    @property
    def built(self) -> bool:
        """Whether the stage's module and notebook exist in this checkout."""
        try:
            found = importlib.util.find_spec(self.module) is not None
        except ModuleNotFoundError:
            found = False
        return found and (NOTEBOOKS / f"{self.notebook}.ipynb").exists()


PIPELINE = (
    Stage("III-A.1", "Floorplan Interpreter: GVD -> FTG", "fprepro.floorplan.ftg", "01_floorplan_gvd"),
    Stage("III-A.2", "virtual 360° scans at FTG nodes", "fprepro.floorplan.raycast", "02_scan_simulation"),
    Stage("III-B", "Perception: local map, waypoints, outer boundary", "fprepro.perception.pipeline",
          "03_perception"),
    Stage("III-C.1", "Localization: contrastive node retrieval", "fprepro.localization.retrieval",
          "04_contrastive_training"),
    Stage("III-C.2", "Localization: SIFT similarity pose", "fprepro.localization.sift_pose", "05_sift_pose"),
    Stage("III-C.3", "Localization: GPS-like particle filter -> Table II", "fprepro.localization.particle_filter",
          "06_particle_filter"),
    Stage("III-D", "Graph Builder: floorplan + waypoint layers", "fprepro.graph.hierarchical", "07_graph_builder"),
    Stage("III-E", "Navigation: weighted A*, replanning -> Table III", "fprepro.navigation.planner",
          "08_navigation"),
)


def built_stages() -> list[Stage]:
    return [st for st in PIPELINE if st.built]


def draw_pipeline(ax) -> None:
    """Fig. 1 as boxes and arrows, data flowing down the list; stages not built yet drawn dashed and grey."""
    n = len(PIPELINE)
    for i, st in enumerate(PIPELINE):
        y = n - 1 - i
        ok = st.built
        ax.add_patch(FancyBboxPatch((0.05, y + 0.15), 0.9, 0.7, boxstyle="round,pad=0.02",
                                    fc="#e8f0fb" if ok else "#f4f4f4", ec="#30507a" if ok else "#999999",
                                    ls="-" if ok else "--"))
        colour = "black" if ok else "#888888"
        ax.text(0.08, y + 0.62, f"{st.section}  {st.name}", fontsize=10, weight="bold", va="center", color=colour)
        where = f"{st.module}   ·   notebook {st.notebook}" if ok else "not built yet in this version of the kit"
        ax.text(0.08, y + 0.33, where, fontsize=8, va="center", color="#333" if ok else "#888888")
        if i < n - 1:
            ax.annotate("", (0.5, y + 0.12), (0.5, y - 0.12), arrowprops=dict(arrowstyle="<-", color="#30507a"))
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.1, n)
    ax.set_axis_off()
