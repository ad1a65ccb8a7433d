"""Table II (paper IV-B.2): every localization method replays the same recorded runs; ATE and RPE.

Methods, all replaying one :class:`~fprepro.eval.recording.Recording`:

- ``ours`` -- :class:`fprepro.localization.localizer.ScalelessLocalizer` on the outer boundaries and the
  odometry; never told the scale; variants (:data:`OURS_VARIANTS`): the paper's filter, and the kit's
  with an outlier floor, gated sensor resetting and a scale gate, both on the robot's outer boundary (the
  kit's far-cluster median, :mod:`fprepro.perception.boundary`), and the kit's filter on the paper's
  outer boundary (the largest distance per angle, recorded beside it from the same LiDAR frames), so
  Table II shows what the boundary does to ATE and to the scale; retrieval + SIFT run once per frame
  and boundary (:meth:`SceneSetup.hypotheses`) and every filter variant and seed replays those fits;
- ``amcl`` -- AMCL as nav2 runs it (:mod:`fprepro.localization.amcl`) on the raw horizontal slice, its map
  the floorplan at a resolution of ``s x`` the true metres per pixel, ``s`` handed to it here (the
  paper's scaled and scaleless perturbations s = 1.0, 0.5, 2.0);
- ``li`` -- AMCL(s) plus the paper's simulation of Li et al.'s pose correction: an oracle (this module,
  evaluator side) hands AMCL the true pose when the robot comes within ``LI_RADIUS_M`` of an FTG
  junction (degree >= 3), once per visit, with ``LI_RESET_STD`` noise (both stated assumptions);
- ``amcl-clean`` -- a diagnostic, not a method: AMCL(s) on the floorplan's own virtual scan at the true
  pose instead of the raw slice (:func:`clutter_free_recording`), to measure what the furniture costs it.

Beyond the paper: ``start="global"`` (no initial pose) and kidnapped recordings
(``RouteSpec.kidnap_at_s``); the evaluator reports frames until the error stays below ``RECOVERY_M``.

All start from the true initial pose with the same small noise (``START_STD``), converted into each
method's frame.  Every method reports floorplan pixels; the evaluator converts them to world metres with
the recording's drawing -> world map (``TruthStream.frame``: the true scale, and in an as-built world its
aspect-ratio error; the local wall shifts are not part of it), and AMCL's "s = 1.0" is the mean of the x
and y scales.  ATE = RMSE of the position error, no alignment (the floorplan frame is the reference); RPE =
RMSE of the translation part of ``(Q_i^-1 Q_i+1)^-1 (P_i^-1 P_i+1)`` with one frame (0.1 s) between
i and i+1 (evo's definition, :mod:`fprepro.eval.trajectory`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace

import numpy as np

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan
from fprepro.floorplan.raycast import virtual_ranges
from fprepro.floorplan.sources import open_floorplan
from fprepro.geometry import Pose2D
from fprepro.eval.recording import Recording, RouteSpec, record_route
from fprepro.eval.trajectory import ate_rmse, rpe_rmse, write_tum
from fprepro.localization.amcl import Amcl, AmclConfig
from fprepro.localization.localizer import LocalizerConfig, PreparedFloorplan, ScalelessLocalizer
from fprepro.paths import DATA, REPO, write_table
from fprepro.sim.config import Environment, load_environment
from fprepro.stages import PoseHypothesis, SceneEncoder



@dataclass(frozen=True)
class OursVariant:
    """Ours as Table II runs it: the filter after SIFT, and which recorded outer boundary it localizes on."""

    filter: LocalizerConfig
    paper_boundary: bool = False       # the paper's largest distance per angle instead of the robot's estimator


OURS_VARIANTS = {"paper": OursVariant(LocalizerConfig.paper()), "kit": OursVariant(LocalizerConfig()),
                 "kit-paper-boundary": OursVariant(LocalizerConfig(), paper_boundary=True)}
START_STD = (0.10, 0.10, 0.05)        # m, m, rad: the same initial-pose noise for every method
LI_RADIUS_M = 0.5                     # Li et al.: correction within this distance of an FTG junction (assumption)
LI_RESET_STD = (0.05, 0.05, 0.02)     # m, m, rad: noise of the handed-over pose (assumption)
PROFILE_FRAMES = {"quick": 250, "full": 3000}
RECOVERY_M = 0.5                      # global start / kidnapping: recovered once the error stays below this
# (row, method, scale handed over, ours' variant, the paper's row it is compared with); the kit's own row last
TABLE2_ROWS = (("AMCL (s=1.0)", "amcl", 1.0, None, "AMCL (s=1.0)"), ("AMCL (s=0.5)", "amcl", 0.5, None, "AMCL (s=0.5)"),
               ("Li et al. (s=0.5)", "li", 0.5, None, "Li et al. (s=0.5)"),
               ("AMCL (s=2.0)", "amcl", 2.0, None, "AMCL (s=2.0)"), ("Li et al. (s=2.0)", "li", 2.0, None, "Li et al. (s=2.0)"),
               ("Ours (paper's filter)", "ours", None, "paper", "Ours"),
               ("Ours (kit filter, paper's outer boundary: max per angle)", "ours", None, "kit-paper-boundary", "Ours"),
               ("Ours (kit: outlier floor + sensor resetting)", "ours", None, "kit", "Ours"),
               ("AMCL (s=1.0), clutter-free laser [diagnostic]", "amcl-clean", 1.0, None, None))
# the diagnostic row: AMCL on the floorplan's own virtual scan at the true pose instead of the raw slice
# (an evaluator-side oracle laser that sees no furniture), to show what the furniture costs AMCL


@dataclass
class Episode:
    """One method on one recording: its trajectory (floorplan pixels) and the evaluator's metrics."""

    method: str
    scale_given: float | None
    estimates_px: np.ndarray               # (n, 3)
    scale_track: np.ndarray                # (n,) the method's metres-per-pixel (ours: estimate; AMCL: given)
    rec: Recording
    extra: dict = field(default_factory=dict)
    snapshots: dict = field(default_factory=dict)     # frame -> (particles (N, 3) px, hypotheses), ours only
    scale_rel_std_track: np.ndarray | None = None     # (n,) ours: the relative std of its scale estimate per frame

    def errors_m(self) -> np.ndarray:
        """Position error per frame (metres, the evaluator's)."""
        return np.hypot(*(self.estimates_m()[:, :2] - self.rec.truth.poses_m[:, :2]).T)

    def estimates_m(self) -> np.ndarray:
        return self.rec.truth.frame.poses_to_world_m(self.estimates_px)

    def summary(self) -> dict:
        est, truth = self.estimates_m(), self.rec.truth.poses_m
        err = self.errors_m()
        final_scale = self.scale_track[-1]
        extra = dict(self.extra)
        if self.rec.truth.kidnap_frame is not None:
            extra["kidnap_frame"] = self.rec.truth.kidnap_frame
            extra["recovered_after_frames"] = frames_to_recover(err, self.rec.truth.kidnap_frame)
        if self.extra.get("start") == "global":
            extra["converged_after_frames"] = frames_to_recover(err)
        return {"method": self.method, "frames": int(len(est)), "route_m": round(self.rec.route_m, 3),
                "ate_m": round(ate_rmse(est, truth), 4), "rpe_m": round(rpe_rmse(est, truth), 4),
                "final_error_m": round(float(err[-1]), 4),
                "scale_estimate": None if not np.isfinite(final_scale) else round(float(final_scale), 6),
                "scale_true": self.rec.truth.meters_per_pixel,
                "scale_building": round(self.rec.building_scale(), 6) if self.method == "ours" else None, **extra}

    def write_tum(self, path) -> None:
        write_tum(path, self.rec.robot.stamps, self.estimates_m())


