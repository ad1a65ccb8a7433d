"""Episodes as independent tasks, run serially or on Dask; Table II, Table III and the sweeps from them.

Every experiment is a list of :class:`EpisodeTask` -- (experiment, scene, row or method, seed, parameter)
-- and every task gives tidy rows (one per episode; one per route for navigation, whose routes are
chained in one world).  The tables are computed from those rows only (:func:`table_from_rows`), so a
table computed from a sweep's CSV equals the serial run's, and the same seed gives the same table.

Experiments (:func:`make_tasks`):

- ``table2`` -- paper Table II: every row of :data:`~fprepro.eval.localization.TABLE2_ROWS` on the
  evaluation scenes and the office stand-ins;
- ``table3`` -- paper Table III: every row of :data:`~fprepro.eval.navigation.TABLE3_ROWS`;
- ``scale`` -- beyond the paper: AMCL handed ``s x`` the true scale, ``s`` in :data:`SCALES_GIVEN`,
  beside ours (never told ``s``: one flat line);
- ``kidnap`` -- beyond the paper: the route with the robot teleported at :data:`KIDNAP_AT_S`; frames
  until each method's error stays below 0.5 m;
- ``discrepancy`` -- beyond the paper: localization and navigation against clutter density and the
  as-built error of the building against its drawing (:mod:`fprepro.experiments.discrepancy`; a task's
  ``discrepancy`` is its world's design point).

Seeds: the episodes of seed index ``i`` use ``numpy.random.SeedSequence(root).spawn(n)[i]``
(:func:`episode_seeds`), serial and distributed alike.  On Dask (:func:`run_dask`) each task runs
in a worker process with one BLAS thread; a worker keeps the recordings, prepared floorplans and
per-frame fits it has built (:class:`SetupCache`) for the next task of the same scene.
"""
from __future__ import annotations

import csv
import hashlib
import json
import os
import pickle
import shutil
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fprepro.errors import FpreproError
from fprepro.experiments import discrepancy
from fprepro.eval.localization import PROFILE_FRAMES, TABLE2_ROWS, SceneSetup, run_method, scene_route
from fprepro.eval.navigation import PROFILE_SCENES, TABLE3_ROWS, RouteResult, run_episodes, scene_routes, table3_row
from fprepro.eval.recording import record_route
from fprepro.floorplan.interpreter import InterpreterConfig, interpret
from fprepro.floorplan.sources import open_floorplan
from fprepro.localization.amcl import AmclConfig
from fprepro.localization.encoder import load_encoder
from fprepro.localization.localizer import PreparedFloorplan
from fprepro.memory import keep_freed_memory
from fprepro.paths import REPO, cache_dir, config_hash, entry_lock, kit_version, results_dir, versioned_name
from fprepro.sim.config import Environment, load_environment
from fprepro.timing import default_workers

from fprepro.experiments.experiment_names import EXPERIMENTS
SCALES_GIVEN = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0)     # the scale handed to AMCL, times the true one
KIDNAP_AT_S = 10.0
KIDNAP_METHODS = {"ours": ("ours", AmclConfig()), "AMCL nav2 defaults": ("amcl", AmclConfig()),
                  "AMCL alpha_slow 0.001 / alpha_fast 0.1":
                      ("amcl", AmclConfig(recovery_alpha_slow=0.001, recovery_alpha_fast=0.1))}
FRAME_S = 0.1                                              # the LiDAR's 10 Hz
COLUMNS = ("experiment", "profile", "scene", "row", "seed_index", "seed", "param", "route", "frames", "route_m",
           "ate_m", "rpe_m", "final_error_m", "scale_estimate", "scale_true", "scale_rel_std", "scale_building", "kidnap_frame",
           "recovered_after_frames", "success", "path_m", "shortest_m", "spl", "time_s",
           "clutter", "aspect_error", "wall_shift_m")             # the last three: the discrepancy sweep's world
INT_COLUMNS = {"seed_index", "seed", "route", "frames", "kidnap_frame", "recovered_after_frames"}
TEXT_COLUMNS = {"experiment", "profile", "scene", "row"}


@dataclass(frozen=True)
class EpisodeTask:
    """One independent episode: a method (a table's row) on one scene's recording or routes, one seed."""

    experiment: str
    profile: str
    scene: str
    row: str
    seed_index: int
    seed: int
    param: float | None = None      # scale experiment: the s handed to AMCL
    discrepancy: tuple[float, float, float] | None = None   # (clutter density, aspect error, wall shift m)

    def label(self) -> str:
        extra = "" if self.param is None else f" s={self.param:g}"
        if self.discrepancy is not None:
            extra += " clutter={:g} aspect={:g} walls={:g}m".format(*self.discrepancy)
        return f"{self.experiment} {self.scene} {self.row}{extra} seed {self.seed_index}"

    @property
    def navigation(self) -> bool:
        """A closed-loop navigation episode (else a replay of a recording)."""
        return self.experiment == "table3" or (self.experiment == "discrepancy" and
                                               discrepancy.is_navigation_row(self.row))


def episode_seeds(n: int, root: int = 0) -> list[int]:
    """The seeds of seed indices ``0 .. n-1``: ``SeedSequence(root).spawn(n)``, one 32-bit word each."""
    if n < 1:
        raise FpreproError(f"the number of seeds must be at least 1, got {n}")
    return [int(child.generate_state(1)[0]) for child in np.random.SeedSequence(root).spawn(n)]


