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
import time
from pathlib import Path

from fprepro.paths import DATA, results_dir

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
