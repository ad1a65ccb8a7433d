"""``results/index.html``: the reproduction as a page to read without Jupyter (paper Tables II and III, the
gallery of plans the kit was not tuned on, figures).

Table II and Table III are read from ``results/tables/table{2,3}_PROFILE.json`` (written by the notebooks or
by ``python -m fprepro table2|table3``) and shown cell by cell beside the paper's numbers
(``data/paper_table{2,3}.json``) with the difference, kit minus paper.  Every PNG in ``results/figures/``
follows, and a link to each executed notebook exported to HTML (nbconvert) in ``results/notebooks/``.
The page says which profile it comes from; a quick run is labelled as such.
"""
from __future__ import annotations

import html
import json
import platform
import subprocess
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from fprepro.errors import FpreproError
from fprepro.paths import DATA, NOTEBOOKS, REPO, results_dir
from fprepro.timing import cores

TABLES = {  # table -> (title, metrics)
    "table2": ("Table II: localization, ATE / RPE (m, lower is better)", ("ate_m", "rpe_m")),
    "table3": ("Table III: navigation, SR / SPL / SPL_first (higher is better)", ("sr", "spl", "spl_first")),
}


def _paper_row(table: str, row: str) -> str | None:
    if table == "table2":
        # the localization harness pulls in torch and pybullet: loaded only when Table II is shown
        from fprepro.eval.localization import TABLE2_ROWS
        return {r[0]: r[4] for r in TABLE2_ROWS}.get(row, row)
    from fprepro.eval.navigation import TABLE3_ROWS   # pybullet: only when shown
    return {r.label: r.paper for r in TABLE3_ROWS}.get(row, row)


def _row_order(table: str, rows: dict) -> list[str]:
    """The table's rows in the paper's order (a table read back from JSON has them sorted by name)."""
    if table == "table2":
        from fprepro.eval.localization import TABLE2_ROWS as order   # torch, pybullet: only when shown
    else:
        from fprepro.eval.navigation import TABLE3_ROWS as order     # pybullet: only when shown
    known = [r[0] for r in order if r[0] in rows]
    return known + [r for r in rows if r not in known]


def comparison(table: str, kit: dict, paper: dict) -> list[list[str]]:
    """Rows of strings: method, then per (scene, metric) ``kit (paper, diff)``; a header row first."""
    _, metrics = TABLES[table]
    scenes = [c for c in list(kit["scenes"]) + list(kit.get("standins", [])) + ["average"]
              if any(c in r for r in kit["rows"].values())]
    head = ["method"] + [f"{sc} {m.replace('_m', '').upper()}" for sc in scenes for m in metrics]
    out = [head]
    for row in _row_order(table, kit["rows"]):
        values = kit["rows"][row]
        prow = paper["rows"].get(_paper_row(table, row) or "", {})
        cells = [row]
        for sc in scenes:
            p = prow.get(paper["scene_map"].get(sc, sc), {})
            for m in metrics:
                v = values.get(sc, {}).get(m)
                std = values.get(sc, {}).get(m.removesuffix("_m") + "_std") if kit.get("seeds", 1) > 1 else None
                text = "" if v is None else f"{v:.3f}" + (f" ± {std:.3f}" if std is not None else "")
                cells.append(text + (f" ({p[m]:.3f}, {v - p[m]:+.3f})" if v is not None and m in p else ""))
        out.append(cells)
    return out


def html_table(rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows[1:])
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def gallery_section(path: Path) -> list[str]:
    """The gallery of plans the kit was not tuned on (notebook 11, :mod:`fprepro.experiments.gallery`), if run."""
    if not path.exists():
        return []
    # the gallery's columns live with the gallery: loaded only when it is shown
    from fprepro.experiments.gallery import COLUMNS, average_cells, row_cells
    table = json.loads(path.read_text())
    rows = [[t for t, _ in COLUMNS]] + [row_cells(r) for r in table["rows"]] + [average_cells(table)]
    return ["<h2>Gallery: plans the kit was not tuned on</h2>", html_table(rows),
            f"<p class='note'>{html.escape(table['note'])}</p>"]


def export_notebooks(folder: Path) -> list[Path]:
    """Each executed notebook in ``folder`` as HTML beside it (nbconvert); the HTML paths."""
    # nbconvert is heavy: loaded only when notebooks are exported
    import nbformat
    from nbconvert import HTMLExporter
    exporter, out = HTMLExporter(), []
    for book in sorted(folder.glob("[0-9][0-9]_*.ipynb")):
        body, _ = exporter.from_notebook_node(nbformat.read(book, as_version=4))
        path = book.with_suffix(".html")
        path.write_text(body, encoding="utf-8")
        out.append(path)
    return out