def experiment_scenes(experiment: str, profile: str, env: Environment, scenes=None,
                      design: str | None = None) -> tuple[str, ...]:
    if scenes:
        unknown = [sc for sc in scenes if sc not in env.scenes]
        if unknown:
            raise FpreproError(f"unknown scene(s) {', '.join(unknown)}; the catalogue has {', '.join(sorted(env.scenes))}")
        return tuple(scenes)
    if experiment == "table2":
        return tuple(env.evaluation_scenes) + tuple(env.standin_scenes)
    if experiment == "table3":
        return PROFILE_SCENES[profile] or tuple(env.evaluation_scenes)
    if experiment == "discrepancy":
        return discrepancy.PROFILE_SCENES[design or profile] or tuple(env.evaluation_scenes)
    return tuple(env.evaluation_scenes)


def make_tasks(experiment: str, profile: str = "quick", seeds: int = 1, root: int = 0, scenes=None,
               env: Environment | None = None, rows=None, design: str | None = None) -> list[EpisodeTask]:
    """Every episode of ``experiment`` (see the module docstring), seed-major, then scene, then row
    (``rows``: only these rows of the table; ``design``: the discrepancy sweep's worlds and scenes, by
    default the profile's, :func:`fprepro.experiments.discrepancy.design_points`)."""
    if experiment not in EXPERIMENTS:
        raise FpreproError(f"unknown experiment {experiment!r}; use one of {', '.join(EXPERIMENTS)}")
    if profile not in ("quick", "full"):
        raise FpreproError(f"unknown profile {profile!r}; use quick or full")
    env = env or load_environment()
    table_rows = {"table2": [(r[0], None) for r in TABLE2_ROWS], "table3": [(r[0], None) for r in TABLE3_ROWS],
            "scale": [("ours", None)] + [("AMCL", s) for s in SCALES_GIVEN],
            "kidnap": [(label, None) for label in KIDNAP_METHODS],
            "discrepancy": [(r[0], None) for r in discrepancy.LOCALIZATION_ROWS + discrepancy.NAVIGATION_ROWS]}[experiment]
    if rows is not None:
        unknown = set(rows) - {r for r, _ in table_rows}
        if unknown:
            raise FpreproError(f"no row {sorted(unknown)} in {experiment}; its rows: {[r for r, _ in table_rows]}")
        table_rows = [(r, p) for r, p in table_rows if r in rows]
    if design is not None and experiment != "discrepancy":
        raise FpreproError(f"a design (its worlds) is the discrepancy sweep's; {experiment} has none")
    points = discrepancy.design_points(design or profile) if experiment == "discrepancy" else [None]
    return [EpisodeTask(experiment, profile, sc, row, i, seed, param, point)
            for i, seed in enumerate(episode_seeds(seeds, root))
            for sc in experiment_scenes(experiment, profile, env, scenes, design) for point in points
            for row, param in table_rows]


# ------------------------------------------------------------------------------------------ running


@dataclass
class SetupCache:
    """What the episodes of one process share: the encoder, a prepared floorplan per plan, a recording and
    its per-frame fits per (scene, profile, seed, kidnapping).

    It is also where a student's stage goes in (notebook 10): ``encoder`` (a
    :class:`~fprepro.stages.SceneEncoder`; default the shipped one), ``interpreter`` (an
    :class:`~fprepro.floorplan.interpreter.InterpreterConfig`, e.g. with its own ``gvd``) and ``env``
    (e.g. another ``[navigation] floorplan_weight``).  :meth:`signature` names what was swapped, so
    results of a swapped kit are never mistaken for the kit's own."""

    env: Environment = field(default_factory=load_environment)
    encoder_override: object = None
    interpreter: InterpreterConfig | None = None
    setups: dict = field(default_factory=dict)
    prepared: dict = field(default_factory=dict)
    _encoder: object = None

    def __post_init__(self):
        keep_freed_memory()          # the process that runs episodes reuses freed memory (fprepro.memory)

    @property
    def encoder(self):
        if self._encoder is None:
            self._encoder = self.encoder_override if self.encoder_override is not None else load_encoder()
        return self._encoder

    def signature(self) -> str:
        """Empty for the kit's own stages and environment, else a short hash of what differs."""
        swapped = {"encoder": None if self.encoder_override is None else type(self.encoder_override).__qualname__,
                   "interpreter": None if self.interpreter is None else repr(self.interpreter),
                   "env": None if self.env == load_environment() else repr(self.env)}
        return "" if not any(swapped.values()) else config_hash(swapped)[:8]

    def interpretation(self, plan):
        return interpret(plan, self.interpreter) if self.interpreter is not None else interpret(plan)

    def prepared_floorplan(self, source: str) -> PreparedFloorplan:
        """A plan's prepared floorplan (FTG, node embeddings, SIFT features), built once per source (and, for
        the kit's own stages, once per version of the kit on disk: every notebook is a process of its own)."""
        if source not in self.prepared:
            plan = open_floorplan(source, base=REPO)
            def build():
                return PreparedFloorplan.build(plan, self.encoder, interpretation=self.interpretation(plan))
            key = {"kind": "prepared-v1", "source": source, "plan": _plan_digest(plan)}
            self.prepared[source] = self._on_disk("prepared", key, build)
        return self.prepared[source]

    def setup(self, scene: str, profile: str, seed: int, kidnap_at_s: float | None = None,
              point: tuple | None = None) -> SceneSetup:
        """A scene's recording, prepared floorplan and ours' per-frame fits (computed with the set-up; on
        disk like the prepared floorplan); ``point``: the world of a discrepancy-sweep design point."""
        key = (scene, profile, seed, kidnap_at_s, point)
        if key not in self.setups:
            env = self.env if point is None else discrepancy.scene_env(self.env, scene, point, seed)
            spec = scene_route(scene, profile, seed, env, kidnap_at_s=kidnap_at_s)
            prepared = self.prepared_floorplan(spec.source)
            setup = SceneSetup(record_route(spec, self.env), prepared.plan, prepared)
            fits = {"kind": "fits-v1", "recording": setup.rec.key, "plan": _plan_digest(prepared.plan)}
            setup._hypotheses = self._on_disk("fits", fits, lambda: setup.hypotheses(self.encoder))
            self.setups[key] = setup
        return self.setups[key]

    def _on_disk(self, kind: str, key: dict, build):
        """``build()``, kept under ``FPREPRO_CACHE/<kind>/`` by ``key``, its name led by the kit's version
        (:func:`fprepro.paths.versioned_name`; :func:`fprepro.eval.cache.prune_cache` removes other versions'),
        when the stages are the kit's own (a swapped stage is never cached: its code is not in the key)."""
        if self.signature():
            return build()
        path = cache_dir(kind) / versioned_name(kit_version(), f"{config_hash(key)}.pkl")
        value = _read_pickle(path)
        if value is not None:
            return value
        with entry_lock(path):           # one builder; processes beside it wait and read what it wrote
            value = _read_pickle(path)
            if value is not None:
                return value
            value = build()
            tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
            with open(tmp, "wb") as f:
                pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
            tmp.replace(path)
        return value


