"""Figures of paper III-C.3 and IV-B.2: Fig. 11 (trajectories over the plan), particle clouds, scale tracks;
and of the whole scaleless robot on one navigation route (:func:`draw_estimated_pose_route`).

Evaluator side: every figure here draws the true trajectory beside the estimates, so it lives in ``eval``.
Trajectories are drawn in floorplan pixels (x = column, y = row), as every method reports them.

The world the robot drove in is the plan *plus furniture*: :func:`furniture_overlay` (and
:func:`recording_furniture`, :func:`scene_furniture`) give the clutter footprints of a world as an
:class:`~fprepro.plotting.EvaluatorOverlay` in floorplan pixels, labelled as the evaluator's view, for every
figure that takes ``overlays`` (here, and the robot-side stages' figures, which never build one).
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from fprepro.errors import FpreproError
from fprepro.eval.localization import Episode
from fprepro.eval.recording import Recording
from fprepro.floorplan.sources import open_floorplan
from fprepro.paths import REPO
from fprepro.plotting import EvaluatorOverlay, plan_view
from fprepro.sim.config import ClutterSpec, Environment, load_environment
from fprepro.sim.world import clutter_mask, place_clutter

FURNITURE_LABEL = "furniture (evaluator's view, not in the floorplan)"

STYLES = {"AMCL (s=1.0)": ("tab:blue", "-"), "AMCL (s=0.5)": ("tab:orange", "-"), "Li et al. (s=0.5)": ("tab:brown", "-"),
          "AMCL (s=2.0)": ("tab:purple", "-"), "Li et al. (s=2.0)": ("tab:pink", "-"),
          "Ours (paper's filter)": ("darkred", "--"), "Ours (kit: outlier floor + sensor resetting)": ("tab:red", "-"),
          "Ours (kit filter, paper's outer boundary: max per angle)": ("salmon", "-."),
          "AMCL (s=1.0), clutter-free laser [diagnostic]": ("tab:cyan", ":")}


def _over_time(fig, ax, ylabel: str, title: str):
    """Finish a figure of something over a route's time: labels, title, legend."""
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def truth_px(ep: Episode) -> np.ndarray:
    return ep.rec.truth.poses_px()[:, :2]          # through the world's drawing <-> world map (as-built)


def furniture_overlay(free: np.ndarray, meters_per_pixel: float, clutter: ClutterSpec,
                      robot_radius: float) -> EvaluatorOverlay:
    """The footprints of the furniture the simulator places in ``free`` at its true scale (the same seeded
    placement as :func:`fprepro.sim.world.build_world`), as a mask in floorplan pixels."""
    pieces = place_clutter(free, meters_per_pixel, robot_radius, clutter)
    return EvaluatorOverlay(clutter_mask(pieces, meters_per_pixel, free.shape), FURNITURE_LABEL)


def recording_furniture(rec: Recording, env: Environment | None = None) -> EvaluatorOverlay:
    """The furniture of the world a recording was driven in."""
    env = env or load_environment()
    plan = open_floorplan(rec.spec.source, base=REPO)
    return furniture_overlay(plan.free, rec.spec.meters_per_pixel, rec.spec.clutter, env.robot.radius)


def scene_furniture(scene: str, env: Environment | None = None) -> EvaluatorOverlay:
    """The furniture of a catalogue scene's world (its declared clutter at its true scale)."""
    env = env or load_environment()
    sc = env.scene(scene)
    plan = open_floorplan(sc.source, base=REPO)
    return furniture_overlay(plan.free, sc.true_meters_per_pixel, sc.clutter, env.robot.radius)


