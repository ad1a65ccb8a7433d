"""``python -m fprepro reproduce``: run every notebook headless with papermill.

Executed notebooks go to ``results/notebooks/`` (and as HTML beside them), figures to
``results/figures/`` (the notebooks save them there), and ``results/index.html`` shows Table II and
Table III beside the paper's numbers with every figure (:mod:`fprepro.eval.report`).  The profile (``quick`` or ``full``) is passed
as the ``profile`` parameter and as ``FPREPRO_PROFILE``.

Resumable: a notebook executed before from the same notebook file, profile and version of the kit
(:func:`fprepro.paths.kit_version`: the package's source, ``environment/``, ``data/``) is skipped;
``results/notebooks/stamps.json`` holds what each executed copy was made from.  ``--force`` reruns all.
The tables inside the notebooks are cached the same way (:func:`fprepro.eval.sweep.run_experiment`).
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

from fprepro.console import HEADLESS_ENV, quiet_fds
from fprepro.errors import FpreproError
from fprepro.paths import NOTEBOOKS, config_hash, file_sha256, kit_version, results_dir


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
                       description="Execute notebooks/NN_*.ipynb in order with papermill; executed copies "
                                   "go to results/notebooks/, figures to results/figures/.")
    p.add_argument("--profile", choices=("quick", "full"), default="quick",
                   help="quick: a minute or two per notebook; full: the paper-scale run")
    p.add_argument("--only", nargs="*", default=None, metavar="NN",
                   help="run only the notebooks whose number is given (e.g. 01 02)")
    p.add_argument("--force", action="store_true", help="rerun every notebook, even those already run from "
                   "the same notebook, profile and version of the kit")
    p.set_defaults(func=run_reproduce)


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


def run_reproduce(args) -> int:
    import papermill as pm   # loaded only for this command (it pulls in nbclient, jupyter)
    books = notebooks()
    if args.only:
        books = [b for b in books if b.name[:2] in set(args.only)]
        if not books:
            raise FpreproError(f"no notebook numbered {' '.join(args.only)} in {NOTEBOOKS}")
    out = results_dir("notebooks")
    os.environ["FPREPRO_PROFILE"] = args.profile
    os.environ[HEADLESS_ENV] = "1"          # no live widgets under papermill (console.headless)
    timings, stamps, kit = {}, read_stamps(out), kit_version()
    start = time.perf_counter()
    for n, book in enumerate(books, 1):
        key = stage_key(book, args.profile, kit)
        done = stamps.get(book.name, {})
        if not args.force and done.get("key") == key and (out / book.name).exists():
            print(f"[{n}/{len(books)}] {book.name}: done before from the same notebook, profile and kit "
                  f"({done['seconds']:.0f} s then); skipped -> {out / book.name}", flush=True)
            continue
        t = time.perf_counter()
        with quiet_fds(stdout=False, stderr=True):     # the kernel's start-up warnings; failures still raise
            pm.execute_notebook(str(book), str(out / book.name), parameters=notebook_parameters(book, args.profile),
                                cwd=str(book.parent), progress_bar=False, kernel_name="python3")
        timings[book.stem] = time.perf_counter() - t
        stamps[book.name] = {"key": key, "seconds": round(timings[book.stem], 1), "profile": args.profile}
        write_stamps(out, stamps)
        print(f"[{n}/{len(books)}] {book.name}: ok in {timings[book.stem]:.0f} s "
              f"({(time.perf_counter() - start) / 60:.1f} min so far) -> {out / book.name}", flush=True)
    from fprepro.eval.report import export_notebooks, write_index   # nbconvert: loaded only for this command
    export_notebooks(out)
    earlier = {Path(name).stem: v["seconds"] for name, v in stamps.items() if v.get("profile") == args.profile}
    index = write_index(args.profile, timings={**earlier, **timings})   # every notebook's last run of the profile
    ran = sum(b.stem in timings for b in books)
    print(f"{ran} notebook(s) executed, {len(books) - ran} skipped as done before; figures in "
          f"{results_dir('figures')}; the page: {index}")
    return 0