def _read_pickle(path: Path):
    """A cache entry's value, or None when it is not built yet (or was pruned since: another version's)."""
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except FileNotFoundError:
        return None


def _plan_digest(plan) -> str:
    """A plan's content (free mask and shape), so an edited image is never served a stale cache entry."""
    return hashlib.sha256(np.packbits(plan.free).tobytes() + repr(plan.free.shape).encode()).hexdigest()[:16]


def _localization_row(task: EpisodeTask, cache: SetupCache) -> dict:
    setup = cache.setup(*_setup_key(task))
    if task.experiment == "table2":
        _, method, s, variant, _ = next(r for r in TABLE2_ROWS if r[0] == task.row)
        ep = run_method(setup, method, s, cache.encoder, task.seed, variant=variant or "kit")
    elif task.experiment == "scale":
        ep = run_method(setup, _replay_method(task), task.param, cache.encoder, task.seed)
    elif task.experiment == "discrepancy":
        _, method, s, variant = discrepancy.localization_row(task.row)
        ep = run_method(setup, method, s, cache.encoder, task.seed, variant=variant or "kit")
    else:
        method, amcl = KIDNAP_METHODS[task.row]
        ep = run_method(setup, method, 1.0, cache.encoder, task.seed, amcl=amcl)
    return ep.summary()


def run_task(task: EpisodeTask, cache: SetupCache | None = None) -> tuple[list[dict], list[RouteResult] | None]:
    """One episode: its tidy rows (see :data:`COLUMNS`) and, for navigation, the routes' results."""
    cache = cache or SetupCache()
    base = {"experiment": task.experiment, "profile": task.profile, "scene": task.scene, "row": task.row,
            "seed_index": task.seed_index, "seed": task.seed, "param": task.param,
            **dict(zip(("clutter", "aspect_error", "wall_shift_m"), task.discrepancy or ()))}
    if not task.navigation:
        return [_tidy({**base, **_localization_row(task, cache)})], None
    row = table3_row(task.row)
    prepared = cache.prepared_floorplan(cache.env.scene(task.scene).source) if row.pose == "estimated" else None
    env, routes = cache.env, _task_routes(task, cache.env)
    if task.discrepancy is not None:
        env = discrepancy.scene_env(cache.env, task.scene, task.discrepancy, task.seed)
    results = run_episodes(task.scene, row.method, routes, task.seed, env, pose=row.pose, interpreter=cache.interpreter,
                           encoder=cache.encoder_override, prepared=prepared, preset=row.preset)
    return [_tidy({**base, "route": i, **r.summary()}) for i, r in enumerate(results)], results


def _tidy(row: dict) -> dict:
    return {c: row.get(c) for c in COLUMNS}


def run_serial(tasks: list[EpisodeTask], progress=None, cache: SetupCache | None = None,
               keep: dict | None = None, on_done=None) -> list[dict]:
    """Every task in this process, in order (``keep``, optional: receives each navigation task's route
    results under the task; ``on_done(i, rows, payload)``, optional: called as task ``i`` finishes)."""
    cache = cache or SetupCache()
    rows = []
    for i, task in enumerate(_progress(tasks, progress)):
        task_rows, payload = run_task(task, cache)
        rows += task_rows
        if callable(progress):
            progress(_done_line(task, task_rows))
        if on_done is not None:
            on_done(i, task_rows, payload)
        if keep is not None and payload is not None:
            keep[task] = payload
    return rows


def _done_line(task: EpisodeTask, rows: list[dict]) -> str:
    if task.navigation:
        m = _nav_metrics(rows)
        return f"{task.label()}: SR {m['sr']:.2f} SPL {m['spl']:.2f} SPL_first {m['spl_first']:.2f}"
    return f"{task.label()}: ATE {rows[0]['ate_m']:.3f} m, RPE {rows[0]['rpe_m']:.4f} m ({rows[0]['frames']} frames)"


def _progress(items, progress):
    if progress is True:
        from tqdm.auto import tqdm    # only for a progress bar
        return tqdm(items, desc="episodes", unit="episode")
    return items


def _worker_cache(kit: str) -> SetupCache:
    """This Dask worker process's :class:`SetupCache` (made on its first task), for a sweep of the worker's
    own version of the kit only (``kit``: the sweep's): a ``dask worker`` started before an edit, or on a
    machine with another clone, runs other code."""
    from distributed import get_worker     # only inside a Dask worker
    worker = get_worker()
    if not hasattr(worker, "fprepro_cache"):
        worker.fprepro_cache, worker.fprepro_kit = SetupCache(), kit_version()
    if worker.fprepro_kit != kit:
        raise FpreproError(f"Dask worker {worker.address} runs version {worker.fprepro_kit} of the kit, the sweep "
                           f"{kit}: start every worker from the same clone and commit, and restart them after an edit")
    return worker.fprepro_cache


