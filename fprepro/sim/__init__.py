"""The simulated world (paper IV; stand-in for Habitat + HM3D).

- :mod:`fprepro.sim.config` -- ``environment/*.toml``: robot, LiDAR, odometry noise, scene catalogue.
- :mod:`fprepro.sim.world` -- pybullet DIRECT world from a floorplan at its true scale, with clutter.
- :mod:`fprepro.sim.robot` -- kinematic base, collision checking, alpha-model odometry.
- :mod:`fprepro.sim.lidar` -- VLP-16-like LiDAR through ``rayTestBatch``.
- :mod:`fprepro.sim.simulation` -- observations for the robot, ground truth for the evaluator.
The evaluator's comparison of perception with the floorplan lives in :mod:`fprepro.eval.perception`.
"""
