"""MPPI local planner for a unicycle robot (paper III-E; the navigation experiments of IV-C).

Paper III-E hands the global path planned on the hierarchical graph to a low-level planner for
obstacle avoidance, and IV-C says which one: every compared method (ours, SLAM + A*, floorplan grid
+ A*, floorplan nodes only) follows its global path with the same Model Predictive Path Integral
(MPPI) controller [24].  This module is that shared local planner, in numpy.

One :meth:`Mppi.command` call (Williams et al., "Information theoretic MPC", 2017):

1. **Sample** ``K`` control sequences ``v_k = u + eps_k`` around the nominal sequence ``u``
   (``T`` steps of ``(v, omega)``), ``eps ~ N(0, diag(noise_v^2, noise_w^2))``, clipped to the
   limits (the clipped difference is the noise used below).  Sample 0 is the nominal itself.
2. **Roll out** the unicycle model from the current pose, for all samples at once (:func:`rollout`):
   ``x += v cos(theta) dt, y += v sin(theta) dt, theta += omega dt``.
3. **Score** each rollout ``S_k = path + progress + heading + obstacle + control``:

   - *path tracking* -- ``path_weight`` times the mean, over the ``T`` rolled-out states, of the
     distance to the nearest point of the global path densified to 5 cm (``scipy.spatial.cKDTree``);
   - *progress* -- ``progress_weight`` times the distance from the terminal state to the path point
     ``lookahead_m`` ahead (along the path) of the path point nearest the current pose, or to the
     path's end when that is closer;
   - *heading* -- ``heading_weight`` times the mean, over the states, of the angle between the heading
     and the bearing to that lookahead point (as nav2's path-angle critic).  Without it a robot facing
     away from its path has no reason to turn on the spot: a rotation without translation changes no
     other term, and every forward sample first moves away from the path, so MPPI stands still;
   - *obstacle* -- per state, ``collision_cost * (2 - d / robot_radius)`` where the clearance ``d``
     (distance to the nearest occupied cell, :class:`ObstacleField`) is below ``robot_radius`` (graded,
     so a robot already too close, e.g. by the map's cell rounding, still prefers the way out), ``obstacle_weight *
     (inflation_m - (d - robot_radius)) / inflation_m`` inside the inflation band, zero beyond;
     averaged over the ``T`` states (a single colliding state still costs ``collision_cost / T``,
     far above everything else);
   - *control* -- ``gamma * sum_t u_t^T Sigma^-1 eps_t``, the MPPI control (importance-sampling)
     term, summed over the steps.

   The path-tracking term pulls towards the global *path*, not only towards the goal: a cost on the
   distance to the goal alone stalls the robot in front of furniture that stands between it and the
   goal (every way round first increases the distance), while the global path already goes round it.
4. **Weight** ``w_k = exp(-(S_k - min S) / lambda)``, normalised (``lambda`` = ``temperature``), and
   **update** ``u <- u + sum_k w_k eps_k``.  As in nav2's MPPI controller, the control cost has its
   own weight ``gamma``, separate from the temperature ``lambda`` (in the original derivation both
   are ``lambda``), so the weights can be made sharp without the control term dominating the costs.
5. **Command** ``u_0`` (clipped), then **warm start**: shift ``u`` by one step (the last step is
   repeated) for the next call.

Smoothing (``smoothing``, kit; nav2's MPPI does the same): ``"savitzky-golay"`` passes the updated
sequence ``u``, with the last ``SG_WINDOW // 2`` commands sent before it, through a Savitzky-Golay filter
(a least-squares polynomial of order ``SG_ORDER`` over a window of ``SG_WINDOW`` steps, per control;
the end is padded with the last step) before step 5 (:func:`smoothed`).  The sampled noise makes the
weighted update jagged from step to step; the robot then turns left and right from frame to frame
(chatter), which costs time and, with the robot's own odometry, is rotation the odometry gets wrong
(its heading noise grows with the rotation, alpha1).  A polynomial of degree <= ``SG_ORDER`` passes
unchanged (but for the last ``SG_WINDOW // 2`` steps, where the padding is flat).  ``"none"`` (the default, as [24]): the sequence as updated.

Everything is vectorised over the samples (``kernel = "numpy"``, the reference) or scored in one compiled
pass (``kernel = "numba"``, the default: :mod:`fprepro.navigation.mppi_kernels`); no global state, every draw comes from the
``numpy.random.Generator`` given to :class:`Mppi`.  Units: metres, seconds, radians.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from fprepro.clearance import distance_to_occupied
from fprepro.errors import FpreproError
from fprepro.kernels import check_kernel
from fprepro.navigation.mppi_kernels import candidate_points, rollout_costs

OFF_GRID_DISTANCE = 10.0        # metres: the clearance of a point off the obstacle grid (treated as far)
PATH_SPACING = 0.05             # metres between the points of the densified global path
HEADING_NEAR_M = 0.3            # metres: within this of the lookahead point the heading term is 0
SMOOTHINGS = ("none", "savitzky-golay")
SG_WINDOW, SG_ORDER = 9, 2      # smoothing savitzky-golay: steps per window, polynomial order (nav2's window)


@dataclass(frozen=True)
class MppiConfig:
    """MPPI parameters (metres, seconds, radians); see the module docstring for the cost terms."""

    samples: int = 256              # K, sampled control sequences per command
    horizon: int = 25               # T, steps per rollout
    dt: float = 0.1                 # s per step
    temperature: float = 0.1        # lambda of the weights exp(-(S - min S) / lambda)
    gamma: float = 0.015            # weight of the control cost, separate from the temperature
    noise_v: float = 0.25           # m/s, standard deviation of the sampled linear velocity
    noise_w: float = 0.6            # rad/s, standard deviation of the sampled angular velocity
    v_max: float = 0.5              # m/s
    v_min: float = 0.0              # m/s (0: the robot never drives backwards)
    w_max: float = 1.2              # rad/s, |omega| <= w_max
    path_weight: float = 5.0        # per metre of mean distance to the global path
    progress_weight: float = 10.0   # per metre from the terminal state to the lookahead point
    heading_weight: float = 2.0     # per radian of mean heading error towards the lookahead point
    obstacle_weight: float = 5.0    # cost at the inner edge of the inflation band
    collision_cost: float = 1e4     # cost of a state closer than robot_radius to an obstacle
    inflation_m: float = 0.25       # width of the inflation band beyond robot_radius
    robot_radius: float = 0.2       # m
    lookahead_m: float = 1.0        # m along the path ahead of the pose's nearest path point
    kernel: str = "numba"           # the rollout scores: numba (fprepro.navigation.mppi_kernels) or the numpy reference
    smoothing: str = "none"         # the control sequence after each update: "none" ([24]) or "savitzky-golay" (kit)

    def __post_init__(self):
        checks = [
            ("samples", self.samples >= 1 and self.samples == int(self.samples), "an integer >= 1"),
            ("horizon", self.horizon >= 1 and self.horizon == int(self.horizon), "an integer >= 1"),
            ("dt", self.dt > 0, "> 0 seconds"),
            ("temperature", self.temperature > 0, "> 0"),
            ("gamma", self.gamma >= 0, ">= 0"),
            ("noise_v", self.noise_v >= 0, ">= 0 m/s"),
            ("noise_w", self.noise_w >= 0, ">= 0 rad/s"),
            ("v_min", self.v_min <= self.v_max, f"<= v_max ({self.v_max})"),
            ("w_max", self.w_max > 0, "> 0 rad/s"),
            ("path_weight", self.path_weight >= 0, ">= 0"),
            ("progress_weight", self.progress_weight >= 0, ">= 0"),
            ("heading_weight", self.heading_weight >= 0, ">= 0"),
            ("obstacle_weight", self.obstacle_weight >= 0, ">= 0"),
            ("collision_cost", self.collision_cost >= 0, ">= 0"),
            ("inflation_m", self.inflation_m > 0, "> 0 m"),
            ("robot_radius", self.robot_radius > 0, "> 0 m"),
            ("lookahead_m", self.lookahead_m >= 0, ">= 0 m"),
        ]
        check_kernel(self.kernel, "MPPI (robot.toml [mppi])")
        if self.smoothing not in SMOOTHINGS:
            raise FpreproError(f"MppiConfig.smoothing = {self.smoothing!r} is not allowed; it must be "
                               f"{' or '.join(SMOOTHINGS)}.")
        for name, ok, allowed in checks:
            value = getattr(self, name)
            if not np.isfinite(value) or not ok:
                raise FpreproError(f"MppiConfig.{name} = {value!r} is not allowed; it must be {allowed}.")

    @property
    def sigma(self) -> np.ndarray:
        """Standard deviations ``(noise_v, noise_w)`` of the sampled controls."""
        return np.array([self.noise_v, self.noise_w])


@dataclass
class ObstacleField:
    """Clearance (m) to the nearest occupied cell of a bool grid ``occupied[row, col]`` (row = y, col = x).

    ``origin`` is the ``(x, y)`` in metres of the lower corner of cell ``(0, 0)`` and ``cell`` the cell
    size in metres; cell ``(row, col)`` covers ``[ox + col*cell, ox + (col+1)*cell) x [oy + row*cell, ...)``.
    The clearance of a cell is ``distance_transform_edt(~occupied) * cell`` (cell centre to the nearest
    occupied cell's centre; 0 on occupied cells; :func:`fprepro.clearance.distance_to_occupied`,
    compiled unless ``kernel = "numpy"``); points off the grid are far (``OFF_GRID_DISTANCE``).
    """

    occupied: np.ndarray
    origin: tuple[float, float] = (0.0, 0.0)
    cell: float = 0.05
    kernel: str = "numba"
    clearance: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        occ = np.asarray(self.occupied)
        if occ.ndim != 2 or occ.size == 0 or occ.dtype != bool:
            raise FpreproError(f"ObstacleField.occupied must be a non-empty 2-D bool grid, got "
                               f"{occ.dtype} of shape {occ.shape}.")
        if not (np.isfinite(self.cell) and self.cell > 0):
            raise FpreproError(f"ObstacleField.cell = {self.cell!r} is not allowed; it must be > 0 metres.")
        self.occupied = occ
        self.origin = (float(self.origin[0]), float(self.origin[1]))
        if occ.any():
            self.clearance = distance_to_occupied(occ, self.kernel) * float(self.cell)
        else:
            self.clearance = np.full(occ.shape, OFF_GRID_DISTANCE)

    @classmethod
    def empty(cls) -> "ObstacleField":
        """A field with no obstacles: every point is far."""
        return cls(np.zeros((1, 1), dtype=bool))

    def distance(self, points) -> np.ndarray:
        """Clearance (m) at ``points`` (``(..., 2)`` metres, x then y), by nearest-cell lookup."""
        p = np.asarray(points, dtype=float)
        col = np.floor((p[..., 0] - self.origin[0]) / self.cell)
        row = np.floor((p[..., 1] - self.origin[1]) / self.cell)
        rows, cols = self.clearance.shape
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        r = np.where(inside, row, 0).astype(np.intp)
        c = np.where(inside, col, 0).astype(np.intp)
        return np.where(inside, self.clearance[r, c], OFF_GRID_DISTANCE)


def rollout(pose, controls, dt: float) -> np.ndarray:
    """Unicycle rollouts ``(K, T+1, 3)`` from ``pose`` ``(x, y, theta)`` under ``controls`` ``(K, T, 2)``.

    Explicit Euler: ``x += v cos(theta) dt, y += v sin(theta) dt, theta += omega dt`` (positions use the
    heading before the step); state 0 is ``pose``.  Vectorised with cumulative sums, no loop.
    """
    x0, y0, th0 = (float(a) for a in np.asarray(pose, dtype=float).reshape(3))
    u = np.asarray(controls, dtype=float)
    k, t = u.shape[0], u.shape[1]
    out = np.empty((k, t + 1, 3))
    out[:, 0] = (x0, y0, th0)
    out[:, 1:, 2] = th0 + dt * np.cumsum(u[:, :, 1], axis=1)
    heading = out[:, :-1, 2]
    step = u[:, :, 0] * dt
    out[:, 1:, 0] = x0 + np.cumsum(step * np.cos(heading), axis=1)
    out[:, 1:, 1] = y0 + np.cumsum(step * np.sin(heading), axis=1)
    return out


def densify(path, spacing: float = PATH_SPACING) -> tuple[np.ndarray, np.ndarray]:
    """The polyline ``path`` ``(n, 2)`` resampled to at most ``spacing`` apart (vertices kept), with
    the arc length of each point: ``(points (m, 2), s (m,))``."""
    p = np.asarray(path, dtype=float)
    keep = np.r_[True, np.any(np.diff(p, axis=0) != 0, axis=1)]
    p = p[keep]
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(p, axis=0).T))]
    if len(p) == 1:
        return p, s
    fine = np.unique(np.r_[np.linspace(0.0, s[-1], int(np.ceil(s[-1] / spacing)) + 1), s])
    return np.column_stack([np.interp(fine, s, p[:, 0]), np.interp(fine, s, p[:, 1])]), fine


def _check_path(path) -> np.ndarray:
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0 or not np.all(np.isfinite(p)):
        raise FpreproError(f"the MPPI path must be a non-empty (n, 2) array of finite metres, got shape "
                           f"{p.shape}.")
    return p


class _PathIndex:
    """A densified global path with its KD-tree and arc lengths (rebuilt only when the path changes)."""

    def __init__(self, path: np.ndarray):
        self.key = (path.shape, path.tobytes())
        self.points, self.s = densify(path)
        self.tree = cKDTree(self.points)

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance (m) from each point ``(..., 2)`` to the nearest densified path point."""
        d, _ = self.tree.query(xy.reshape(-1, 2))
        return d.reshape(xy.shape[:-1])

    def lookahead(self, xy, ahead: float) -> np.ndarray:
        """The path point ``ahead`` metres along the path from the point nearest ``xy`` (or the end)."""
        _, i = self.tree.query(np.asarray(xy, dtype=float))
        s = min(self.s[i] + ahead, self.s[-1])
        return np.array([np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])])


