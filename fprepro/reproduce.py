"""``python -m fprepro reproduce``: run every notebook headless with papermill, side by side where their inputs allow.

Executed notebooks go to ``results/notebooks/`` (and as HTML beside them), figures to
``results/figures/`` (the notebooks save them there), and ``results/index.html`` shows Table II and
Table III beside the paper's numbers with every figure (:mod:`fprepro.experiments.report`).  The profile (``quick`` or ``full``) is passed
as the ``profile`` parameter and as ``FPREPRO_PROFILE``.  The run's record (commit, date, machine, wall time,
each notebook's time) goes to ``results/run_PROFILE.json``; a run of every notebook then writes
``docs/results.md`` from the tables it computed and copies its block into README.md (``python -m fprepro
report`` does the same from what ``results/`` holds).

Every core busy: up to ``--jobs`` notebooks run at once (default: the machine's cores), longest expected
first (the last run's time of each); a notebook starts only when the notebooks it reads from
(:data:`READS`) have finished.  With more than one at once, every kernel runs one BLAS / OpenMP / torch
thread (:data:`THREAD_VARIABLES`): the notebooks and their Dask workers fill the cores, and a second thread
per process would only contend; in the quick profile each notebook then runs its tables in its own process
(:data:`SIDE_BY_SIDE_WORKERS`).  One line is printed per notebook as it finishes, with its time beside the
profile's budget per notebook (:data:`NOTEBOOK_BUDGET_S`), and at the end the run's CPU use: user + sys
time of this process and all it started, over wall time x cores.

The cache (``FPREPRO_CACHE``) stays bounded: entries made by other versions of the code are pruned at the
start (:func:`fprepro.eval.cache.prune_cache`) and its size is printed at the end.

Resumable: a notebook executed before from the same notebook file, profile and version of the kit
(:func:`fprepro.paths.kit_version`: the package's source, ``environment/``, ``data/``) is skipped;
``results/notebooks/stamps.json`` holds what each executed copy was made from.  ``--force`` reruns all.
The tables inside the notebooks are cached the same way (:func:`fprepro.experiments.sweep.run_experiment`), and
a table stopped part-way resumes from its checkpoint: the finished episodes (with their routes, for notebook 08's
figures) are not run again.
"""
from __future__ import annotations

import json
import os
import resource
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path

from fprepro.console import HEADLESS_ENV, quiet_fds
from fprepro.errors import FpreproError
from fprepro.paths import NOTEBOOKS, config_hash, file_sha256, kit_version, results_dir
from fprepro.timing import WORKERS_ENV, cores

# What a notebook reads that another notebook writes: it starts only after those have finished.
# 09 reuses Table II (written by 06) and Table III (written by 08) from results/tables instead of recomputing them.
READS = {"09_reproduce_tables": ("06_particle_filter", "08_navigation")}
# Without a last run's times (a fresh clone), the order of expected cost: what 09 reads first, then the rest
COSTLIEST_FIRST = ("06_particle_filter", "08_navigation", "10_swap_a_stage", "09_reproduce_tables",
                   "11_your_floorplan", "04_contrastive_training", "03_perception")
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
# A notebook's sweep workers (FPREPRO_WORKERS) while notebooks run side by side; None: one per core.  Quick: its
# own process -- a first look's tables are too short for a LocalCluster's start and set-up loading to pay
# beside another notebook (measured in docs/architecture.md).  Full: a cluster, as its long tables end alone.
SIDE_BY_SIDE_WORKERS = {"quick": 1, "full": None}
NOTEBOOK_BUDGET_S = {"quick": 90.0, "full": None}     # the most one notebook may take (quick: a first look)
RUN_BUDGET_MIN = {"quick": 8.0, "full": 90.0}          # the whole run, set-up included (README)


def notebooks() -> list:
    return sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))


def notebook_parameters(book: Path, profile: str) -> dict:
    """The papermill parameters for ``book``: ``profile`` if its ``parameters`` cell declares one
    (a notebook without a quick/full difference has none)."""
    cells = json.loads(Path(book).read_text())["cells"]
    declared = "".join("".join(c["source"]) for c in cells if "parameters" in c["metadata"].get("tags", []))
    return {"profile": profile} if "profile" in declared else {}