def draw_trajectories(free: np.ndarray, episodes: dict[str, Episode], title: str = "",
                      overlays: tuple[EvaluatorOverlay, ...] = ()):
    """Fig. 11: every method's trajectory over the plan, the truth in black; circles start, crosses end."""
    first = next(iter(episodes.values()))
    truth = truth_px(first)
    fig, ax = plt.subplots(figsize=(9, 9.5))
    plan_view(ax, free, truth, overlays=overlays)
    ax.plot(*truth.T, "k-", lw=2.5, label="ground truth")
    ax.plot(*truth[0], "ko", ms=9)
    ax.plot(*truth[-1], "kX", ms=12)
    for label, ep in episodes.items():
        xy = ep.estimates_px[:, :2]
        c, ls = STYLES.get(label, (None, "-"))
        ax.plot(*xy.T, ls, lw=1.4, color=c, label=f"{label}: ATE {ep.summary()['ate_m']:.2f} m")
        ax.plot(*xy[-1], "X", ms=10, color=c)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2, fontsize=8, framealpha=0.9)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def draw_particles(free: np.ndarray, ep: Episode, title: str = "", overlays: tuple[EvaluatorOverlay, ...] = ()):
    """The particle cloud (grey), the accepted hypotheses (red) and the truth (green) at ours' snapshots."""
    frames = sorted(ep.snapshots)
    fig, axes = plt.subplots(1, len(frames), figsize=(4.2 * len(frames), 4.4))
    truth = truth_px(ep)
    for ax, f in zip(np.atleast_1d(axes), frames):
        particles, hyps = ep.snapshots[f]
        plan_view(ax, free, np.vstack([truth[f:f + 1], particles[:, :2]]), margin=30.0, overlays=overlays)
        ax.plot(*particles[:, :2].T, ".", ms=1.5, color="0.35", alpha=0.5)
        for h in hyps:
            ax.plot(h.pose.x, h.pose.y, "r+", ms=10, mew=2)
        ax.plot(*truth[f], "o", ms=8, mfc="none", mec="tab:green", mew=2)
        ax.set_title(f"frame {f}: {len(hyps)} accepted fit(s)", fontsize=9)
    if overlays:
        np.atleast_1d(axes)[0].legend(loc="upper left", fontsize=7, framealpha=0.9)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def draw_scale_tracks(episodes: dict[str, Episode], tolerance: float = 0.05):
    """The robot's scale estimate over time, relative to the truth it was never told, per scene."""
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for name, ep in episodes.items():
        rel = ep.scale_track / ep.rec.truth.meters_per_pixel
        ax.plot(ep.rec.robot.stamps, rel, label=f"{name}: end {100 * (rel[-1] - 1):+.1f} %")
    ax.axhline(1.0, color="k", lw=1)
    ax.axhspan(1 - tolerance, 1 + tolerance, color="tab:green", alpha=0.12, label=f"±{100 * tolerance:.0f} %")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("estimated / true m per px")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def draw_errors(episodes: dict[str, Episode], tolerance_m: float = 0.5, mark_frame: int | None = None,
                title: str = ""):
    """Position error over time per method (log scale), the recovery tolerance and an event (a kidnapping)."""
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for label, ep in episodes.items():
        ax.semilogy(ep.rec.robot.stamps, np.maximum(ep.errors_m(), 1e-3), label=label)
    ax.axhline(tolerance_m, color="k", ls="--", lw=1, label=f"{tolerance_m} m")
    if mark_frame is not None:
        first = next(iter(episodes.values()))
        ax.axvline(first.rec.robot.stamps[mark_frame], color="tab:red", lw=1, label="kidnapped")
    return _over_time(fig, ax, "position error (m)", title)


def draw_scale_sweep(table: dict):
    """Beyond the paper: ATE against the scale handed to AMCL (``s x`` the true one, log axis), error bars
    over seeds; ours, never told ``s``, as a flat line per scene (``sweep --experiment scale``)."""
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    s = np.array(table["scales"])
    for k, sc in enumerate(table["scenes"]):
        color = plt.cm.tab10(k)
        a = table["amcl"][sc]
        ax.errorbar(s, [a[repr(float(v))]["ate_m"] for v in s], [a[repr(float(v))]["ate_std"] for v in s], fmt="o-", color=color,
                    capsize=3, label=f"AMCL, {sc}")
        o = table["ours"][sc]
        ax.axhline(o["ate_m"], color=color, ls="--", lw=1.5, label=f"ours (never told s), {sc}: {o['ate_m']:.2f} m")
        ax.axhspan(o["ate_m"] - o["ate_std"], o["ate_m"] + o["ate_std"], color=color, alpha=0.12)
    ax.set_xscale("log")
    ax.minorticks_off()
    ax.set_xticks(s)
    ax.set_xticklabels([f"{v:g}" for v in s])
    ax.set_yscale("log")
    ax.set_xlabel("scale handed to AMCL (x the true metres per pixel)")
    ax.set_ylabel("ATE (m, log)")
    ax.set_title(f"ATE against the scale AMCL is given ({table['profile']} profile, {table['seeds']} seed(s))")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def draw_kidnap_recovery(table: dict):
    """Beyond the paper: seconds from the teleport until the error stays below 0.5 m, per method (mean ± std
    over the episodes that recovered; the bar's label says how many did)."""
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    labels = list(table["methods"])
    m = [table["methods"][k] for k in labels]
    t = [x["recovery_s"] if x["recovery_s"] is not None else 0.0 for x in m]
    e = [x["recovery_std_s"] or 0.0 for x in m]
    bars = ax.barh(range(len(labels)), t, xerr=e, color=["tab:red"] + ["tab:blue"] * (len(labels) - 1), capsize=3)
    for b, x, err in zip(bars, m, e):
        text = (f"{x['recovered']}/{x['episodes']} recovered" if x["recovered"] else
                f"never recovered (0/{x['episodes']})")
        ax.text(b.get_width() + err + 0.02 * max(max(t), 1.0), b.get_y() + b.get_height() / 2, text,
                va="center", fontsize=8)
    ax.set_yticks(range(len(labels)))
    ax.set_yticklabels(labels, fontsize=8)
    ax.set_xlabel("recovery time after the kidnapping (s)")
    ax.set_title(f"kidnapped at {table['kidnap_at_s']:g} s ({table['profile']} profile, {table['seeds']} seed(s))")
    fig.tight_layout()
    return fig