# ------------------------------------------------------------------------------------------ scheduling
# Expected cost of a task in seconds of one core (2-core kit machine, Embree LiDAR), for longest-first
# scheduling only: no result depends on it.  Navigation: the routes' straight-line length driven at
# MPPI's cruise (~0.45 m/s) at ~5x real time, twice that with the robot's own localization, plus the
# set-up of a world; localization replays: a fraction of a millisecond per frame and method (the
# per-frame fits are the set-up's); a set-up: its recording (~100 frames/s) and its per-frame fits.
NAV_SECONDS_PER_M = 0.5
NAV_ESTIMATED_FACTOR = 2.0
NAV_SETUP_S = 5.0
REPLAY_SECONDS_PER_FRAME = {"ours": 0.002, "li": 0.004, "amcl": 0.003, "amcl-clean": 0.003}
SETUP_SECONDS_PER_FRAME = 0.025


def expected_seconds(task: EpisodeTask, env: Environment) -> float:
    """A rough a-priori cost of ``task`` (see above), to run the longest tasks first."""
    if task.navigation:
        pose = table3_row(task.row).pose
        metres = sum(float(np.hypot(g[0] - s[0], g[1] - s[1])) * env.scene(task.scene).true_meters_per_pixel
                     for s, g in _task_routes(task, env))
        return NAV_SETUP_S + metres * NAV_SECONDS_PER_M * (NAV_ESTIMATED_FACTOR if pose == "estimated" else 1.0)
    return PROFILE_FRAMES[task.profile] * REPLAY_SECONDS_PER_FRAME.get(_replay_method(task), 0.003)


def _task_routes(task: EpisodeTask, env: Environment) -> list:
    """The routes a navigation task drives (a discrepancy-sweep task: the first of them, chained)."""
    routes = scene_routes(task.scene, task.profile, env)
    return routes if task.discrepancy is None else routes[:discrepancy.PROFILE_NAV_ROUTES[task.profile]]


def _replay_method(task: EpisodeTask) -> str:
    """The localization method a replay task runs (``ours``, ``amcl``, ``li``, ``amcl-clean``)."""
    if task.experiment == "scale":
        return "ours" if task.row == "ours" else "amcl"
    if task.experiment == "kidnap":
        return KIDNAP_METHODS[task.row][0]
    if task.experiment == "discrepancy":
        return discrepancy.localization_row(task.row)[1]
    return next(r[1] for r in TABLE2_ROWS if r[0] == task.row)


def setup_seconds(key: tuple) -> float:
    """Expected cost of a localization set-up (its recording and per-frame fits)."""
    return PROFILE_FRAMES[key[1]] * SETUP_SECONDS_PER_FRAME


def longest_first(tasks: list[EpisodeTask], env: Environment) -> list[int]:
    """Indices of ``tasks`` by expected cost, longest first (LPT), each set-up counted with the tasks that
    wait for it; ties keep the tasks' order."""
    waiting: dict = {}
    for t in tasks:
        if not t.navigation:
            waiting[_setup_key(t)] = waiting.get(_setup_key(t), 0.0) + expected_seconds(t, env)
    def cost(t):
        own = expected_seconds(t, env)
        return own if t.navigation else own + setup_seconds(_setup_key(t)) + waiting[_setup_key(t)]
    return sorted(range(len(tasks)), key=lambda i: -cost(tasks[i]))


def _setup_key(task: EpisodeTask) -> tuple:
    return task.scene, task.profile, task.seed, KIDNAP_AT_S if task.experiment == "kidnap" else None, task.discrepancy


def _worker_prepared(source: str, kit: str) -> PreparedFloorplan:
    """A plan's prepared floorplan (FTG, node embeddings, SIFT features) as a Dask task of its own, built
    once for every seed and kidnapping of its scene."""
    return _worker_cache(kit).prepared_floorplan(source)


def _worker_setup(key: tuple, prepared: PreparedFloorplan, kit: str) -> SceneSetup:
    """A localization scene's recording and per-frame fits as a Dask task of its own: the episodes that
    replay it depend on it, so the scheduler runs them where it already is."""
    cache = _worker_cache(kit)
    cache.prepared.setdefault(_source(key, cache), prepared)
    return cache.setup(*key)            # with its per-frame fits


def _source(key: tuple, cache: SetupCache) -> str:
    return cache.env.scene(key[0]).source


def _worker_task(task: EpisodeTask, setup: SceneSetup | None, kit: str):
    """A task on a Dask worker, with that worker process's :class:`SetupCache`."""
    cache = _worker_cache(kit)
    if setup is not None:
        cache.setups.setdefault(_setup_key(task), setup)
    return run_task(task, cache)


@contextmanager
def one_blas_thread():
    """Start worker processes with one BLAS / OpenMP / torch thread each (restored afterwards)."""
    names = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
    old = {n: os.environ.get(n) for n in names}
    os.environ.update({n: "1" for n in names})
    try:
        yield
    finally:
        for n, v in old.items():
            if v is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = v


@contextmanager
def dask_client(scheduler: str | None = None, workers: int = 2):
    """A ``distributed.Client``: on the cluster at ``scheduler`` (``tcp://host:8786``) or on a
    ``LocalCluster`` of ``workers`` processes, one thread and one BLAS thread each."""
    from distributed import Client      # only for a distributed run
    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    with local_cluster(workers) as cluster, Client(cluster) as client:
        yield client


