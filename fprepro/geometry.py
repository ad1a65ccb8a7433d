"""Frames, units, poses and similarity transforms -- the one place for them.

Frames (``shared/DESIGN.md``):

- **Floorplan frame**: continuous pixel coordinates of the floorplan image,
  x = column, y = row; pixel ``(col, row)`` covers ``[col, col+1) x [row, row+1)``,
  its centre is ``(col + 0.5, row + 0.5)``.  Angles are measured from +x
  towards +y.
- **World frame**: metres, z up, the simulator's.  The world is the floorplan at
  its true scale ``s`` (metres per pixel): ``x_w = s * x_px``, ``y_w = s * y_px``.
  There is no reflection, so headings are the same number in both frames and a
  world scan and a floorplan scan share one handedness.

The true scale is known only to the simulator and the evaluator; robot-side code
uses :class:`Similarity2D` estimates instead (paper III-C.2: scale, rotation,
translation, one scale for x and y).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fprepro.errors import FpreproError


def wrap_angle(a):
    """Wrap angles (radians) to ``[-pi, pi)``."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def wrap_residual(a):
    """Wrap angle residuals (radians) to ``(-pi, pi]``: ``pi`` and ``-pi`` both map to ``pi``."""
    return np.pi - (np.pi - np.asarray(a, dtype=float)) % (2.0 * np.pi)


def step_turn(rot: float) -> float:
    """How much turn one rotation of an odometry step (``rot1`` or ``rot2`` of Probabilistic Robotics' model,
    in ``[-pi, pi]``) stands for, for its noise: a step backwards has ``rot1`` near ``+-pi``, a reversed step and
    not a half turn, so the smaller of ``|rot|`` and ``|rot - pi|`` (as ROS AMCL's DifferentialMotionModel).
    The simulator's odometry noise and the particle filter's motion model both use it."""
    return min(abs(rot), abs(float(wrap_residual(rot - np.pi))))


@dataclass(frozen=True)
class Pose2D:
    """A planar pose ``(x, y, theta)`` in one frame; units are the frame's."""

    x: float
    y: float
    theta: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y], dtype=float)

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta], dtype=float)


@dataclass(frozen=True)
class Similarity2D:
    """``p' = scale * R(rotation) @ p + translation`` (paper III-C.2)."""

    scale: float
    rotation: float
    translation: tuple[float, float] = (0.0, 0.0)

    def matrix(self) -> np.ndarray:
        c, s = np.cos(self.rotation), np.sin(self.rotation)
        tx, ty = self.translation
        return np.array([[self.scale * c, -self.scale * s, tx],
                         [self.scale * s, self.scale * c, ty],
                         [0.0, 0.0, 1.0]])

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform an ``(N, 2)`` array of points."""
        m = self.matrix()
        p = np.asarray(points, dtype=float)
        return p @ m[:2, :2].T + m[:2, 2]

    def apply_pose(self, pose: Pose2D) -> Pose2D:
        x, y = self.apply(np.array([[pose.x, pose.y]]))[0]
        return Pose2D(float(x), float(y), float(wrap_angle(pose.theta + self.rotation)))

    def inverse(self) -> "Similarity2D":
        inv_s = 1.0 / self.scale
        c, s = np.cos(-self.rotation), np.sin(-self.rotation)
        tx, ty = self.translation
        t = -inv_s * np.array([c * tx - s * ty, s * tx + c * ty])
        return Similarity2D(inv_s, float(-self.rotation), (float(t[0]), float(t[1])))

    def compose(self, other: "Similarity2D") -> "Similarity2D":
        """``self ∘ other``: apply ``other`` first."""
        m = self.matrix() @ other.matrix()
        scale = float(np.hypot(m[0, 0], m[1, 0]))
        return Similarity2D(scale, float(np.arctan2(m[1, 0], m[0, 0])), (float(m[0, 2]), float(m[1, 2])))

    @staticmethod
    def from_matrix(m: np.ndarray) -> "Similarity2D":
        """From a 2x3 (or 3x3) matrix of a similarity, e.g. OpenCV's estimateAffinePartial2D."""
        m = np.asarray(m, dtype=float)
        return Similarity2D(float(np.hypot(m[0, 0], m[1, 0])), float(np.arctan2(m[1, 0], m[0, 0])),
                            (float(m[0, 2]), float(m[1, 2])))


def check_scale(meters_per_pixel: float) -> float:
    """Validate a metres-per-pixel scale."""
    s = float(meters_per_pixel)
    if not np.isfinite(s) or s <= 0:
        raise FpreproError(f"metres per pixel must be a positive number, got {meters_per_pixel!r}")
    return s


def pixels_to_meters(points_px, meters_per_pixel: float) -> np.ndarray:
    """Floorplan-frame points (pixels) to world-frame points (metres)."""
    return np.asarray(points_px, dtype=float) * check_scale(meters_per_pixel)


def meters_to_pixels(points_m, meters_per_pixel: float) -> np.ndarray:
    """World-frame points (metres) to floorplan-frame points (pixels)."""
    return np.asarray(points_m, dtype=float) / check_scale(meters_per_pixel)


def pose_pixels_to_meters(pose: Pose2D, meters_per_pixel: float) -> Pose2D:
    s = check_scale(meters_per_pixel)
    return Pose2D(pose.x * s, pose.y * s, pose.theta)


def pose_meters_to_pixels(pose: Pose2D, meters_per_pixel: float) -> Pose2D:
    s = check_scale(meters_per_pixel)
    return Pose2D(pose.x / s, pose.y / s, pose.theta)


