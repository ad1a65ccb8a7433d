"""The gallery: the whole pipeline on plans the kit was never tuned on, one row per plan (beyond the paper).

The three evaluation scenes say how the kit does where it was built; the gallery says how it does on a
user's plan.  Each :class:`GalleryPlan` is a floorplan image the kit did not see while it was tuned -- an
architect's sheet of :mod:`fprepro.floorplan.drawing` (room names, door leaves and arcs, windows,
dimensions; written to a PNG file and read back as a user's file is, clean-up included), a CAD line drawing of
the same module (double-line walls in light or coloured ink, room numbers, swing arcs, a hatched stair, an
atrium, a site outside; read by the line-drawing reader, :mod:`fprepro.floorplan.line_drawing`, as a user's
file is: the automatic choice) or an HM3D-derived map that is not an evaluation scene -- at a true scale only the simulator and the evaluator know: the scale
at which the plan's median passage is 1.05 m wide (the rule of ``environment/scenes.toml``,
:func:`passage_scale`) times a factor of 0.9 to 1.25 per plan, so the plans come at several true scales.  Per plan
:func:`plan_row` measures, with the same functions the rest of the kit uses:

- the FTG before and after the clean-up for real plans (nodes, connected components; III-A), and its wall
  respect: the share of FTG edges through the drawing's walls (:mod:`fprepro.floorplan.wall_respect`);
- retrieval top-10 on corrupted virtual scans of the plan (III-C.1, :func:`evaluate_retrieval`);
- a seeded route driven and localized with ours from a known start (ATE, RPE, the scale error at the end,
  III-C) and from no start at all (frames until the error stays below 0.5 m);
- point goals navigated with ours, with the true pose and with the robot's own localization (SR, SPL;
  III-E), the routes of ``python -m fprepro run``;
- the wall time of the row.

Plans run as independent Dask tasks (:func:`run_gallery`), as the sweeps' episodes do.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import networkx as nx
import numpy as np
from skimage.morphology import skeletonize

from fprepro.errors import FpreproError
from fprepro.floorplan.drawing import architectural_image, cad_image, cad_plans
from fprepro.floorplan.generator import generated_plans
from fprepro.floorplan.interpreter import interpret
from fprepro.floorplan.io import clearance
from fprepro.floorplan.sources import RAW, open_floorplan
from fprepro.floorplan.wall_respect import wall_respect
from fprepro.paths import cache_dir

PASSAGE_WIDTH_M = 1.05          # the HM3D maps' scale rule (environment/scenes.toml)
SHEET_SEEDS = (5003, 5004, 5005, 5006, 5007, 5008)     # never training (1000-1029) or validation (2000-2001)
SCALE_FACTORS = (1.0, 1.25, 0.9, 1.1, 1.0, 1.2)       # x the passage rule's scale, per plan: several true scales
CAD_SEEDS = (6005, 6010, 6007, 6012)       # not the line-drawing tests' sheets (6001-6004); 0.02-0.07 m/px
HM3D_MAPS = ("hm3d_2", "hm3d_3", "hm3d_4", "hm3d_6", "hm3d_7", "hm3d_8")   # not evaluation scenes
PROFILE_GOALS = {"quick": 1, "full": 4}       # quick: a first look
PROFILE_FRAMES = {"quick": 250, "full": 1000}


@dataclass(frozen=True)
class GalleryPlan:
    """A plan of the gallery: its name, the floorplan source the robot gets, its kind and true scale."""
    name: str
    source: str
    kind: str                   # "architectural sheet" | "CAD line drawing" | "HM3D map"
    meters_per_pixel: float


def passage_scale(free: np.ndarray, width_m: float = PASSAGE_WIDTH_M) -> float:
    """The true scale (m/px) at which the plan's median passage (twice the clearance on its skeleton) is
    ``width_m`` wide."""
    on_skeleton = clearance(free)[skeletonize(free)]
    if on_skeleton.size == 0:
        raise FpreproError("the plan has no free space to measure a passage on")
    return float(round(width_m / (2.0 * np.median(on_skeleton)), 4))


def sheet_file(seed: int, folder: Path | None = None) -> Path:
    """The architect's sheet of the generator's plan ``seed`` as a PNG file (written once)."""
    # OpenCV writes the sheet: loaded only when a sheet is made
    import cv2
    folder = Path(folder or cache_dir("gallery"))
    path = folder / f"architectural_{seed}.png"
    if not path.exists():
        plan = generated_plans([seed])[0]
        cv2.imwrite(str(path), architectural_image(plan, seed))
    return path


def cad_file(seed: int, folder: Path | None = None) -> Path:
    """The CAD line drawing of :func:`fprepro.floorplan.drawing.cad_plans`' plan ``seed`` as a PNG file
    (written once)."""
    # OpenCV writes the sheet: loaded only when a sheet is made
    import cv2
    folder = Path(folder or cache_dir("gallery"))
    path = folder / f"cad_{seed}.png"
    if not path.exists():
        cv2.imwrite(str(path), cad_image(cad_plans([seed])[0], seed))
    return path


def _true_scale(name: str, source: str) -> float:
    """The scale rule: a CAD sheet's doors are PASSAGE_WIDTH_M wide (its rooms are far wider than its passages,
    so the median passage would make the doors too narrow for the robot); any other plan's median passage is."""
    if name.startswith("cad_"):
        return PASSAGE_WIDTH_M / cad_plans([int(name[4:])])[0].meta["spec"]["door"]
    return passage_scale(open_floorplan(source).free)