def local_cluster(workers: int):
    """A ``distributed.LocalCluster`` of ``workers`` processes, one thread and one BLAS thread each (a notebook
    that runs several sweeps starts one and hands its ``scheduler_address`` to each: the workers, their imports
    and their set-ups are made once)."""
    import logging
    from distributed import LocalCluster      # only for a distributed run
    if workers < 1:
        raise FpreproError(f"--workers must be at least 1, got {workers}")
    with one_blas_thread():
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                            silence_logs=logging.CRITICAL)


def run_dask(tasks: list[EpisodeTask], scheduler: str | None = None, workers: int = 2, progress=None,
             keep: dict | None = None, on_done=None) -> list[dict]:
    """Every task as its own Dask task, longest expected first (:func:`longest_first`, as Dask priorities:
    a set-up's priority is that of the tasks that wait for it); rows come back in the tasks' order,
    whatever order they finish in (``on_done(i, rows, payload)``, optional: called as task ``i`` finishes).  The
    tasks' keys carry a token of this run, so two sweeps on one cluster never share a key (a result)."""
    from distributed import as_completed      # only for a distributed run
    env, kit, run = load_environment(), kit_version(), uuid.uuid4().hex[:8]
    order = longest_first(tasks, env)
    rank = {i: len(order) - r for r, i in enumerate(order)}          # higher runs first
    with dask_client(scheduler, workers) as client:
        keys = list(dict.fromkeys(_setup_key(tasks[i]) for i in order if not tasks[i].navigation))
        top = {}
        for i in order:
            if not tasks[i].navigation:
                top.setdefault(_setup_key(tasks[i]), rank[i])
        sources = {}
        for key in keys:
            src = env.scene(key[0]).source
            sources[src] = max(sources.get(src, 0), top[key])
        prepared = {src: client.submit(_worker_prepared, src, kit, key=f"fprepro-{run}-prepared-{src}", pure=False,
                                       priority=p) for src, p in sources.items()}
        setups = {key: client.submit(_worker_setup, key, prepared[env.scene(key[0]).source], kit,
                                     key=f"fprepro-{run}-setup-{'-'.join(map(str, key))}", pure=False,
                                     priority=top[key])
                  for key in keys}
        futures = {client.submit(_worker_task, tasks[i], setups.get(_setup_key(tasks[i])), kit,
                                 key=f"fprepro-{run}-{i}-{tasks[i].label()}", pure=False, priority=rank[i]): i
                   for i in order}
        done: dict[int, tuple] = {}
        for fut in _progress(as_completed(futures), progress):
            done[futures[fut]] = fut.result()
            if on_done is not None:
                on_done(futures[fut], *done[futures[fut]])
            if callable(progress):
                progress(f"{len(done)}/{len(tasks)} " + _done_line(tasks[futures[fut]], done[futures[fut]][0]))
    rows = []
    for i, task in enumerate(tasks):
        task_rows, payload = done[i]
        rows += task_rows
        if keep is not None and payload is not None:
            keep[task] = payload
    return rows


def run_tasks(tasks: list[EpisodeTask], workers: int = 1, scheduler: str | None = None, progress=None,
              cache: SetupCache | None = None, keep: dict | None = None,
              checkpoint: Checkpoint | None = None) -> list[dict]:
    """Serial with one worker and no scheduler, else on Dask.  With a ``checkpoint``, the tasks it holds from
    an earlier, stopped run of the same version are not run again, and each task that finishes is added to
    it; with ``keep`` too (the episodes themselves), a navigation task is taken from the checkpoint only with
    its route results (:meth:`Checkpoint.payload`), which ``keep`` receives."""
    done = checkpoint.load() if checkpoint is not None else {}
    if keep is not None and done:
        kept = {i: checkpoint.payload(i) for i in done if tasks[i].navigation}
        keep.update({tasks[i]: payload for i, payload in kept.items() if payload is not None})
        done = {i: rows for i, rows in done.items() if kept.get(i, True) is not None}
    todo = [i for i in range(len(tasks)) if i not in done]
    if done and callable(progress):
        progress(f"{len(done)}/{len(tasks)} tasks from the checkpoint of a stopped run ({checkpoint.path.name})")

    def finished(j: int, rows: list[dict], payload=None) -> None:
        done[todo[j]] = rows
        if checkpoint is not None:
            checkpoint.add(todo[j], rows, payload if keep is not None else None)
    if todo:
        rest = [tasks[i] for i in todo]
        if scheduler or workers > 1:
            run_dask(rest, scheduler, workers, progress, keep, finished)
        else:
            run_serial(rest, progress, cache, keep, finished)
    return [row for i in range(len(tasks)) for row in done[i]]


@dataclass(frozen=True)
class Checkpoint:
    """The rows of a run's finished tasks, one JSON line per task beside the run's CSV (its first line the
    run's version), so that a run stopped part-way picks up where it stopped: a long sweep loses at most
    the tasks that were running.  Another version (the kit's code, the tasks, the seeds) starts afresh."""

    path: Path
    version: str

    def load(self) -> dict[int, list[dict]]:
        """The finished tasks' rows by task index; none if the file is missing, from another version, or
        cut off (a last line half-written is dropped)."""
        if not self.path.exists():
            return {}
        lines = self.path.read_text().splitlines()
        if not lines or lines[0] != self.version:
            return {}
        done = {}
        for line in lines[1:]:
            try:
                entry = json.loads(line)
            except json.JSONDecodeError:
                break
            done[int(entry["task"])] = entry["rows"]
        return done

    def add(self, task: int, rows: list[dict], payload=None) -> None:
        """Append task ``task``'s rows (the version line first, if the file is new or another version's);
        ``payload`` (a navigation task's route results, for a run that keeps them) is pickled beside it first,
        so a task's line never stands without its payload."""
        fresh = not self.path.exists() or self._first_line() != self.version
        if fresh:
            shutil.rmtree(self._payloads, ignore_errors=True)
        if payload is not None:
            self._payloads.mkdir(exist_ok=True)
            tmp = self._payloads / f"{task}.pkl.tmp"
            tmp.write_bytes(pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL))
            tmp.replace(self._payloads / f"{task}.pkl")
        with open(self.path, "w" if fresh else "a") as f:
            if fresh:
                f.write(self.version + "\n")
            f.write(json.dumps({"task": task, "rows": rows}, default=_plain) + "\n")

    def payload(self, task: int):
        """Task ``task``'s kept payload, or None when it was not kept."""
        return _read_pickle(self._payloads / f"{task}.pkl")

    @property
    def _payloads(self) -> Path:
        return self.path.with_name(self.path.name + ".payloads")

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)
        shutil.rmtree(self._payloads, ignore_errors=True)

    def _first_line(self) -> str:
        with open(self.path) as f:
            return f.readline().rstrip("\n")