def compose_pose(pose: Pose2D, delta: Pose2D) -> Pose2D:
    """Pose composition ``pose ⊕ delta`` (a rigid motion is a :class:`Similarity2D` of scale 1)."""
    return Similarity2D(1.0, pose.theta, (pose.x, pose.y)).apply_pose(delta)


def relative_pose(a: Pose2D, b: Pose2D) -> Pose2D:
    """``a ⊖ b``: the motion ``d`` with ``b ⊕ d = a``."""
    return Similarity2D(1.0, b.theta, (b.x, b.y)).inverse().apply_pose(a)


def odometry_to_floorplan(odom_pose_m: Pose2D, floorplan_pose_px: Pose2D, pixels_per_meter: float) -> Similarity2D:
    """The similarity that maps odometry-frame metres to floorplan pixels, from the robot's pose in both
    frames at the same instant and the scale (the robot's estimate, or the evaluator's truth):
    ``p_fp = s R(theta_f - theta_o) p_odom + (t_fp - s R(theta_f - theta_o) t_odom)`` (paper III-D.2)."""
    s = float(pixels_per_meter)
    if not np.isfinite(s) or s <= 0:
        raise FpreproError(f"pixels per metre must be a positive number, got {pixels_per_meter!r}")
    rot = float(wrap_angle(floorplan_pose_px.theta - odom_pose_m.theta))
    c, si = np.cos(rot), np.sin(rot)
    t = np.array([floorplan_pose_px.x, floorplan_pose_px.y]) - s * np.array(
        [c * odom_pose_m.x - si * odom_pose_m.y, si * odom_pose_m.x + c * odom_pose_m.y])
    return Similarity2D(s, rot, (float(t[0]), float(t[1])))


@dataclass(frozen=True)
class FloorplanToWorld:
    """The affine map floorplan pixels -> world metres of an as-built world: ``x_w = sx * x_px``,
    ``y_w = sy * y_px`` (no rotation, no reflection, no offset).

    An exact extrusion has ``sx = sy = s``; a drawing whose X:Y ratio is off by ``delta`` has
    ``sx = s (1 + delta/2)``, ``sy = s (1 - delta/2)`` (:meth:`with_aspect_error`), so the mean scale
    ``(sx + sy) / 2`` stays ``s``.  Headings map as directions do: ``theta_w = atan2(sy sin theta_px,
    sx cos theta_px)`` (the identity when ``sx = sy``).  The evaluator's one place for world <-> floorplan
    conversions of points and poses (simulator side: the true scale is in it).
    """

    sx: float
    sy: float

    def __post_init__(self):
        check_scale(self.sx)
        check_scale(self.sy)

    @staticmethod
    def with_aspect_error(meters_per_pixel: float, aspect_error: float = 0.0) -> "FloorplanToWorld":
        """``sx = s (1 + delta/2)``, ``sy = s (1 - delta/2)``: the X:Y ratio off by about ``delta``, the mean ``s``."""
        s, d = check_scale(meters_per_pixel), float(aspect_error)
        if not np.isfinite(d) or abs(d) >= 1.0:
            raise FpreproError(f"aspect-ratio error must be a fraction in (-1, 1), got {aspect_error!r}")
        if d == 0.0:
            return FloorplanToWorld(s, s)
        return FloorplanToWorld(s * (1.0 + d / 2.0), s * (1.0 - d / 2.0))

    @property
    def mean_scale(self) -> float:
        """Metres per pixel averaged over x and y: the one "true scale" a similarity (one scale) can have."""
        return (self.sx + self.sy) / 2.0

    @property
    def aspect_error(self) -> float:
        return 2.0 * (self.sx - self.sy) / (self.sx + self.sy)

    def to_world_m(self, points_px) -> np.ndarray:
        """Floorplan-frame points ``(..., 2)`` (pixels) to world-frame points (metres)."""
        return np.asarray(points_px, dtype=float) * np.array([self.sx, self.sy])

    def to_floorplan_px(self, points_m) -> np.ndarray:
        """World-frame points ``(..., 2)`` (metres) to floorplan-frame points (pixels)."""
        return np.asarray(points_m, dtype=float) / np.array([self.sx, self.sy])

    def poses_to_world_m(self, poses_px) -> np.ndarray:
        """Poses ``(n, 3)`` (pixels, radians) in the floorplan frame to the world frame."""
        return self._poses(poses_px, self.to_world_m, self.sx, self.sy)

    def poses_to_floorplan_px(self, poses_m) -> np.ndarray:
        """Poses ``(n, 3)`` (metres, radians) in the world frame to the floorplan frame."""
        return self._poses(poses_m, self.to_floorplan_px, 1.0 / self.sx, 1.0 / self.sy)

    @staticmethod
    def _poses(poses, points, kx: float, ky: float) -> np.ndarray:
        p = np.array(poses, dtype=float).reshape(-1, 3)
        p[:, :2] = points(p[:, :2])
        if kx != ky:
            p[:, 2] = np.arctan2(ky * np.sin(p[:, 2]), kx * np.cos(p[:, 2]))
        return p

    def pose_to_world_m(self, pose: Pose2D) -> Pose2D:
        return Pose2D(*map(float, self.poses_to_world_m(pose.as_array())[0]))

    def pose_to_floorplan_px(self, pose: Pose2D) -> Pose2D:
        return Pose2D(*map(float, self.poses_to_floorplan_px(pose.as_array())[0]))