def gallery_plans(profile: str = "quick", names=None, folder: Path | None = None) -> list[GalleryPlan]:
    """The gallery's plans: six architect's sheets, four CAD line drawings and six HM3D maps in the full
    profile, a sheet and a map in the quick one; ``names`` picks plans by name (``architectural_5003``,
    ``cad_6005``, ``hm3d_4``, ...)."""
    if profile not in PROFILE_GOALS:
        raise FpreproError(f"unknown profile {profile!r}; use quick or full")
    sheets = [(f"architectural_{s}", str(sheet_file(s, folder)), "architectural sheet") for s in SHEET_SEEDS]
    cads = [(f"cad_{s}", str(cad_file(s, folder)), "CAD line drawing") for s in CAD_SEEDS]
    maps = [(m, f"hm3d:{m}", "HM3D map") for m in HM3D_MAPS]
    groups = (sheets, maps) if profile == "quick" and not names else (sheets, cads, maps)
    plans = [GalleryPlan(name, src, kind, round(f * _true_scale(name, src), 4))
             for group in groups for (name, src, kind), f in zip(group, SCALE_FACTORS)]
    if names:
        known = {p.name: p for p in plans}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise FpreproError(f"unknown gallery plan(s) {', '.join(unknown)}; choose from {', '.join(known)}")
        return [known[n] for n in names]
    return plans if profile == "full" else [plans[0], plans[len(SHEET_SEEDS)]]


def ftg_counts(source: str, clean_graph: nx.Graph | None = None) -> dict:
    """FTG nodes and connected components of the plan as it is and after the clean-up (III-A); the clean-up
    applies to image files only, so a shipped map's two are one.  ``clean_graph``: the cleaned plan's FTG,
    when the caller has it."""
    clean = clean_graph if clean_graph is not None else interpret(open_floorplan(source)).graph
    raw = interpret(open_floorplan(RAW + source)).graph if Path(source).exists() else clean
    return {f"ftg_{what}_{key}": count for key, graph in (("raw", raw), ("clean", clean))
            for what, count in (("nodes", graph.number_of_nodes()),
                                ("components", nx.number_connected_components(graph)))}


def walls_crossed_pct(plan: GalleryPlan, fp, graph: nx.Graph) -> float:
    """Wall respect: the share (%) of FTG edges through the walls of the plan's drawing (its image file, or
    a shipped map's own image)."""
    # OpenCV reads the drawing: loaded only when a row is measured
    import cv2
    image = cv2.imread(plan.source, cv2.IMREAD_COLOR) if Path(plan.source).is_file() else fp.image()
    return round(100 * wall_respect(image, graph).crossing_share, 2)