def smoothed(controls: np.ndarray, history: np.ndarray, window: int = SG_WINDOW, order: int = SG_ORDER) -> np.ndarray:
    """``controls`` ``(T, d)`` through a Savitzky-Golay filter along time, each column alone; ``history``
    ``(h, d)``: the controls sent just before (oldest first), the window's past where it reaches before step 0;
    steps beyond the end repeat the last.  Least squares on a centred window, as one correlation with
    ``scipy.signal.savgol_coeffs``."""
    u = np.asarray(controls, float)
    half = window // 2
    past = np.asarray(history, float).reshape(-1, u.shape[1])[-half:]
    past = np.vstack([np.repeat(u[:1] if not len(past) else past[:1], half - len(past), axis=0), past])
    padded = np.vstack([past, u, np.repeat(u[-1:], half, axis=0)])
    from scipy.signal import savgol_coeffs   # scipy.signal costs ~1 s to import; only the smoothing switch needs it
    c = savgol_coeffs(window, order, use="dot")
    idx = np.arange(len(u))[:, None] + np.arange(window)[None, :]
    return np.einsum("w,twd->td", c, padded[idx])


def _heading_error(states: np.ndarray, target: np.ndarray, near: float = HEADING_NEAR_M) -> np.ndarray:
    """``|theta - bearing to target|`` (rad, in [0, pi]) per state ``(..., 3)``; 0 within ``near`` m of the
    target, where the bearing is meaningless."""
    d = target - states[..., :2]
    err = np.abs(np.angle(np.exp(1j * (np.arctan2(d[..., 1], d[..., 0]) - states[..., 2]))))
    return np.where(np.hypot(d[..., 0], d[..., 1]) > near, err, 0.0)