def _plain(value):
    """numpy scalars as Python numbers, for JSON."""
    return value.item() if hasattr(value, "item") else str(value)


# ------------------------------------------------------------------------------------------ tidy CSV


def write_csv(rows: list[dict], path) -> Path:
    """The tidy rows as CSV (floats written exactly: ``repr``); written whole, then moved into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({c: "" if r[c] is None else repr(r[c]) if isinstance(r[c], float) else r[c] for c in COLUMNS})
    tmp.replace(path)
    return path


def read_csv(path) -> list[dict]:
    def value(col, text):
        if text == "":
            return None
        if col in TEXT_COLUMNS:
            return text
        if col == "success":
            return text == "True"
        return int(text) if col in INT_COLUMNS else float(text)
    with open(path, newline="") as f:
        return [{c: value(c, r[c]) for c in COLUMNS} for r in csv.DictReader(f)]


# ------------------------------------------------------------------------------------------ tables


def _mean_std(values) -> tuple[float, float]:
    v = np.asarray(values, float)
    return float(np.mean(v)), float(np.std(v))


def _cells(rows: list[dict], experiment: str) -> dict:
    """Rows of ``experiment`` grouped by (row, scene) and ordered by seed index (and route)."""
    cells: dict = {}
    for r in sorted((r for r in rows if r["experiment"] == experiment),
                    key=lambda r: (r["seed_index"], r["route"] if r["route"] is not None else -1)):
        cells.setdefault((r["row"], r["scene"]), []).append(r)
    return cells


def table2_from_rows(rows: list[dict], env: Environment | None = None) -> dict:
    """Table II from tidy rows: per row and scene ATE and RPE (mean and std over seeds), the average over
    the evaluation scenes and over the stand-ins, and ours' final scale estimates."""
    env = env or load_environment()
    cells = _cells(rows, "table2")
    scenes = list(dict.fromkeys(r["scene"] for r in rows if r["experiment"] == "table2"))
    evaluation = [sc for sc in scenes if sc not in env.standin_scenes]
    standin = [sc for sc in scenes if sc in env.standin_scenes]
    seeds = len({r["seed_index"] for r in rows if r["experiment"] == "table2"})
    table = {"profile": rows[0]["profile"], "seeds": seeds, "scenes": evaluation, "standins": standin, "rows": {},
             "note": "ATE: RMSE of position error, no alignment; RPE: translation RMSE over one frame (0.1 s), "
                     "evo's definition; metres"}
    for row in [r[0] for r in TABLE2_ROWS if (r[0], scenes[0]) in cells]:
        r = {}
        for sc in scenes:
            c = cells[row, sc]
            (ate, ate_std), (rpe, rpe_std) = _mean_std([x["ate_m"] for x in c]), _mean_std([x["rpe_m"] for x in c])
            r[sc] = {"ate_m": ate, "rpe_m": rpe, "ate_std": ate_std, "rpe_std": rpe_std,
                     "frames": c[0]["frames"], "route_m": c[0]["route_m"]}
        for key, group in (("average", evaluation), ("standin_average", standin)):
            if group:
                r[key] = _average_over_scenes({sc: cells[row, sc] for sc in group}, ("ate_m", "rpe_m"))
        table["rows"][row] = r
    kit = next(r[0] for r in TABLE2_ROWS if r[1] == "ours" and r[3] == "kit")
    table["scale_end"] = {sc: {"estimate": [x["scale_estimate"] for x in cells.get((kit, sc), [])],
                               "true": env.scene(sc).true_meters_per_pixel} for sc in scenes}
    table["scale_error"] = {r[0]: {sc: scale_errors(cells.get((r[0], sc), [])) for sc in scenes}
                            for r in TABLE2_ROWS if r[1] == "ours" and (r[0], scenes[0]) in cells}
    return table


def _average_over_scenes(per_scene: dict, keys: tuple) -> dict:
    """Per key the mean over scenes and the std over seeds of the per-seed mean over scenes (``ate_m`` ->
    ``ate_m``, ``ate_std``); ``per_scene`` maps a scene to its per-seed dicts, in seed order."""
    out = {}
    for k in keys:
        by_seed = np.array([[x[k] for x in c] for c in per_scene.values()], float)   # (scenes, seeds)
        out[k] = float(np.mean(by_seed))
        out[k.removesuffix("_m") + "_std"] = float(np.std(by_seed.mean(axis=0)))
    return out


def scale_errors(episodes: list[dict]) -> dict:
    """Ours' scale at the end of a route, per seed: its error against the true scale, the relative std
    the robot reported with it and the building's own scale along the route against the true one
    (:meth:`~fprepro.eval.recording.Recording.building_scale`; all in per cent; None where there is none)."""
    pct = lambda v: None if v is None else round(100.0 * v, 3)
    return {"error_pct": [pct(None if x["scale_estimate"] is None else x["scale_estimate"] / x["scale_true"] - 1)
                          for x in episodes],
            "reported_std_pct": [pct(x["scale_rel_std"]) for x in episodes],
            "building_pct": [pct(None if x.get("scale_building") is None else x["scale_building"] / x["scale_true"] - 1)
                             for x in episodes]}