def _localization(setup, seed: int, plan: GalleryPlan, encoder) -> dict:
    # the localization harness pulls in torch and pybullet: loaded only when a row is measured
    from fprepro.experiments.user_plan import localized_route
    runs = localized_route(setup, seed, encoder, ("tracking", "global"))
    tracked, found = runs["tracking"].summary(), runs["global"].summary()
    scale = tracked["scale_estimate"]
    return {"ate_m": tracked["ate_m"], "rpe_m": tracked["rpe_m"], "route_m": tracked["route_m"],
            "scale_error_pct": None if scale is None else round(100 * (scale / plan.meters_per_pixel - 1), 2),
            "global_start_frames": found.get("converged_after_frames")}


def _navigation(plan: GalleryPlan, fp, graph, seed: int, goals: int, encoder, env, prepared) -> dict:
    # the navigation harness pulls in pybullet: loaded only when a row is measured
    from fprepro.eval.navigation import metrics, run_episodes
    from fprepro.experiments.user_plan import plan_goals
    name, goal_plan, env = plan_goals(plan.source, fp, graph, plan.meters_per_pixel, seed, goals, env)
    routes = goal_plan.routes
    out = {"goals": len(routes), "goals_note": goal_plan.note()}
    for pose, key in (("truth", "true"), ("estimated", "estimated")):
        m = metrics(run_episodes(name, "ours", routes, seed, env, pose=pose, encoder=encoder, prepared=prepared))
        out[f"sr_{key}"], out[f"spl_{key}"] = m["sr"], round(m["spl"], 4)
        out[f"routes_{key}"] = m["routes"]
    return out


def plan_row(plan: GalleryPlan, profile: str = "quick", seed: int = 0) -> dict:
    """One gallery row: every measurement of the module docstring on ``plan``."""
    # the encoder needs torch; the environment is the simulator's: loaded only when a row is measured
    from fprepro.eval.retrieval import evaluate_retrieval
    from fprepro.experiments.user_plan import localized_setup
    from fprepro.localization.encoder import load_encoder
    from fprepro.sim.config import load_environment
    t0 = time.perf_counter()
    env, encoder = load_environment(), load_encoder()
    fp = open_floorplan(plan.source)
    graph = interpret(fp).graph
    row = {**asdict(plan), "size_m": [round(s * plan.meters_per_pixel, 1) for s in fp.free.shape[::-1]],
           **ftg_counts(plan.source, graph), "walls_crossed_pct": walls_crossed_pct(plan, fp, graph)}
    row["retrieval_top10"] = round(evaluate_retrieval(fp.free, graph.copy(), encoder, seed=seed)["top10"], 3)
    setup = localized_setup(plan.source, plan.meters_per_pixel, seed, PROFILE_FRAMES[profile], encoder, env)
    row.update(_localization(setup, seed, plan, encoder))
    row.update(_navigation(plan, fp, graph, seed, PROFILE_GOALS[profile], encoder, env, setup.prepared))
    row["seconds"] = round(time.perf_counter() - t0, 1)
    return row


def run_gallery(plans: list[GalleryPlan], profile: str = "quick", seed: int = 0, workers: int = 1,
                scheduler: str | None = None, progress=None) -> list[dict]:
    """Every plan's row, serially with one worker and no scheduler, else one Dask task per plan (largest
    plan first); rows in the plans' order."""
    if workers < 1:
        raise FpreproError(f"--workers must be at least 1, got {workers}")
    if not (scheduler or workers > 1):
        rows = []
        for p in plans:
            rows.append(plan_row(p, profile, seed))
            if progress:
                progress(f"{p.name}: {_line(rows[-1])}")
        return rows
    # Dask is needed only for a distributed run
    from distributed import as_completed
    from fprepro.experiments.sweep import dask_client
    size = {p.name: np.prod(open_floorplan(p.source).free.shape) for p in plans}
    with dask_client(scheduler, workers) as client:
        futures = {client.submit(plan_row, p, profile, seed, key=f"fprepro-gallery-{p.name}", pure=False,
                                 priority=int(size[p.name])): i for i, p in enumerate(plans)}
        done = {}
        for fut in as_completed(futures):
            done[futures[fut]] = fut.result()
            if progress:
                progress(f"{len(done)}/{len(plans)} {plans[futures[fut]].name}: {_line(done[futures[fut]])}")
    return [done[i] for i in range(len(plans))]


