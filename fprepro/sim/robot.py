"""The robot: a kinematic base with collision checking and noisy wheel odometry (paper IV).

Motion: a unicycle driven by ``(v, omega)`` for ``dt`` seconds, integrated
exactly along its arc and cut into sub-steps of at most ``max_step`` metres
(less than the body radius, so a thin wall cannot be jumped).  Each sub-step's
pose is checked against the walls and the clutter with pybullet's
``getClosestPoints`` for the body cylinder (from ``floor_clearance`` to
``height``).  A colliding sub-step slides along the obstacle when a projection
of it 30, 60 or 75 degrees to either side is free (Habitat's agents slide along
the navmesh the same way; the paper's navigation runs in Habitat); otherwise
the translation stops at the last free pose and the rest of the turn is made
on the spot.

Odometry: Probabilistic Robotics' ``sample_motion_model_odometry`` (Table 5.6)
applied to the true motion of each command::

    d_rot1  = atan2(dy, dx) - theta        d_trans = sqrt(dx^2 + dy^2)
    d_rot2  = dtheta - d_rot1
    ^d_rot1  = d_rot1  - N(0, a1 d_rot1^2 + a2 d_trans^2)
    ^d_trans = d_trans - N(0, a3 d_trans^2 + a4 (d_rot1^2 + d_rot2^2))
    ^d_rot2  = d_rot2  - N(0, a1 d_rot2^2 + a2 d_trans^2)

(the second argument of N is the variance).  The robot side sees only the noisy
increment; the true pose is ground truth for the evaluator.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from fprepro.geometry import Pose2D, compose_pose, relative_pose, step_turn, wrap_angle
from fprepro.sensors import OdometryIncrement, RobotSpec
from fprepro.sim.config import OdometryNoise
from fprepro.sim.world import World

CONTACT_MARGIN = 0.0
MIN_TRANS_FOR_HEADING = 1e-3
SLIDE_ANGLES = tuple(np.deg2rad([30.0, -30.0, 60.0, -60.0, 75.0, -75.0]))   # sliding along an obstacle (Robot._slide)


def arc(pose: Pose2D, v: float, omega: float, t: float) -> Pose2D:
    """The unicycle's pose after driving ``(v, omega)`` for ``t`` seconds from ``pose``."""
    th = pose.theta
    if abs(omega) < 1e-9:
        return Pose2D(float(pose.x + v * t * np.cos(th)), float(pose.y + v * t * np.sin(th)), float(th))
    r = v / omega
    th1 = th + omega * t
    return Pose2D(float(pose.x + r * (np.sin(th1) - np.sin(th))), float(pose.y - r * (np.cos(th1) - np.cos(th))),
                  float(wrap_angle(th1)))


def sample_odometry(true_delta: Pose2D, noise: OdometryNoise, rng: np.random.Generator) -> Pose2D:
    """A noisy version of a relative motion (in the start pose's frame), by the alpha model (Probabilistic
    Robotics, sample_motion_model_odometry).  The noise of each rotation scales with the turn it stands for
    (:func:`fprepro.geometry.step_turn`): without that, a step backwards (a stall recovery, a push off an
    obstacle) had ``rot1`` and ``rot2`` near ``+-pi`` and 0.7 rad (40 degrees) of heading noise in one frame at
    alpha1 = 0.05 -- traced on hm3d_1 with the estimated pose: the odometry heading 100 degrees off within ten
    frames in which the robot did not turn, and the egocentric map rotated under the robot.  Nor does a rotation
    stand for more turn than the step's heading change: a slide along an obstacle (:meth:`Robot._slide`,
    30-75 degrees off the heading, no turn) has ``rot1 = -rot2`` of up to 75 degrees, which the wheels never
    turned (a differential drive's encoders do not see a sideways slip); it took 19 degrees of heading noise
    in one frame.  For the 0.1 s arcs the robot drives, ``rot1 = rot2 = dtheta / 2``: unchanged."""
    dx, dy, dth = true_delta.x, true_delta.y, true_delta.theta
    trans = float(np.hypot(dx, dy))
    rot1 = float(np.arctan2(dy, dx)) if trans > MIN_TRANS_FOR_HEADING else 0.0
    rot2 = float(wrap_angle(dth - rot1))
    turn = abs(float(wrap_angle(dth)))
    r1, r2 = min(step_turn(rot1), turn), min(step_turn(rot2), turn)     # the turn the wheels made (docstring)
    a1, a2, a3, a4 = noise.alpha1, noise.alpha2, noise.alpha3, noise.alpha4
    n = rng.normal(size=3)
    rot1_h = rot1 - n[0] * np.sqrt(a1 * r1 ** 2 + a2 * trans ** 2)
    trans_h = trans - n[1] * np.sqrt(a3 * trans ** 2 + a4 * (r1 ** 2 + r2 ** 2))
    rot2_h = rot2 - n[2] * np.sqrt(a1 * r2 ** 2 + a2 * trans ** 2)
    return Pose2D(float(trans_h * np.cos(rot1_h)), float(trans_h * np.sin(rot1_h)),
                  float(wrap_angle(rot1_h + rot2_h)))


