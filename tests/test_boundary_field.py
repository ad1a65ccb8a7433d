"""Known answers for the outer boundary on the plan's walls between fits (fprepro.localization.boundary_field)."""
from dataclasses import replace

import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D
from fprepro.localization.boundary_field import BoundaryField, BoundaryFieldConfig
from fprepro.localization.encoder import load_encoder
from fprepro.localization.localizer import LocalizerConfig, ScalelessLocalizer
from fprepro.localization.particle_filter import FilterConfig
from fprepro.stages import PoseHypothesis
from helpers import gen_1_setup


@pytest.fixture(scope="module")
def setup():
    return gen_1_setup()


def test_the_true_pose_lies_on_the_walls_better_than_a_shifted_one(setup):
    rec, free = setup.rec, setup.plan.free
    field = BoundaryField.from_free(free)
    ppm = 1.0 / rec.truth.meters_per_pixel                  # the evaluator's truth, to set the known answer
    truth = rec.truth.poses_px()
    for i in (5, 30, 55):
        outer = rec.robot.outer_scan(i)
        x, y, th = truth[i]
        off = 0.4 * ppm
        poses = np.array([[x, y, th], [x + off, y, th], [x, y - off, th], [x, y, th + 0.2]])
        w = field.log_weights(poses, outer, ppm)
        assert w[0] > w[1:].max(), (i, w)


def test_a_cloud_off_the_walls_without_fits_comes_back(setup):
    """Fits at the true pose and scale (an oracle, to set the known answer) on the first 10 frames, so the scale
    settles; then the cloud is moved 0.3 m off and no frame has a fit: the boundary field brings it back below
    0.12 m; the paper's filter (nothing between fits) stays off."""
    rec = setup.rec
    truth, mpp = rec.truth.poses_px(), rec.truth.meters_per_pixel
    rng = np.random.default_rng(7)
    fits = [[PoseHypothesis(Pose2D(*(truth[i] + rng.normal(0, [1.0, 1.0, 0.02]))), (1 / mpp) * (1 + rng.normal(0, 0.01)),
                            0.8)] for i in range(10)]
    errors = {}
    for boundary in ("likelihood-field", "none"):
        cfg = LocalizerConfig(filter=replace(FilterConfig(), boundary=boundary))
        loc = ScalelessLocalizer(setup.prepared, load_encoder(), np.random.default_rng(4), filter_config=cfg)
        loc.start_tracking(Pose2D(*truth[0]))
        for i in range(len(rec.robot)):
            if i == 10:
                loc.pf.particles[:, 0] += 0.3 / mpp
            out = loc.filter_step(fits[i] if i < 10 else [], rec.robot.increment(i), rec.robot.outer_scan(i))
        errors[boundary] = float(np.hypot(out.pose.x - truth[-1][0], out.pose.y - truth[-1][1]) * mpp)
    assert errors["likelihood-field"] < 0.12 and errors["none"] > 0.2, errors   # measured: 0.071 and 0.250 m


def test_bad_configs_and_inputs_are_refused():
    with pytest.raises(FpreproError, match="boundary must be one of"):
        FilterConfig(boundary="icp")
    with pytest.raises(FpreproError, match="max_beams"):
        BoundaryFieldConfig(max_beams=1)
    with pytest.raises(FpreproError, match="free and wall cells"):
        BoundaryField.from_free(np.ones((5, 5), bool))
    assert FilterConfig.paper().boundary == "none"