def _line(row: dict) -> str:
    return (f"FTG {row['ftg_nodes_raw']}->{row['ftg_nodes_clean']} nodes, top-10 {row['retrieval_top10']:.2f}, "
            f"ATE {row['ate_m']:.3f} m, scale {row['scale_error_pct']}%, SR {row['sr_true']:.2f} / "
            f"{row['sr_estimated']:.2f}, {row['seconds']:.0f} s")


AVERAGED = ("walls_crossed_pct", "retrieval_top10", "ate_m", "rpe_m", "sr_true", "spl_true", "sr_estimated", "spl_estimated", "seconds")


def gallery_table(rows: list[dict], profile: str, seed: int = 0) -> dict:
    """The gallery table: the rows and their averages (the scale error's as a mean absolute error)."""
    avg = {k: round(float(np.mean(v)), 4) if (v := [r[k] for r in rows if r.get(k) is not None]) else None
           for k in AVERAGED}
    errors = [abs(r["scale_error_pct"]) for r in rows if r["scale_error_pct"] is not None]
    avg["abs_scale_error_pct"] = round(float(np.mean(errors)), 2) if errors else None
    note = (f"{len(rows)} plans the kit was not tuned on, {profile} profile, seed {seed}. Navigation: ours, "
            "'true' with the true pose (the paper's setting), 'est.' with the robot's own localization and scale. "
            "Retrieval: top-10 on corrupted virtual scans. Scale error: ours' estimate at the end of the route.")
    return {"profile": profile, "seed": seed, "plans": len(rows), "rows": rows, "average": avg, "note": note}


COLUMNS = (("plan", "name"), ("kind", "kind"), ("m/px", "meters_per_pixel"), ("FTG nodes raw→clean", None),
           ("components raw→clean", None), ("edges through walls %", "walls_crossed_pct"), ("top-10", "retrieval_top10"), ("ATE m", "ate_m"), ("RPE m", "rpe_m"),
           ("scale err %", "scale_error_pct"), ("global start frames", "global_start_frames"),
           ("SR true", "sr_true"), ("SPL true", "spl_true"), ("SR est.", "sr_estimated"),
           ("SPL est.", "spl_estimated"), ("goals", "goals"), ("s", "seconds"))


FORMATS = {"meters_per_pixel": ".4f", "walls_crossed_pct": ".1f", "scale_error_pct": "+.2f", "seconds": ".0f"}


def row_cells(row: dict) -> list[str]:
    """One plan's row of the gallery table as strings, in :data:`COLUMNS` order."""
    out = []
    for title, key in COLUMNS:
        if key is None:
            k = "nodes" if "nodes" in title else "components"
            out.append(f"{row[f'ftg_{k}_raw']}→{row[f'ftg_{k}_clean']}")
        else:
            v = row.get(key)
            out.append("—" if v is None else (format(v, FORMATS.get(key, ".3f")) if isinstance(v, float) else str(v)))
    return out


def average_cells(table: dict) -> list[str]:
    """The averages' row of the gallery table, in :data:`COLUMNS` order."""
    a = table["average"]
    cells = {"name": "average", "scale_error_pct": f"{a['abs_scale_error_pct']} (abs)"}
    cells.update({k: "—" if a[k] is None else f"{a[k]:.3f}" for k in AVERAGED if k != "seconds"})
    cells["seconds"] = f"{a['seconds']:.0f}"
    return [cells.get(key, "") for _, key in COLUMNS]


def gallery_markdown(table: dict) -> str:
    """The gallery table as Markdown, with its averages."""
    lines = ["| " + " | ".join(t for t, _ in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(cells) + " |" for cells in [row_cells(r) for r in table["rows"]] + [average_cells(table)]]
    return "\n".join(lines) + "\n\n" + table["note"]


def write_gallery(table: dict, folder: Path) -> tuple[Path, Path]:
    """``gallery_PROFILE.json`` and ``.md`` under ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    js, md = folder / f"gallery_{table['profile']}.json", folder / f"gallery_{table['profile']}.md"
    js.write_text(json.dumps(table, indent=1) + "\n")
    md.write_text(gallery_markdown(table) + "\n")
    return js, md