def write_index(profile: str, results: Path | None = None, timings: dict | None = None) -> Path:
    """Write ``results/index.html`` for ``profile`` from what is in ``results/`` now; its path."""
    results = Path(results or results_dir())
    parts = [f"<h1>fprepro: reproduction of <i>Spatial Graph-based Localization and Navigation on Scaleless "
             f"Floorplan</i></h1><p class='profile'>Profile: <b>{html.escape(profile)}</b>"
             + (" (the quick profile: small routes and one seed, a check that everything runs; "
                "<code>python -m fprepro reproduce --profile full</code> is the paper-scale run)" if profile == "quick"
                else "") + f". Written {time.strftime('%Y-%m-%d %H:%M')}.</p>",
             "<p>Each cell: the kit's value ± its std over seeds when there are several (the paper's value, kit minus "
             "paper).</p>"]
    for table, (title, _) in TABLES.items():
        path = results / "tables" / f"{table}_{profile}.json"
        parts.append(f"<h2>{html.escape(title)}</h2>")
        if not path.exists():
            parts.append(f"<p class='missing'>{path.name} is missing: run its notebook or "
                         f"<code>python -m fprepro {table} --profile {profile}</code>.</p>")
            continue
        kit = json.loads(path.read_text())
        paper = json.loads((DATA / f"paper_{table}.json").read_text())
        parts.append(html_table(comparison(table, kit, paper)))
        parts.append(f"<p class='note'>{html.escape(str(kit.get('note', '')))} Seeds: {kit.get('seeds')}.</p>")
    parts += gallery_section(results / "tables" / f"gallery_{profile}.json")
    books = sorted((results / "notebooks").glob("[0-9][0-9]_*.html"))
    if books:
        items = "".join(f"<li><a href='notebooks/{b.name}'>{b.stem}</a>"
                        + (f" ({timings[b.stem]:.0f} s)" if timings and b.stem in timings else "") + "</li>"
                        for b in books)
        parts.append(f"<h2>Executed notebooks</h2><ul>{items}</ul>")
    figures = sorted((results / "figures").glob("*.png"))
    parts.append("<h2>Figures</h2>" + "".join(
        f"<figure><img src='figures/{f.name}' alt='{f.stem}'><figcaption>{f.stem}</figcaption></figure>"
        for f in figures))
    style = ("body{font-family:sans-serif;max-width:1400px;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;font-size:12px;margin-bottom:.5em}"
             "td,th{border:1px solid #bbb;padding:3px 6px;text-align:right}td:first-child,th:first-child{text-align:left}"
             "figure{display:inline-block;margin:.5em;vertical-align:top}img{max-width:640px;border:1px solid #ddd}"
             ".profile{background:#ffd;padding:.4em}.missing{color:#a00}")
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>fprepro reproduction ({profile})</title>"
            f"<style>{style}</style></head><body>{''.join(parts)}</body></html>")
    out = results / "index.html"
    out.write_text(page, encoding="utf-8")
    return out


# ---- docs/results.md: the run's numbers with where they came from, and the README's block copied from it ----

RESULTS_BEGIN, RESULTS_END = "<!-- results:begin -->", "<!-- results:end -->"
NOT_RECORDED = "not recorded"


@dataclass(frozen=True)
class RunRecord:
    """Where a run's numbers came from: what ran (profile, commit, kit version), when, on what, how long.
    ``notebooks``: each notebook's seconds in its last run of the profile; ``executed``: those this run
    executed (the others were done before from the same notebook, profile and kit)."""
    profile: str
    commit: str
    date: str
    machine: str
    wall_s: float | None
    jobs: int | None
    notebooks: dict
    executed: tuple = ()
    kit: str = NOT_RECORDED

    @property
    def seconds_note(self) -> str:
        return NOT_RECORDED if self.wall_s is None else f"{self.wall_s / 60:.1f} min ({self.wall_s:.0f} s)"