def start_pose_m(rec: Recording, seed: int) -> Pose2D:
    """The true pose of the first frame with the shared initial noise (world metres)."""
    rng = np.random.default_rng([seed, 7])
    x, y, th = rec.truth.poses_m[0] + rng.normal(0.0, 1.0, 3) * np.array(START_STD)
    return Pose2D(float(x), float(y), float(th))


def frames_to_recover(error_m: np.ndarray, start: int = 0, tolerance_m: float = RECOVERY_M) -> int | None:
    """Frames from ``start`` until the position error stays below ``tolerance_m`` to the end (None: never)."""
    bad = np.flatnonzero(np.asarray(error_m)[start:] >= tolerance_m)
    if bad.size == 0:
        return 0
    return None if bad[-1] + 1 >= len(error_m) - start else int(bad[-1] + 1)


@dataclass
class SceneSetup:
    """A scene's recording and its prepared floorplan (shared by every method), and ours' hypotheses."""

    rec: Recording
    plan: Floorplan
    prepared: PreparedFloorplan
    _hypotheses: list | None = field(default=None, repr=False)         # on the robot's outer boundary
    _paper_hypotheses: list | None = field(default=None, repr=False)   # on the paper's (built when first asked)

    def hypotheses(self, encoder: SceneEncoder, paper_boundary: bool = False) -> list[list[PoseHypothesis]]:
        """III-C.1 + III-C.2 on every recorded outer boundary (the robot's, or with ``paper_boundary`` the
        paper's maximum), computed once (they do not depend on the filter, its seed or its start), so every
        filter variant and seed replays the same fits."""
        name = "_paper_hypotheses" if paper_boundary else "_hypotheses"
        if getattr(self, name) is None:
            loc = ScalelessLocalizer(self.prepared, encoder)
            outers = [self.rec.robot.outer_scan(i, paper_boundary) for i in range(len(self.rec.robot))]
            setattr(self, name, [loc.fit(o, r) for o, r in zip(outers, loc.retrieve_all(outers))])
        return getattr(self, name)


