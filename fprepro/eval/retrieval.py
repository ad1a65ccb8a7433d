"""The evaluator's side of retrieval (paper IV-B.1, Fig. 10(b)): realistic observations at true poses.

Observations for Fig. 10 are what the robot would see: the outer boundary
(:func:`fprepro.perception.boundary.outer_boundary`, metres, sensor frame) of a
LiDAR frame taken in the cluttered pybullet world of a catalogue scene
(:func:`fprepro.sim.simulation.scene_simulation`) at seeded free poses with
random headings.  Only the evaluator knows those true poses (and the true
scale that puts them in the floorplan frame); the encoder sees the boundary
scan alone, in metres, at an unknown scale and heading.
"""
from __future__ import annotations

import numpy as np

from fprepro.scan import Scan


def world_observations(scene: str, n: int, seed: int = 0, beams: int = 360,
                       progress: bool = False) -> tuple[np.ndarray, list[Scan]]:
    """``(true_xy (n, 2) px, outer-boundary scans)`` at ``n`` seeded free poses of a catalogue scene."""
    from tqdm.auto import tqdm
    from fprepro.geometry import pose_pixels_to_meters
    from fprepro.perception.boundary import outer_boundary
    from fprepro.sim.config import load_environment
    from fprepro.sim.simulation import sample_free_poses, scene_simulation
    env = load_environment()
    rng = np.random.default_rng(seed)
    xy, scans = [], []
    with scene_simulation(scene, seed=seed, env=env) as sim:
        s = sim.world.meters_per_pixel
        for pose in tqdm(sample_free_poses(sim.world, env.robot.radius, n, rng), desc=f"{scene} observations",
                         disable=not progress, leave=False):
            sim.teleport(pose_pixels_to_meters(pose, s))
            cloud = sim.observe().cloud
            scans.append(outer_boundary(cloud, beams, env.perception.boundary_min_height,
                                        env.perception.boundary_max_height))
            xy.append((pose.x, pose.y))
    return np.array(xy, float), scans


def world_pair_similarities(plan, true_xy: np.ndarray, observations: list[Scan], encoder,
                            config=None) -> tuple[np.ndarray, np.ndarray]:
    """Fig. 10(a) with realistic observations: cosine similarities of positive and negative pairs.

    A pair ``(i, j)`` is the clean virtual scan at true position ``i`` (what a floorplan node
    would hold there) against the world observation taken at true position ``j``; its label is the
    IoU of the virtual scans at ``i`` and ``j`` in the plan frame (IV-B.1 thresholds, as in training).
    Returns ``(positive similarities, negative similarities)``; ``i = j`` pairs count as positives.
    """
    from fprepro.localization.dataset import DatasetConfig, scans_at
    config = config or DatasetConfig()
    ps = scans_at(plan, true_xy, config)
    labels = ps.labels(config)
    nodes = encoder.embed_scans([Scan(r, ps.max_range, "px") for r in ps.ranges])
    sim = nodes @ encoder.embed_scans(observations).T
    return sim[labels == 1], sim[labels == 0]


def observation_source() -> str:
    """``"world"`` when the pybullet world and the outer boundary are available, else ``"virtual"``."""
    try:
        import pybullet  # noqa: F401
        from fprepro.perception.boundary import outer_boundary  # noqa: F401
        from fprepro.sim.simulation import scene_simulation  # noqa: F401
    except ImportError:
        return "virtual"
    return "world"