class Mppi:
    """MPPI local planner following a global path; keeps its nominal sequence between calls."""

    def __init__(self, config: MppiConfig = MppiConfig(), rng: np.random.Generator | None = None):
        self.config = config
        self.rng = np.random.default_rng(0) if rng is None else rng
        self._path: _PathIndex | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the nominal sequence (all zeros: standing still) and the last rollouts."""
        self.nominal = np.zeros((self.config.horizon, 2))
        self.sent = np.zeros((0, 2))            # the last commands sent (smoothing's history), oldest first
        self.last_rollouts = np.empty((0, self.config.horizon + 1, 3))
        self.last_weights = np.empty(0)
        self.last_costs = np.empty(0)

    def command(self, pose, path, obstacles: ObstacleField | None = None) -> tuple[float, float]:
        """``(v, omega)`` for the robot at ``pose`` ``(x, y, theta)`` following ``path`` ``(n, 2)`` (metres)."""
        cfg = self.config
        pose = np.asarray(pose, dtype=float).reshape(3)
        index = self._index(_check_path(path))
        controls, eps = self._sample()
        states = rollout(pose, controls, cfg.dt)
        costs = self._costs(states, eps, index, index.lookahead(pose[:2], self.reach), obstacles)
        weights = np.exp(-(costs - costs.min()) / cfg.temperature)
        weights /= weights.sum()
        self.nominal = self._clip(self.nominal + np.tensordot(weights, eps, axes=1))
        if cfg.smoothing == "savitzky-golay":
            self.nominal = self._clip(smoothed(self.nominal, self.sent))
            self.sent = np.vstack([self.sent, self.nominal[:1]])[-(SG_WINDOW // 2):]
        self.last_rollouts, self.last_weights, self.last_costs = states, weights, costs
        v, w = self.nominal[0]
        self.nominal = np.vstack([self.nominal[1:], self.nominal[-1:]])
        return float(v), float(w)

    @property
    def reach(self) -> float:
        """How far along the path the progress target lies: ``lookahead_m``, but at least what the horizon
        covers at ``v_max``.  The progress cost pulls the *terminal* state onto that point, so the best
        speed is reach / (T dt): a shorter reach would cap the robot below ``v_max`` (1 m over a 2.5 s
        horizon: 0.4 m/s)."""
        cfg = self.config
        return max(cfg.lookahead_m, cfg.v_max * cfg.horizon * cfg.dt)

    def _index(self, path: np.ndarray) -> _PathIndex:
        if self._path is None or self._path.key != (path.shape, path.tobytes()):
            self._path = _PathIndex(path)
        return self._path

    def _clip(self, u: np.ndarray) -> np.ndarray:
        cfg = self.config
        lo, hi = np.array([cfg.v_min, -cfg.w_max]), np.array([cfg.v_max, cfg.w_max])
        return np.clip(u, lo, hi)

    def _sample(self) -> tuple[np.ndarray, np.ndarray]:
        """Clipped sampled controls ``(K, T, 2)`` and their noise about the nominal (sample 0: none)."""
        cfg = self.config
        eps = self.rng.standard_normal((cfg.samples, cfg.horizon, 2)) * cfg.sigma
        eps[0] = 0.0
        controls = self._clip(self.nominal + eps)
        return controls, controls - self.nominal

    def _costs(self, states, eps, index: _PathIndex, target, obstacles) -> np.ndarray:
        """Cost ``S_k`` of every rollout: path tracking + progress + heading + obstacle + control."""
        cfg = self.config
        if cfg.kernel == "numba":
            return self._compiled_costs(states, eps, index, target, obstacles)
        xy = states[:, 1:, :2]
        cost = cfg.path_weight * index.distance(xy).mean(axis=1)
        cost += cfg.progress_weight * np.hypot(*(xy[:, -1] - target).T)
        cost += cfg.heading_weight * _heading_error(states[:, 1:], target).mean(axis=1)
        if obstacles is not None:
            cost += self._obstacle_cost(obstacles.distance(xy)).mean(axis=1)
        inv_var = np.divide(1.0, cfg.sigma ** 2, out=np.zeros(2), where=cfg.sigma > 0)
        cost += cfg.gamma * np.einsum("td,ktd->k", self.nominal * inv_var, eps)
        return cost

    def _compiled_costs(self, states, eps, index: _PathIndex, target, obstacles) -> np.ndarray:
        """:meth:`_costs` in one numba pass (:func:`fprepro.navigation.mppi_kernels.rollout_costs`)."""
        cfg = self.config
        inv_var = np.divide(1.0, cfg.sigma ** 2, out=np.zeros(2), where=cfg.sigma > 0)
        if obstacles is None:
            clear, field = np.zeros((1, 1)), np.zeros(5)
        else:
            clear = obstacles.clearance
            field = np.array([obstacles.origin[0], obstacles.origin[1], obstacles.cell, OFF_GRID_DISTANCE, 1.0])
        weights = np.array([cfg.path_weight, cfg.progress_weight, cfg.heading_weight, cfg.obstacle_weight,
                            cfg.collision_cost, cfg.inflation_m, cfg.robot_radius, cfg.gamma])
        path = candidate_points(index.points, states[0, 0, :2], states[:, 1:, :2])
        return rollout_costs(states, eps, np.ascontiguousarray(self.nominal), inv_var, path,
                             np.asarray(target, float), np.ascontiguousarray(clear, float), field, weights, HEADING_NEAR_M)

    def _obstacle_cost(self, d: np.ndarray) -> np.ndarray:
        """Per-state obstacle cost from the clearance ``d`` (m)."""
        cfg = self.config
        band = cfg.obstacle_weight * (cfg.inflation_m - (d - cfg.robot_radius)) / cfg.inflation_m
        inflated = np.where(d < cfg.robot_radius + cfg.inflation_m, band, 0.0)
        deeper = cfg.collision_cost * (2.0 - np.maximum(d, 0.0) / cfg.robot_radius)   # 1x at contact, 2x at the centre
        return np.where(d < cfg.robot_radius, deeper, inflated)