def _nav_metrics(routes: list[dict]) -> dict:
    return {"sr": float(np.mean([r["success"] for r in routes])), "spl": float(np.mean([r["spl"] for r in routes])),
            "spl_first": float(routes[0]["spl"])}


def table3_from_rows(rows: list[dict]) -> dict:
    """Table III from tidy rows (one per route): per method and scene SR / SPL / SPL_first, mean and std
    over seeds, and the average over scenes (its std over the per-seed averages)."""
    cells = _cells(rows, "table3")
    scenes = list(dict.fromkeys(r["scene"] for r in rows if r["experiment"] == "table3"))
    seed_ids = sorted({r["seed_index"] for r in rows if r["experiment"] == "table3"})
    keys = ("sr", "spl", "spl_first")
    table = {"profile": rows[0]["profile"], "seeds": len(seed_ids), "scenes": scenes,
             "pose": {r.label: r.pose for r in TABLE3_ROWS}, "preset": {r.label: r.preset for r in TABLE3_ROWS},
             "rows": {},
             "note": "routes drawn the paper's way (reachable goals, geodesic 5-12 m; environment/nav_routes_paper.toml); "
                     "rows '(paper)': the paper's planners (straight edges of H, none of the kit's extensions), the "
                     "others the kit's (GVD polylines, blocked-edge pruning, hysteresis, stall recovery, stop "
                     "distance); pose source: ground-truth odometry, as in the paper (the robot is handed its true "
                     "pose and scale), except 'Ours, estimated pose': noisy odometry and the robot's own "
                     "localization and scale estimate (beyond the paper)"}
    for row in [r[0] for r in TABLE3_ROWS if (r[0], scenes[0]) in cells]:
        r, per_seed = {}, {}
        for sc in scenes:
            by_seed = [[x for x in cells[row, sc] if x["seed_index"] == i] for i in seed_ids]
            m = [_nav_metrics(routes) for routes in by_seed]
            per_seed[sc] = m
            r[sc] = {k: float(np.mean([x[k] for x in m])) for k in keys}
            r[sc].update({f"{k}_std": float(np.std([x[k] for x in m])) for k in keys})
            r[sc]["routes"] = [{k: x[k] for k in ("success", "path_m", "shortest_m", "spl", "time_s")}
                               for x in by_seed[0]]
        r["average"] = _average_over_scenes(per_seed, keys)
        table["rows"][row] = r
    return table


def scale_from_rows(rows: list[dict]) -> dict:
    """ATE against the scale handed to AMCL: per scene and s, mean and std over seeds; ours (never told s)
    once per scene."""
    cells = _cells(rows, "scale")
    scenes = list(dict.fromkeys(r["scene"] for r in rows if r["experiment"] == "scale"))
    out = {"profile": rows[0]["profile"], "seeds": len({r["seed_index"] for r in rows if r["experiment"] == "scale"}),
           "scales": list(SCALES_GIVEN), "scenes": scenes, "amcl": {}, "ours": {}}
    for sc in scenes:
        amcl = cells["AMCL", sc]
        out["amcl"][sc] = {repr(s): dict(zip(("ate_m", "ate_std"), _mean_std([x["ate_m"] for x in amcl
                                                                             if x["param"] == s])))
                           for s in SCALES_GIVEN}
        out["ours"][sc] = dict(zip(("ate_m", "ate_std"), _mean_std([x["ate_m"] for x in cells["ours", sc]])))
        out["ours"][sc]["scale"] = scale_errors(cells["ours", sc])
    return out


def kidnap_from_rows(rows: list[dict]) -> dict:
    """Kidnapping recovery time per method (seconds after the teleport until the error stays below 0.5 m):
    over scenes and seeds, the episodes that recovered and the mean and std of their recovery time."""
    kid = [r for r in rows if r["experiment"] == "kidnap"]
    out = {"profile": kid[0]["profile"], "seeds": len({r["seed_index"] for r in kid}),
           "scenes": list(dict.fromkeys(r["scene"] for r in kid)), "kidnap_at_s": KIDNAP_AT_S, "methods": {}}
    for label in KIDNAP_METHODS:
        eps = [r for r in kid if r["row"] == label]
        t = [r["recovered_after_frames"] * FRAME_S for r in eps if r["recovered_after_frames"] is not None]
        out["methods"][label] = {"episodes": len(eps), "recovered": len(t),
                                 "recovery_s": float(np.mean(t)) if t else None,
                                 "recovery_std_s": float(np.std(t)) if t else None}
    return out


def table_from_rows(experiment: str, rows: list[dict]) -> dict:
    if not rows:
        raise FpreproError(f"no episodes of experiment {experiment}")
    return {"table2": table2_from_rows, "table3": table3_from_rows, "scale": scale_from_rows,
            "kidnap": kidnap_from_rows, "discrepancy": discrepancy.discrepancy_from_rows}[experiment](rows)


def result_paths(experiment: str, profile: str, seeds: int, root: int = 0, tag: str = "") -> tuple[Path, Path]:
    """Where an experiment's tidy CSV and its table JSON go: ``results/sweeps/`` (``tag``: what sets a
    partial or swapped run apart, :meth:`SetupCache.signature` and the rows)."""
    stem = f"{experiment}_{profile}_seeds{seeds}_root{root}" + (f"_{tag}" if tag else "")
    d = results_dir("sweeps")
    return d / f"{stem}.csv", d / f"{stem}.json"


