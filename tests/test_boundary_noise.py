"""The outer boundary under LiDAR range noise (paper III-B.2, Fig. 5; the kit's far-cluster median).

A VLP-16-like frame in an analytic box room (numpy ray-box intersection, no simulator): every ray's
range to the walls, floor or ceiling, plus Gaussian range noise.  The true outer boundary at beam ``i``
is the horizontal distance to the wall along the beam's angle.  Bounds are physical, not tuned: the
largest of ``n`` noisy wall returns lies ``sigma * E[max of n standard normals]`` beyond the wall (at
least 1.6 sigma for the >= 12 wall returns per beam here), the far-cluster median is unbiased.
"""
import dataclasses

import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.perception.boundary import outer_boundary, outer_boundary_of
from fprepro.perception.pipeline import Perception
from fprepro.sensors import LidarSpec, PerceptionSpec, PointCloud
from fprepro.sim.config import check_boundary, load_environment

ROOM = (-1.7, 4.3, -1.1, 2.9)        # x0, x1, y0, y1 (m): a 6 m x 4 m room, the sensor off-centre at the origin
HEIGHT, SENSOR = 2.6, 0.55           # wall height, sensor mount height (m)


def box_room_frame(spec: LidarSpec, sigma: float, seed: int = 0, heading: float = 0.3) -> PointCloud:
    """One frame of ``spec``'s rays in :data:`ROOM`, range noise ``sigma`` along each ray."""
    el = spec.elevations()
    az = 2 * np.pi * np.arange(spec.azimuth_steps) / spec.azimuth_steps
    ring, step = np.meshgrid(np.arange(spec.rings), np.arange(spec.azimuth_steps), indexing="ij")
    e, a = el[ring.ravel()], az[step.ravel()]
    d = np.stack([np.cos(e) * np.cos(a + heading), np.cos(e) * np.sin(a + heading), np.sin(e)], 1)
    x0, x1, y0, y1 = ROOM
    with np.errstate(divide="ignore"):
        t = np.stack([np.where(d[:, 0] > 0, x1, x0) / d[:, 0], np.where(d[:, 1] > 0, y1, y0) / d[:, 1],
                      np.where(d[:, 2] > 0, HEIGHT - SENSOR, -SENSOR) / d[:, 2]], 1)
    r = np.min(np.where(t > 0, t, np.inf), axis=1) + np.random.default_rng(seed).normal(0.0, sigma, len(d))
    local = d * r[:, None] @ np.array([[np.cos(heading), -np.sin(heading), 0],
                                        [np.sin(heading), np.cos(heading), 0], [0, 0, 1]])
    return PointCloud(local.astype(np.float32), ring.ravel(), step.ravel(), el, spec.azimuth_steps, SENSOR,
                      spec.max_range)


def true_boundary(beams: int, heading: float = 0.3) -> np.ndarray:
    """Horizontal distance to the room's walls along each beam's angle (sensor frame)."""
    a = 2 * np.pi * np.arange(beams) / beams + heading
    x0, x1, y0, y1 = ROOM
    with np.errstate(divide="ignore"):
        return np.minimum(np.where(np.cos(a) > 0, x1, x0) / np.cos(a), np.where(np.sin(a) > 0, y1, y0) / np.sin(a))


@pytest.fixture(scope="module")
def frame():
    env = load_environment()
    sigma = env.lidar.range_noise_sigma
    assert sigma > 0, "the kit's LiDAR has range noise"
    return box_room_frame(env.lidar, sigma), sigma, env.perception


def test_far_median_lies_on_the_wall_where_the_maximum_lies_beyond_it(frame):
    cloud, sigma, p = frame
    truth = true_boundary(p.beams)
    kit = outer_boundary(cloud, p.beams, p.boundary_min_height, p.boundary_max_height, "far-median")
    paper = outer_boundary(cloud, p.beams, p.boundary_min_height, p.boundary_max_height, "max")
    assert kit.hit.all() and paper.hit.all()
    err_kit, err_max = kit.ranges - truth, paper.ranges - truth
    # the maximum of >= 12 noisy returns: >= 1.6 sigma beyond the wall in the median beam
    assert np.median(err_max) > 1.5 * sigma
    # the far-cluster median: unbiased; per beam the median of >= 5 steps' medians of >= 7 returns, about
    # 1.25 * 1.25 sigma / sqrt(35) = 0.26 sigma of noise, so 95 % of the beams within 3 x that (the
    # rest: the beams across the room's corners, where the range jumps inside the bin)
    assert abs(np.mean(err_kit)) < 0.1 * sigma
    assert np.percentile(np.abs(err_kit), 95) < 0.75 * sigma
    # and so the room's size: the kit's within 0.2 %, the paper's a per cent or more larger than drawn
    assert abs(np.median(kit.ranges / truth) - 1) < 0.002 < 0.01 < np.median(paper.ranges / truth) - 1


def test_without_noise_the_far_median_is_the_range_at_the_beams_angle(frame):
    _, _, p = frame
    cloud = box_room_frame(load_environment().lidar, 0.0)
    truth = true_boundary(p.beams)
    err = {e: np.median(np.abs(outer_boundary(cloud, p.beams, p.boundary_min_height, p.boundary_max_height, e)
                               .ranges / truth - 1)) for e in ("far-median", "max")}
    # the median of the beam's five azimuth steps is its centre step's; the max takes the farthest step, up
    # to 0.4 deg off the beam's angle: tan(incidence) * 0.007, 1.2 % at 60 deg
    assert err["far-median"] < 1e-3 and err["far-median"] < err["max"] < 0.012


def test_the_config_switch_selects_the_papers_maximum(frame):
    cloud, _, p = frame
    paper_spec = dataclasses.replace(p, boundary_estimator="max")
    paper = outer_boundary(cloud, p.beams, p.boundary_min_height, p.boundary_max_height, "max")
    env = load_environment()
    per = Perception(paper_spec, env.robot)
    assert np.array_equal(per.boundaries(cloud)[0].ranges, paper.ranges)
    assert np.array_equal(outer_boundary_of(cloud, paper_spec).ranges, paper.ranges)
    assert not np.array_equal(outer_boundary_of(cloud, p).ranges, paper.ranges)
    assert p.boundary_estimator == "far-median", "the kit's default is the far-cluster median"


def test_bad_boundary_settings_are_refused(frame):
    _, _, p = frame
    lidar = load_environment().lidar
    with pytest.raises(FpreproError, match="boundary_estimator"):
        check_boundary(dataclasses.replace(p, boundary_estimator="mean"), lidar)
    with pytest.raises(FpreproError, match="widen it"):
        check_boundary(dataclasses.replace(p, boundary_far_window=lidar.range_noise_sigma), lidar)
    check_boundary(dataclasses.replace(p, boundary_estimator="max", boundary_far_window=0.01), lidar)
    with pytest.raises(FpreproError, match="unknown outer-boundary estimator"):
        outer_boundary(box_room_frame(lidar, 0.0), estimator="mean")