def git_commit(repo: Path = REPO) -> str:
    """HEAD's short hash, ``+edits`` when tracked files differ from it; :data:`NOT_RECORDED` outside git."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short=10", "HEAD"], cwd=repo, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=repo,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return NOT_RECORDED
    return head + (" +edits" if dirty else "")


def machine_description() -> str:
    """Cores this process may use, the CPU model (``/proc/cpuinfo``), the OS."""
    model = "unknown CPU"
    info = Path("/proc/cpuinfo")
    if info.exists():
        model = next((line.split(":", 1)[1].strip() for line in info.read_text().splitlines()
                      if line.startswith("model name")), model)
    return f"{cores()} cores, {model}, {platform.system()} {platform.release()}"


def run_record(profile: str, wall_s: float | None, notebooks: dict, executed=(), jobs: int | None = None,
               kit: str = NOT_RECORDED) -> RunRecord:
    """The record of a run that ends now on this machine at this checkout."""
    return RunRecord(profile=profile, commit=git_commit(), date=time.strftime("%Y-%m-%d %H:%M %Z"),
                     machine=machine_description(), wall_s=None if wall_s is None else round(wall_s, 1),
                     jobs=jobs, notebooks={k: round(float(v), 1) for k, v in sorted(notebooks.items())},
                     executed=tuple(sorted(executed)), kit=kit)


def record_path(profile: str, results: Path | None = None) -> Path:
    return Path(results or results_dir()) / f"run_{profile}.json"


def write_run_record(record: RunRecord, results: Path | None = None) -> Path:
    path = record_path(record.profile, results)
    path.write_text(json.dumps(asdict(record), indent=1, sort_keys=True) + "\n")
    return path


def read_run_record(profile: str, results: Path | None = None) -> RunRecord:
    """The last run's record of ``profile``; without one (results from before records were kept), what
    ``results/`` itself says: each notebook's last time from ``notebooks/stamps.json``, the rest not recorded."""
    path = record_path(profile, results)
    if path.exists():
        data = json.loads(path.read_text())
        return RunRecord(**{**data, "executed": tuple(data.get("executed", ()))})
    stamps = Path(results or results_dir()) / "notebooks" / "stamps.json"
    times = {Path(k).stem: v["seconds"] for k, v in (json.loads(stamps.read_text()) if stamps.exists() else {}).items()
             if v.get("profile") == profile}
    tables = [p for p in (Path(results or results_dir()) / "tables").glob(f"*_{profile}.json")]
    date = (time.strftime("%Y-%m-%d %H:%M %Z", time.localtime(max(p.stat().st_mtime for p in tables)))
            + " (the tables' file time)") if tables else NOT_RECORDED
    return RunRecord(profile=profile, commit=NOT_RECORDED, date=date, machine=NOT_RECORDED, wall_s=None,
                     jobs=None, notebooks=times)


def markdown_table(rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])] + \
           ["| " + " | ".join(c.replace("|", "/") for c in r) + " |" for r in rows[1:]]


def _read_table(table: str, profile: str, results: Path) -> tuple[dict, dict] | None:
    path = results / "tables" / f"{table}_{profile}.json"
    if not path.exists():
        return None
    return json.loads(path.read_text()), json.loads((DATA / f"paper_{table}.json").read_text())


def glance_rows(table: str, kit: dict, paper: dict) -> list[list[str]]:
    """The table's average over its scenes, each metric as ``kit (paper)``: one row per method, paper's order."""
    _, metrics = TABLES[table]
    out = [["method"] + [m.removesuffix("_m").upper().replace("SPL_FIRST", "SPL_first") for m in metrics]]
    for row in _row_order(table, kit["rows"]):
        avg = kit["rows"][row].get("average", {})
        prow = paper["rows"].get(_paper_row(table, row) or "", {}).get("average", {})
        digits = 3 if table == "table2" else 2
        cells = []
        for m in metrics:
            v = avg.get(m)
            std = avg.get(m.removesuffix("_m") + "_std") if kit.get("seeds", 1) > 1 else None
            text = "–" if v is None else f"{v:.{digits}f}" + (f" ± {std:.{digits}f}" if std is not None else "")
            cells.append(text + (f" ({prow[m]:.{digits}f})" if m in prow else ""))
        out.append([row] + cells)
    return out


def glance_block(profile: str, results: Path, record: RunRecord) -> list[str]:
    """Table II and Table III at a glance, the lines the README copies between its markers."""
    where = (f"`{record.profile}` profile of {record.date}; `docs/results.md` has every cell and where it came "
             f"from (the run's commit, machine and time).")
    lines = [RESULTS_BEGIN, f"*Generated by `python -m fprepro report` from the {where}*", ""]
    if profile == "quick":
        lines += ["**Quick profile**: one shortest route, one seed — a check that everything runs, not the "
                  "paper-scale result (`python -m fprepro reproduce --profile full`).", ""]
    for table, heading, note in (
            ("table2", "Table II, localization: ATE / RPE in metres, average over the evaluation scenes "
                       "(lower is better)", ""),
            ("table3", "Table III, navigation: SR / SPL / SPL_first, average over the evaluation scenes "
                       "(higher is better)",
             "`(paper)` rows plan as the paper describes; the others with the kit's extensions, all handed the "
             "true pose as in the paper. `Ours, estimated pose` is the whole scaleless system: noisy odometry "
             "and the robot's own localization and scale (one scene's routes: `python -m fprepro navigate "
             "--scene hm3d_1 --pose estimated`).")):
        lines.append(f"{heading}; kit (paper):")
        lines.append("")
        read = _read_table(table, profile, results)
        if read is None:
            lines += [f"*{table}_{profile}.json was not computed in this run.*", ""]
            continue
        kit, paper = read
        lines += markdown_table(glance_rows(table, kit, paper))
        scenes = ", ".join(kit["scenes"])
        lines += ["", f"Scenes: {scenes}; seeds: {kit.get('seeds')}." + (f" {note}" if note else ""), ""]
    return lines + [RESULTS_END]