def design_tag(profile: str, design: str | None) -> str:
    """What sets a discrepancy design that is not the profile's apart in file names (else nothing)."""
    return f"{design}-design" if design and design != profile else ""


def run_csv(experiment: str, profile: str, seeds: int, root: int = 0, swapped: str = "", rows=None,
            design: str | None = None, scenes=None) -> Path:
    """The tidy CSV of a run (:func:`result_paths`, tagged by a swapped stage, the rows, a discrepancy
    design that is not the profile's and the scenes, when not the experiment's own)."""
    tag = "-".join(filter(None, [swapped, config_hash(sorted(rows))[:6] if rows is not None else "",
                                 design_tag(profile, design), "+".join(scenes) if scenes else ""]))
    return result_paths(experiment, profile, seeds, root, tag)[0]


def run_experiment(experiment: str, profile: str = "quick", seeds: int = 1, root: int = 0, scenes=None,
                   workers: int = 1, scheduler: str | None = None, progress=None, cache: SetupCache | None = None,
                   keep: dict | None = None, reuse: bool = False, out: Path | str | None = None,
                   rows=None, design: str | None = None) -> tuple[dict, list[dict]]:
    """``experiment``'s table and its tidy rows (serial with ``workers=1``, else on Dask).

    The rows are written to ``out`` (default :func:`result_paths`), with the kit's version
    (:func:`fprepro.paths.kit_version`) beside them; ``reuse`` loads them instead of running when that
    file is there from the same version of the kit and the same tasks (``keep`` needs the episodes
    themselves, so it always runs).  A run that is stopped part-way leaves a :class:`Checkpoint`
    (``out`` + ``.partial``); the next run of the same version takes its finished tasks from there.
    ``rows``: only these rows of the table; ``design``: the discrepancy sweep's worlds, when not the
    profile's (:func:`make_tasks`; the file names and the table say which)."""
    swapped = cache.signature() if cache is not None else ""
    if swapped and (workers > 1 or scheduler):
        raise FpreproError("a swapped stage (SetupCache with its own encoder, interpreter or environment) runs "
                           "in this process only; use workers=1")
    tasks = make_tasks(experiment, profile, seeds, root, scenes, cache.env if cache is not None else None, rows, design)
    csv_path = Path(out) if out else run_csv(experiment, profile, seeds, root, swapped, rows, design, scenes)
    stamp = csv_path.with_name(csv_path.name + ".version")
    version = run_version(tasks, swapped)
    if reuse and keep is None and csv_path.exists() and stamp.exists() and stamp.read_text() == version:
        tidy = read_csv(csv_path)
    else:
        checkpoint = Checkpoint(csv_path.with_name(csv_path.name + ".partial"), version)
        tidy = run_tasks(tasks, workers, scheduler, progress, cache, keep, checkpoint)
        write_csv(tidy, csv_path)
        stamp.write_text(version)
        checkpoint.remove()
    table = table_from_rows(experiment, tidy)
    table["root_seed"] = root
    if experiment == "discrepancy":
        table["design"] = design or profile
    return table, tidy


def run_version(tasks: list[EpisodeTask], swapped: str = "") -> str:
    """What a run's rows depend on: the kit's code (:func:`fprepro.paths.kit_version`), a swapped stage's
    signature, the tasks and their seeds; the stamp of its CSV and the first line of its checkpoint."""
    return config_hash({"kit": kit_version(), "swapped": swapped, "tasks": [t.label() for t in tasks],
                        "seeds": [t.seed for t in tasks]})


def table2(profile: str = "quick", seeds: int = 1, scenes=None, progress=print, standins: bool = True,
           cache: SetupCache | None = None, workers: int | None = None, scheduler: str | None = None,
           root: int = 0, reuse: bool = False, rows=None) -> dict:
    """Paper Table II (:func:`table2_from_rows`): every row on the evaluation scenes (``scenes``) and, with
    ``standins``, the office stand-ins."""
    env = load_environment()
    if scenes is None:
        scenes = tuple(env.evaluation_scenes) + (tuple(env.standin_scenes) if standins else ())
    table, _ = run_experiment("table2", profile, seeds, root, scenes, default_workers() if workers is None
                              else workers, scheduler, progress, cache, reuse=reuse, rows=rows)
    return table


def table3(profile: str = "quick", seeds: int = 1, progress=print, episodes: dict | None = None,
           workers: int | None = None, scheduler: str | None = None, root: int = 0, reuse: bool = False,
           cache: SetupCache | None = None, scenes=None, rows=None) -> dict:
    """Paper Table III (:func:`table3_from_rows`).  ``episodes`` (optional, a dict) receives every run's
    :class:`RouteResult` list under ``(row, scene, seed index)``, trajectories included, for figures."""
    keep = {} if episodes is not None else None
    table, _ = run_experiment("table3", profile, seeds, root, scenes, default_workers() if workers is None
                              else workers, scheduler, progress, cache, keep=keep, reuse=reuse, rows=rows)
    if episodes is not None:
        episodes.update({(t.row, t.scene, t.seed_index): results for t, results in keep.items()})
    return table


def write_figure(experiment: str, table: dict) -> Path | None:
    """The figure of a beyond-the-paper sweep (``scale``, ``kidnap``, ``discrepancy``) under ``results/figures/``."""
    from fprepro.eval import figures   # matplotlib: only when a figure is drawn
    draw = {"scale": figures.draw_scale_sweep, "kidnap": figures.draw_kidnap_recovery,
            "discrepancy": discrepancy.draw_discrepancy}.get(experiment)
    if draw is None:
        return None
    tag = design_tag(table["profile"], table.get("design"))
    path = results_dir("figures") / f"sweep_{experiment}_{table['profile']}{'_' + tag if tag else ''}.png"
    draw(table).savefig(path, dpi=110)
    return path