def setup_scene(spec: RouteSpec, encoder: SceneEncoder, config: LocalizerConfig = LocalizerConfig()) -> SceneSetup:
    plan = open_floorplan(spec.source, base=REPO)
    return SceneSetup(record_route(spec), plan, PreparedFloorplan.build(plan, encoder, config))


def replay_ours(setup: SceneSetup, encoder: SceneEncoder, seed: int = 0, start: str = "tracking",
                variant: str = "kit", snapshot_frames: tuple[int, ...] = (),
                filter_config: LocalizerConfig | None = None) -> Episode:
    """The paper's method on a recording (``start``: ``tracking`` from the noisy true pose, or ``global``;
    ``variant``: one of :data:`OURS_VARIANTS` (``paper``, ``kit``, ``kit-paper-boundary``), or
    ``filter_config``, a :class:`LocalizerConfig` whose filter and sensor model replace the variant's; the
    particles and hypotheses of ``snapshot_frames`` are kept for figures)."""
    if variant not in OURS_VARIANTS:
        raise FpreproError(f"unknown variant of ours {variant!r}; use one of {', '.join(OURS_VARIANTS)}")
    rec, v = setup.rec, OURS_VARIANTS[variant]
    loc = ScalelessLocalizer(setup.prepared, encoder, np.random.default_rng(seed),
                             filter_config=filter_config or v.filter)
    if start == "global":
        loc.start_global()
    else:
        # the evaluator converts the start into the floorplan frame
        loc.start_tracking(rec.truth.frame.pose_to_floorplan_px(start_pose_m(rec, seed)))
    poses, scales, scale_std, accepted, snaps = [], [], [], 0, {}
    for i, hyps in enumerate(setup.hypotheses(encoder, v.paper_boundary)):
        out = loc.filter_step(hyps, rec.robot.increment(i), rec.robot.outer_scan(i, v.paper_boundary))
        if i in snapshot_frames:
            snaps[i] = (loc.pf.particles.copy(), list(hyps))
        poses.append(out.pose.as_array())
        scales.append(np.nan if out.estimated_m_per_px is None else out.estimated_m_per_px)
        scale_std.append(np.nan if out.scale_rel_std is None else out.scale_rel_std)
        accepted += bool(hyps)
    return Episode("ours", None, np.array(poses), np.array(scales), rec,
                   {"variant": variant, "start": start, "frames_with_fit": accepted,
                    "scale_rel_std": loc.scale.relative_std}, snaps, np.array(scale_std))