def draw_scale_uncertainty(ep: Episode, title: str = ""):
    """Beyond the paper: ours' scale estimate over a route as its error against the true scale (which the
    robot was never told), in per cent, with the uncertainty the robot reports (± its relative std)."""
    fig, ax = plt.subplots(figsize=(8, 3.6))
    t = ep.rec.robot.stamps - ep.rec.robot.stamps[0]
    err = 100.0 * (ep.scale_track / ep.rec.truth.meters_per_pixel - 1.0)
    rel = 100.0 * np.minimum(np.nan_to_num(ep.scale_rel_std_track, nan=np.inf), 0.5)
    ax.fill_between(t, err - rel, err + rel, color="tab:red", alpha=0.25, label="± the reported relative std")
    ax.plot(t, err, "-", color="tab:red", lw=1.5, label="ours: estimate")
    ax.axhline(0.0, color="k", ls="--", label="the true scale (never told to the robot)")
    settled = np.isfinite(err) & (t > 1.0)
    if settled.any():
        span = max(1.0, 1.5 * float(np.max(np.abs(err[settled]) + rel[settled])))
        ax.set_ylim(-span, span)
    return _over_time(fig, ax, "scale error (%)", title)


def draw_estimated_pose_route(free: np.ndarray, route, start_px, goal_px, title: str = "",
                              overlays: tuple[EvaluatorOverlay, ...] = ()):
    """What the robot did on one ``--pose estimated`` route (a :class:`fprepro.eval.navigation.RouteResult`
    with its :class:`~fprepro.eval.navigation.EstimatedPoseTrace`), four panels: (a) the true and the
    estimated trajectories over the plan, start (circle) and goal (star), the frame of the largest pose error
    marked; (b) the pose error against time, with the estimate's heading error and the raw odometry's
    heading drift; (c) the egocentric map at that frame, in its own frame (metres);
    (d) that map's occupied cells over the building, placed by the robot's estimate (red) and by the truth
    (blue): where they part, the pose was off; where even the blue smears the walls, the map itself is."""
    trace = route.estimated
    if trace is None:
        raise FpreproError("this route has no estimated-pose trace (it ran with the true pose)")
    truth, est, k = route.trajectory_px, trace.pose_px[:, :2], trace.worst_frame
    fig, axes = plt.subplots(1, 4, figsize=(20, 5.4))
    ax = axes[0]
    plan_view(ax, free, np.vstack([truth, np.asarray([start_px, goal_px], float)]), 40.0, overlays)
    ax.plot(*truth.T, "k-", lw=2, label="true")
    ax.plot(*est.T, "-", color="tab:red", lw=1.3, label="estimated (the robot's)")
    ax.plot(*np.asarray(start_px, float), "ko", ms=8)
    ax.plot(*np.asarray(goal_px, float), "k*", ms=14)
    if k >= 0:
        ax.plot(*truth[k], "o", mfc="none", mec="tab:orange", ms=14, mew=2, label="largest pose error")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"(a) {'reached' if route.success else 'missed'}: trajectories over the plan")
    ax = axes[1]
    t = np.arange(len(trace.error_m)) * trace.period_s
    ax.plot(t, trace.error_m, "-", color="tab:red", label="position error")
    ax.axhline(0.3, color="0.5", ls=":", label="0.3 m")
    _over_time(fig, ax, "pose error (m)", "(b) the robot's pose error; headings (right)")
    if trace.heading_error_deg is not None:
        right = ax.twinx()
        right.plot(t, np.abs(trace.heading_error_deg), "-", color="tab:purple", lw=0.8, label="|heading error|")
        right.plot(t, np.abs(trace.odometry_drift_deg), "--", color="tab:green", lw=0.8, label="|odometry drift|")
        right.set_ylabel("degrees")
        right.legend(loc="upper right", fontsize=8)
    if k < 0 or trace.worst_map is None:
        return fig
    flat = trace.worst_map
    ax = axes[2]
    h, w = flat.state.shape
    ax.imshow(flat.state, cmap="gray_r", origin="lower", vmin=0, vmax=2.5,
              extent=(flat.origin[0], flat.origin[0] + w * flat.cell, flat.origin[1], flat.origin[1] + h * flat.cell))
    ax.set_aspect("equal")
    ax.set_title(f"(c) egocentric map at t = {k * trace.period_s:.1f} s (error {trace.error_m[k]:.2f} m)")
    ax = axes[3]
    rows, cols = np.nonzero(flat.occupied)
    cells = flat.cell_to_odom(np.c_[cols, rows] + 0.5)
    by_est, by_true = trace.worst_to_fp_estimated.apply(cells), trace.worst_to_fp_true.apply(cells)
    plan_view(ax, free, truth[k][None], 0.5 * w * flat.cell * trace.worst_to_fp_true.scale, overlays)   # the map's extent
    ax.plot(*by_true.T, ".", color="tab:blue", ms=1.5, alpha=0.6, label="placed by the truth")
    ax.plot(*by_est.T, ".", color="tab:red", ms=1.5, alpha=0.6, label="placed by the estimate")
    ax.plot(*truth[k], "ko", ms=7)
    ax.plot(*est[k], "o", color="tab:red", ms=7)
    ax.legend(loc="upper left", fontsize=8, markerscale=4)
    ax.set_title("(d) that map over the building")
    fig.suptitle(title)
    fig.tight_layout()
    return fig