def add_commands(sub) -> None:
    p = sub.add_parser("reproduce", help="run every notebook headless (papermill) into results/",
                       description="Execute notebooks/NN_*.ipynb with papermill, side by side where their inputs "
                                   "allow; executed copies go to results/notebooks/, figures to results/figures/.")
    p.add_argument("--profile", choices=("quick", "full"), default="quick",
                   help="quick: a first look, every section at small size; full: the paper-scale run")
    p.add_argument("--only", nargs="*", default=None, metavar="NN",
                   help="run only the notebooks whose number is given (e.g. 01 02)")
    p.add_argument("--force", action="store_true", help="rerun every notebook, even those already run from "
                   "the same notebook, profile and version of the kit")
    p.add_argument("--jobs", type=int, default=None,
                   help="notebooks run at once (default: the machine's cores)")
    p.set_defaults(func=run_reproduce)
    r = sub.add_parser("report", help="write docs/results.md and the README's results block from results/",
                       description="docs/results.md from the tables in results/ (headed by the run's commit, date, "
                                   "machine, profile, seeds and wall time: results/run_PROFILE.json) and its "
                                   "at-a-glance block copied into README.md between the results markers.")
    r.add_argument("--profile", choices=("quick", "full"), default="quick", help="whose tables (default quick)")
    r.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if README's block differs from docs/results.md's")
    r.set_defaults(func=run_report)


def run_report(args) -> int:
    from fprepro.experiments.report import block_of, write_results   # torch, pybullet: only for this command
    from fprepro.paths import REPO
    if args.check:
        readme, docs = REPO / "README.md", REPO / "docs" / "results.md"
        if not docs.exists():
            raise FpreproError(f"{docs} does not exist: run python -m fprepro report")
        same = block_of(readme.read_text(), str(readme)) == block_of(docs.read_text(), str(docs))
        print(f"README's results block {'is' if same else 'differs from'} the one in {docs}")
        return 0 if same else 1
    docs, readme = write_results(args.profile)
    print(f"written: {docs}; the block copied into {readme}")
    return 0


def stage_key(book: Path, profile: str, kit: str) -> str:
    """What an executed notebook was made from: the notebook file, the profile, the kit's version."""
    return config_hash({"notebook": file_sha256(book), "profile": profile, "kit": kit})


def read_stamps(out: Path) -> dict:
    path = out / "stamps.json"
    return json.loads(path.read_text()) if path.exists() else {}


def write_stamps(out: Path, stamps: dict) -> None:
    tmp = out / "stamps.json.tmp"
    tmp.write_text(json.dumps(stamps, indent=1, sort_keys=True) + "\n")
    tmp.replace(out / "stamps.json")


def ready(book: Path, pending: set) -> bool:
    """Whether ``book`` may start: none of the notebooks it reads (:data:`READS`) is still to run."""
    return not any(dep in pending for dep in READS.get(book.stem, ()))


def schedule_order(books: list, stamps: dict) -> list:
    """``books`` longest expected first: by the last run's seconds when every one has them, else in the order
    of :data:`COSTLIEST_FIRST` (the rest by number)."""
    if all(b.name in stamps for b in books):
        return sorted(books, key=lambda b: (-stamps[b.name]["seconds"], b.name))
    rank = {stem: i for i, stem in enumerate(COSTLIEST_FIRST)}
    return sorted(books, key=lambda b: (rank.get(b.stem, len(rank)), b.name))