@dataclass(frozen=True)
class MoveResult:
    """What a command did: the fraction of the asked motion carried out and whether it hit something."""

    completed: float
    collided: bool


@dataclass
class Robot:
    """A kinematic base in a :class:`World`; ``pose`` (world metres) is ground truth."""

    world: World
    spec: RobotSpec
    pose: Pose2D
    noise: OdometryNoise = field(default_factory=OdometryNoise)
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    shape: int = field(init=False)
    _pending: Pose2D = field(init=False)

    def __post_init__(self):
        h = self.spec.height - self.spec.floor_clearance
        self.shape = self.world.client.createCollisionShape(pb.GEOM_CYLINDER, radius=self.spec.radius, height=h)
        self._pending = Pose2D(0.0, 0.0, 0.0)

    def collides(self, pose: Pose2D) -> bool:
        """Whether the body cylinder at ``pose`` touches a wall or a piece of clutter."""
        c = self.world.client
        zc = self.spec.floor_clearance + (self.spec.height - self.spec.floor_clearance) / 2
        pos = [pose.x, pose.y, zc]
        r = self.spec.radius
        near = c.getOverlappingObjects([pose.x - r, pose.y - r, self.spec.floor_clearance],
                                       [pose.x + r, pose.y + r, self.spec.height]) or []
        bodies = {b for b, _ in near} & set(self.world.obstacle_bodies)
        for body in bodies:
            pts = c.getClosestPoints(bodyA=body, bodyB=-1, distance=CONTACT_MARGIN, collisionShapeB=self.shape,
                                     collisionShapePositionB=pos)
            if pts:
                return True
        return False

    def move(self, v: float, omega: float, dt: float) -> MoveResult:
        """Drive ``(v, omega)`` for ``dt`` seconds in sub-steps.  A sub-step into an obstacle slides along it
        (:meth:`_slide`) when it can, as Habitat's agents do; otherwise the translation is refused and only
        the turn is made, on the spot (a cylinder's footprint does not change when it turns)."""
        steps = max(1, int(np.ceil(abs(v) * dt / self.spec.max_step)), int(np.ceil(abs(omega) * dt / 0.2)))
        pose, done, hit = self.pose, 0, False
        for _ in range(steps):
            nxt = arc(pose, v, omega, dt / steps)
            if self.collides(nxt):
                hit = True
                nxt = self._slide(pose, nxt)
                if nxt is None:
                    pose = Pose2D(pose.x, pose.y, wrap_angle(pose.theta + omega * dt * (steps - done) / steps))
                    break
            pose, done = nxt, done + 1
        self._pending = compose_pose(self._pending, relative_pose(pose, self.pose))
        self.pose = pose
        return MoveResult(done / steps, hit)

    def _slide(self, pose: Pose2D, blocked: Pose2D) -> Pose2D | None:
        """The blocked sub-step's displacement projected on directions 30, 60 and 75 degrees either side of
        it (lengths cos 30, cos 60, cos 75 of it): the first that is free, or None.  Head-on into a wall every
        projection still points into it, so the robot stops; at a glancing contact it slides along."""
        d = np.array([blocked.x - pose.x, blocked.y - pose.y])
        for a in SLIDE_ANGLES:
            c, s_ = np.cos(a), np.sin(a)
            u = np.array([c * d[0] - s_ * d[1], s_ * d[0] + c * d[1]]) * c     # rotated by a, scaled by cos a
            cand = Pose2D(float(pose.x + u[0]), float(pose.y + u[1]), blocked.theta)
            if not self.collides(cand):
                return cand
        return None

    def take_odometry(self) -> OdometryIncrement:
        """The noisy odometry increment of the motion since the last call (and reset it)."""
        inc = OdometryIncrement(sample_odometry(self._pending, self.noise, self.rng))
        self._pending = Pose2D(0.0, 0.0, 0.0)
        return inc
