"""Figures show the world the robot drove in: the furniture over the plan, as the evaluator's view (issue 19)."""
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.eval.figures import FURNITURE_LABEL, scene_furniture
from fprepro.floorplan.sources import open_floorplan
from fprepro.navigation.figures import draw_episodes
from fprepro.paths import REPO
from fprepro.plotting import EvaluatorOverlay
from fprepro.sim.config import load_environment
from fprepro.sim.world import build_world


def test_the_furniture_overlay_is_the_simulators_clutter():
    env = load_environment()
    sc = env.scene("hm3d_1")
    plan = open_floorplan(sc.source, base=REPO)
    overlay = scene_furniture("hm3d_1", env)
    with build_world(plan, sc.true_meters_per_pixel, sc.clutter, sc.wall_height, robot_radius=env.robot.radius) as w:
        truth = plan.free & ~w.free_with_clutter()
        assert len(w.clutter) > 0
    assert overlay.mask.shape == plan.shape and overlay.mask.any()
    assert np.array_equal(overlay.mask & plan.free, truth)
    assert overlay.label == FURNITURE_LABEL and "evaluator" in overlay.label


def test_a_figure_draws_the_overlay_on_its_cells_with_its_label():
    free = np.ones((60, 80), bool)
    mask = np.zeros_like(free)
    mask[20:30, 40:55] = True
    fig, ax = plt.subplots()
    draw_episodes(ax, free, {"ours": np.array([[5.0, 5.0], [70.0, 50.0]])}, (5, 5), (70, 50),
                  overlays=(EvaluatorOverlay(mask, "sofa (evaluator's view)"),))
    rgba = [im.get_array() for im in ax.get_images() if np.ndim(im.get_array()) == 3]
    assert len(rgba) == 1 and np.array_equal(np.asarray(rgba[0])[..., 3] > 0, mask)
    assert "sofa (evaluator's view)" in [t.get_text() for t in ax.get_legend().get_texts()]
    with pytest.raises(FpreproError, match="overlay"):
        draw_episodes(ax, free, {}, (5, 5), (70, 50), overlays=(EvaluatorOverlay(mask[:10], "wrong size"),))
    plt.close(fig)
