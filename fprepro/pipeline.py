"""The paper's pipeline (Fig. 1) as data: each stage, its paper section, its home in the kit."""
from __future__ import annotations

from dataclasses import dataclass

from matplotlib.patches import FancyBboxPatch


@dataclass(frozen=True)
class Stage:
    section: str
    name: str
    package: str
    notebook: str


PIPELINE = (
    Stage("III-A.1", "Floorplan Interpreter: GVD -> FTG", "fprepro.floorplan", "01_floorplan_gvd"),
    Stage("III-A.2", "virtual 360° scans at FTG nodes", "fprepro.floorplan.raycast", "02_scan_simulation"),
    Stage("III-B", "Perception: local map, waypoints, outer boundary", "fprepro.perception", "03_perception"),
    Stage("III-C", "Localization: contrastive retrieval, SIFT, particle filter", "fprepro.localization", "04_contrastive_training"),
    Stage("III-D", "Graph Builder: floorplan + waypoint layers", "fprepro.graph", "07"),
    Stage("III-E", "Navigation: weighted A*, replanning", "fprepro.navigation", "08"),
)


def draw_pipeline(ax) -> None:
    """Fig. 1 as boxes and arrows, data flowing down the list."""
    n = len(PIPELINE)
    for i, st in enumerate(PIPELINE):
        y = n - 1 - i
        ax.add_patch(FancyBboxPatch((0.05, y + 0.15), 0.9, 0.7, boxstyle="round,pad=0.02",
                                    fc="#e8f0fb", ec="#30507a"))
        ax.text(0.08, y + 0.62, f"{st.section}  {st.name}", fontsize=10, weight="bold", va="center")
        ax.text(0.08, y + 0.33, f"{st.package}   ·   notebook {st.notebook}", fontsize=8, va="center", color="#333")
        if i < n - 1:
            ax.annotate("", (0.5, y + 0.12), (0.5, y - 0.12), arrowprops=dict(arrowstyle="<-", color="#30507a"))
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.1, n)
    ax.set_axis_off()