def notebook_rows(record: RunRecord) -> list[list[str]]:
    budget = 90.0 if record.profile == "quick" else None   # fprepro.reproduce.NOTEBOOK_BUDGET_S (harness rank)
    rows = [["notebook", "seconds", "in this run" if record.executed else "run"]]
    for stem, seconds in record.notebooks.items():
        over = " (over the 90 s budget)" if budget is not None and seconds > budget else ""
        ran = ("yes" if stem in record.executed else "done before, same kit") if record.executed else "last run"
        rows.append([stem, f"{seconds:.0f}{over}", ran])
    return rows


def results_markdown(profile: str, results: Path | None = None, record: RunRecord | None = None) -> str:
    """``docs/results.md``: the run's header, Table II and III at a glance (the README's block), every cell of
    both beside the paper's, the gallery, the notebooks' times."""
    results = Path(results or results_dir())
    record = record or read_run_record(profile, results)
    seeds = {t: (_read_table(t, profile, results) or ({},))[0].get("seeds") for t in TABLES}
    lines = ["# Results", "",
             "Generated by `python -m fprepro report` (and at the end of `python -m fprepro reproduce`) from the "
             "tables the run wrote to `results/`; do not edit by hand.", "",
             "| run | |", "|---|---|",
             f"| profile | {profile}" + (" (a first look: one shortest route, one seed)" if profile == "quick" else "")
             + " |",
             f"| commit | {record.commit} |", f"| date | {record.date} |", f"| machine | {record.machine} |",
             f"| seeds | Table II: {seeds['table2']}, Table III: {seeds['table3']} "
             "(`SeedSequence(0).spawn(N)`) |",
             f"| wall time | {record.seconds_note}" + (f", {record.jobs} notebooks at once" if record.jobs else "")
             + " |",
             f"| kit version | {record.kit} |", "",
             "## At a glance", ""]
    lines += glance_block(profile, results, record)
    lines += ["", "## Every cell", "",
              "Each cell: the kit's value ± its std over seeds when there are several (the paper's value, kit "
              "minus paper).", ""]
    for table, (title, _) in TABLES.items():
        read = _read_table(table, profile, results)
        lines += [f"### {title}", ""]
        if read is None:
            lines += [f"*{table}_{profile}.json is missing.*", ""]
            continue
        kit, paper = read
        lines += markdown_table(comparison(table, kit, paper)) + ["", str(kit.get("note", "")), ""]
    gallery = results / "tables" / f"gallery_{profile}.json"
    if gallery.exists():
        from fprepro.experiments.gallery import gallery_markdown   # the gallery's columns live with the gallery
        table = json.loads(gallery.read_text())
        lines += ["### Gallery: plans the kit was not tuned on", "", gallery_markdown(table), ""]
    lines += ["## Notebooks", ""]
    lines += markdown_table(notebook_rows(record)) if record.notebooks else ["*No notebook times recorded.*"]
    missing = [b.stem for b in sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")) if b.stem not in record.notebooks]
    if missing:
        lines += ["", f"No time of the {profile} profile recorded for: {', '.join(missing)}."]
    return "\n".join(lines).rstrip() + "\n"


def block_of(text: str, where: str = "text") -> str:
    """The lines between :data:`RESULTS_BEGIN` and :data:`RESULTS_END`, markers included."""
    start, end = text.find(RESULTS_BEGIN), text.find(RESULTS_END)
    if start < 0 or end < start:
        raise FpreproError(f"{where} has no {RESULTS_BEGIN} ... {RESULTS_END} block")
    return text[start:end + len(RESULTS_END)]


def write_results(profile: str, results: Path | None = None, docs: Path | None = None,
                  readme: Path | None = None, record: RunRecord | None = None) -> tuple[Path, Path]:
    """Write ``docs/results.md`` and copy its block into the README between the markers; both paths.  A README
    without the markers is refused before anything is written."""
    readme = Path(readme or REPO / "README.md")
    old = readme.read_text()
    body = results_markdown(profile, results, record)
    new = old.replace(block_of(old, str(readme)), block_of(body))
    out = Path(docs or REPO / "docs") / "results.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(body, encoding="utf-8")
    readme.write_text(new, encoding="utf-8")
    return out, readme