def clutter_free_recording(rec: Recording, plan: Floorplan) -> Recording:
    """The recording with every raw slice replaced by the floorplan's virtual scan at the true pose (an
    evaluator-side oracle laser that sees the walls and nothing else): what AMCL would do without furniture."""
    mpp = rec.truth.meters_per_pixel
    r, px = rec.robot, rec.truth.poses_px()
    clean = virtual_ranges(plan.free, px[:, :2], beams=r.slice.shape[1],
                           max_range=r.max_range / mpp, headings=px[:, 2]) * mpp
    robot = replace(r, slice=clean.astype(np.float32), slice_hit=clean < 0.999 * r.max_range)
    return replace(rec, robot=robot)


def junctions_px(prepared: PreparedFloorplan) -> np.ndarray:
    g = prepared.graph
    return np.array([[g.nodes[n]["x"], g.nodes[n]["y"]] for n in g.nodes if g.degree(n) >= 3]).reshape(-1, 2)


def replay_amcl(rec: Recording, plan: Floorplan, s: float, seed: int = 0, li_junctions_px: np.ndarray | None = None,
                config: AmclConfig = AmclConfig(), start: str = "tracking") -> Episode:
    """AMCL(s) on a recording; with ``li_junctions_px``, Li et al.'s oracle corrections at those junctions."""
    if not s > 0:
        raise FpreproError(f"the scale handed to AMCL must be positive, got {s}")
    true_mpp = rec.truth.meters_per_pixel
    res = s * true_mpp                              # the map resolution AMCL is told (the harness hands it over)
    amcl = Amcl(plan.free, res, config, np.random.default_rng(seed))
    if start == "global":
        amcl.init_global()
    else:
        amcl.init_pose(_map_pose(rec, start_pose_m(rec, seed), res))   # world metres -> AMCL's map frame
    rng = np.random.default_rng([seed, 11])
    inside, resets, poses = np.zeros(len(li_junctions_px) if li_junctions_px is not None else 0, bool), 0, []
    for i in range(len(rec.robot)):
        amcl.update(rec.robot.increment(i).delta, rec.robot.slice_scan(i))
        if li_junctions_px is not None and len(li_junctions_px):
            true = rec.truth.poses_m[i]
            near = np.hypot(*(rec.truth.frame.to_world_m(li_junctions_px) - true[:2]).T) <= LI_RADIUS_M
            if (near & ~inside).any():                # entered a junction's disc: one correction per visit
                noisy = true + rng.normal(0.0, 1.0, 3) * np.array(LI_RESET_STD)
                amcl.init_pose(_map_pose(rec, Pose2D(*noisy), res), std=LI_RESET_STD)
                resets += 1
            inside = near
        e = amcl.estimate()
        poses.append((e.x / res, e.y / res, e.theta))
    method = "amcl" if li_junctions_px is None else "li"
    extra = {"scale_given": s, "start": start,
             "recovery_alphas": [config.recovery_alpha_slow, config.recovery_alpha_fast]}
    if li_junctions_px is not None:
        extra["corrections"] = resets
    return Episode(method, s, np.array(poses), np.full(len(poses), res), rec, extra)


def _map_pose(rec: Recording, pose_m: Pose2D, res: float) -> Pose2D:
    """A world pose (metres) in AMCL's map frame: the drawing's pixels at ``res`` metres each."""
    px = rec.truth.frame.pose_to_floorplan_px(pose_m)
    return Pose2D(px.x * res, px.y * res, px.theta)


