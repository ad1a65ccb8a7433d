"""Normalise the committed notebooks: outputs and execution counts stripped, run metadata dropped, stable ids.

    python tools/clean_notebooks.py            # rewrite notebooks/*.ipynb in place
    python tools/clean_notebooks.py --check    # exit 1 and name the notebooks that are not clean

The notebooks themselves are the source (edit them in JupyterLab); run this before committing.
``tests/test_notebooks.py`` checks that every committed notebook is clean.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
RUN_METADATA = ("papermill", "execution", "widgets", "collapsed", "scrolled", "ExecuteTime")


def clean(nb: dict, prefix: str) -> dict:
    """``nb`` (nbformat 4 JSON) without outputs or run metadata; cells without an id get ``prefix-NN``."""
    out = json.loads(json.dumps(nb))
    for key in RUN_METADATA:
        out.get("metadata", {}).pop(key, None)
    seen = set()
    for i, cell in enumerate(out["cells"]):
        for key in RUN_METADATA:
            cell.get("metadata", {}).pop(key, None)
        if cell["cell_type"] == "code":
            cell["outputs"], cell["execution_count"] = [], None
        if not cell.get("id") or cell["id"] in seen:
            cell["id"] = f"{prefix}-{i:02d}"
        seen.add(cell["id"])
    return out


def dump(nb: dict) -> str:
    return json.dumps(nb, indent=1, ensure_ascii=False) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only report notebooks that are not clean")
    args = ap.parse_args()
    dirty = []
    for path in sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")):
        text = path.read_text()
        want = dump(clean(json.loads(text), path.name[:2]))
        if want != text:
            dirty.append(path.name)
            if not args.check:
                path.write_text(want)
    if args.check and dirty:
        print("not clean (run python tools/clean_notebooks.py):", ", ".join(dirty), file=sys.stderr)
        return 1
    print(("cleaned: " + ", ".join(dirty)) if dirty else "all notebooks clean")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