def cpu_seconds() -> float:
    """User + sys seconds of this process and of every process it started that has ended."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def budget_note(seconds: float, profile: str) -> str:
    budget = NOTEBOOK_BUDGET_S[profile]
    if budget is None:
        return ""
    return f" (budget {budget:.0f} s{'' if seconds <= budget else ': OVER'})"


def execute(book: Path, out: Path, profile: str) -> float:
    """Run one notebook with papermill into ``out``; its wall seconds."""
    import papermill as pm   # loaded only for this command (it pulls in nbclient, jupyter)
    t = time.perf_counter()
    pm.execute_notebook(str(book), str(out / book.name), parameters=notebook_parameters(book, profile),
                        cwd=str(book.parent), progress_bar=False, kernel_name="python3")
    return time.perf_counter() - t


def side_by_side_environment(profile: str, jobs: int, environ) -> dict:
    """What the kernels' environment gets with ``jobs`` notebooks at once: with more than one, one thread per
    process (:data:`THREAD_VARIABLES`) and the profile's sweep workers (:data:`SIDE_BY_SIDE_WORKERS`), unless
    ``environ`` already sets ``FPREPRO_WORKERS`` (a user's choice stays theirs)."""
    if jobs <= 1:
        return {}
    env = {name: "1" for name in THREAD_VARIABLES}
    workers = SIDE_BY_SIDE_WORKERS[profile]
    if workers is not None and not environ.get(WORKERS_ENV):
        env[WORKERS_ENV] = str(workers)
    return env


def run_reproduce(args) -> int:
    books = notebooks()
    if args.only:
        books = [b for b in books if b.name[:2] in set(args.only)]
        if not books:
            raise FpreproError(f"no notebook numbered {' '.join(args.only)} in {NOTEBOOKS}")
    jobs = args.jobs or cores()
    if jobs < 1:
        raise FpreproError(f"--jobs must be at least 1, got {jobs}")
    out = results_dir("notebooks")
    os.environ.update(side_by_side_environment(args.profile, jobs, os.environ))
    os.environ["FPREPRO_PROFILE"] = args.profile
    os.environ[HEADLESS_ENV] = "1"          # no live widgets under papermill (console.headless)
    from fprepro.eval.cache import prune_report, size_report   # recording and dataset code: only for this command
    print(prune_report(), flush=True)       # the cache stays bounded: entries of other versions go
    timings, stamps, kit = {}, read_stamps(out), kit_version()
    start, cpu0 = time.perf_counter(), cpu_seconds()
    todo = []
    for book in books:
        done = stamps.get(book.name, {})
        if not args.force and done.get("key") == stage_key(book, args.profile, kit) and (out / book.name).exists():
            print(f"{book.name}: done before from the same notebook, profile and kit "
                  f"({done['seconds']:.0f} s then); skipped -> {out / book.name}", flush=True)
        else:
            todo.append(book)
    run_side_by_side(schedule_order(todo, stamps), jobs, out, args.profile, stamps, kit, timings, start, len(books))
    from fprepro.experiments.report import export_notebooks, write_index   # nbconvert: loaded only for this command
    export_notebooks(out)
    earlier = {Path(name).stem: v["seconds"] for name, v in stamps.items() if v.get("profile") == args.profile}
    index = write_index(args.profile, timings={**earlier, **timings})   # every notebook's last run of the profile
    wall = time.perf_counter() - start
    record = write_record(args, wall, {**earlier, **timings}, timings, jobs, kit)
    share = (cpu_seconds() - cpu0) / max(wall * cores(), 1e-9)
    print(f"{len(timings)} notebook(s) executed, {len(books) - len(timings)} skipped as done before, in "
          f"{wall / 60:.1f} min on {jobs} at once; CPU use {100 * share:.0f} % of {cores()} cores; figures in "
          f"{results_dir('figures')}; the page: {index}")
    print(size_report())
    print(record)
    return 0


def write_record(args, wall: float, last: dict, executed: dict, jobs: int, kit: str) -> str:
    """The run's record (``results/run_PROFILE.json``) and, for a run of every notebook, ``docs/results.md`` and
    the README's block from it; one line saying what was written."""
    from fprepro.experiments.report import run_record, write_results, write_run_record   # torch: this command only
    record = run_record(args.profile, wall, last, executed, jobs, kit)
    path = write_run_record(record)
    if args.only:
        return f"the run's record: {path} (a run of some notebooks: docs/results.md left as it is)"
    docs, readme = write_results(args.profile, record=record)
    return f"the run's record: {path}; its numbers: {docs}, copied into {readme}"


def run_side_by_side(todo: list, jobs: int, out: Path, profile: str, stamps: dict, kit: str, timings: dict,
                     start: float, total: int) -> None:
    """Execute ``todo`` (in that order of preference) ``jobs`` at a time, each once the notebooks it reads have
    finished; stamps each as it finishes and prints one line.  The first failure stops new starts and is raised
    once the running ones have finished."""
    pending, running, failure = {b.stem for b in todo}, {}, None
    queue = list(todo)
    with quiet_fds(stdout=False, stderr=True), ThreadPoolExecutor(max_workers=jobs) as pool:   # kernels' warnings
        while queue or running:
            while failure is None and queue and len(running) < jobs:
                book = next((b for b in queue if ready(b, pending)), None)
                if book is None:
                    break
                queue.remove(book)
                running[pool.submit(execute, book, out, profile)] = book
            if not running:
                break
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                book = running.pop(fut)
                pending.discard(book.stem)
                if fut.exception() is not None:
                    failure = failure or fut.exception()
                    continue
                seconds = fut.result()
                timings[book.stem] = seconds          # only this loop writes them: the pool's threads just execute
                stamps[book.name] = {"key": stage_key(book, profile, kit), "seconds": round(seconds, 1),
                                     "profile": profile}
                write_stamps(out, stamps)
                print(f"[{len(timings)}/{total}] {book.name}: ok in {seconds:.0f} s{budget_note(seconds, profile)} "
                      f"({(time.perf_counter() - start) / 60:.1f} min so far) -> {out / book.name}", flush=True)
            if failure is not None and not running:
                break
    if failure is not None:
        raise failure