def scene_route(name: str, profile: str = "quick", seed: int = 0, env: Environment | None = None,
                kidnap_at_s: float | None = None) -> RouteSpec:
    """The declared localization route of a catalogue scene (its prefix in the quick profile), with the
    scene's odometry noise (``odometry_scale``: 3 for the office stand-in)."""
    env = env or load_environment()
    sc = env.scene(name)
    if len(sc.route) < 2:
        raise FpreproError(f"scene {name} declares no localization route (route = [[x, y], ...] in scenes.toml)")
    return RouteSpec(name, sc.source, sc.route, sc.true_meters_per_pixel, sc.clutter, seed,
                     PROFILE_FRAMES[profile], sc.wall_height, sc.odometry_scale, kidnap_at_s, sc.asbuilt)


def run_method(setup: SceneSetup, method: str, scale: float | None, encoder: SceneEncoder, seed: int = 0,
               start: str = "tracking", variant: str = "kit", amcl: AmclConfig = AmclConfig()) -> Episode:
    if method == "ours":
        return replay_ours(setup, encoder, seed, start, variant)
    if method in ("amcl", "li"):
        return replay_amcl(setup.rec, setup.plan, scale, seed, junctions_px(setup.prepared) if method == "li" else None,
                           amcl, start)
    if method == "amcl-clean":                  # evaluator-side diagnostic, not a method a robot could run
        return replay_amcl(clutter_free_recording(setup.rec, setup.plan), setup.plan, scale, seed, None, amcl, start)
    raise FpreproError(f"unknown method {method!r}; use ours, amcl or li")


def paper_table2() -> dict:
    return json.loads((DATA / "paper_table2.json").read_text())


def table2_markdown(table: dict) -> str:
    """Table II as Markdown: evaluation scenes, their average, then the stand-in columns (paper's in brackets)."""
    paper = paper_table2()
    cols = table["scenes"] + ["average"] + table.get("standins", []) + (["standin_average"] if table.get("standins") else [])
    head = "| method | " + " | ".join(f"{sc} ATE | {sc} RPE" for sc in cols) + " |"
    lines = [head, "|---" * (2 * len(cols) + 1) + "|"]
    paper_row = {row[0]: row[4] for row in TABLE2_ROWS}
    seeds = table["seeds"]
    for row, values in table["rows"].items():
        cells = []
        for sc in cols:
            p = paper["rows"].get(paper_row.get(row, row) or "", {}).get(paper["scene_map"].get(sc, sc), {})
            for k in ("ate_m", "rpe_m"):
                v = values[sc]
                std = v.get(k.replace("_m", "_std"))
                text = f"{v[k]:.3f}" + (f" ± {std:.3f}" if seeds > 1 and std is not None else "")
                cells.append(text + (f" ({p[k]:.3f})" if p.get(k) is not None else ""))
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"Kit's value (paper's value in brackets; ± the std over seeds). Profile {table['profile']}, "
                 f"{seeds} seed(s). {table['note']}. The office columns are a simulated stand-in for the paper's "
                 "real-world routes (a ~77.5 m² generated office, three times the odometry noise), not a "
                 "real robot.")
    lines += [""] + scale_error_lines(table.get("scale_error", {}))
    return "\n".join(lines)


def scale_error_lines(scale_error: dict) -> list[str]:
    """Ours' scale error at the end of each route beside the relative std the robot reported and the scale
    the building itself shows along the route (:meth:`~fprepro.eval.recording.Recording.building_scale`),
    all against the true (mean) scale (Markdown bullets, one per row of ours; the mean over seeds of each)."""
    def cell(v: dict) -> str:
        err = [e for e in v["error_pct"] if e is not None]
        std = [e for e in v["reported_std_pct"] if e is not None]
        built = [e for e in v.get("building_pct", []) if e is not None]
        where = f"; the building along the route {np.mean(built):+.2f} %" if built else ""
        return "no estimate" if not err else f"{np.mean(err):+.2f} % (reported ± {np.mean(std):.2f} %{where})"
    return [f"- {row}: scale error at the end of the route " + ", ".join(f"{sc} {cell(v)}" for sc, v in per_scene.items())
            for row, per_scene in scale_error.items()]


def write_table2(table: dict) -> tuple:
    return write_table("table2", table, table2_markdown(table))
