"""Every notebook runs top to bottom in a fresh kernel in the quick profile (papermill).

A notebook's assertions check its section's claims, so a notebook run is a test.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fprepro.console import HEADLESS_ENV
from fprepro.reproduce import READS, notebook_parameters, notebooks

ROOT = Path(__file__).resolve().parent.parent


def chains() -> list[list[Path]]:
    """Every notebook once, a notebook that reads others (``fprepro.reproduce.READS``) after them in one chain,
    as ``reproduce`` runs them: 09 reuses the Table II and Table III that 06 and 08 computed."""
    books = {b.stem: b for b in notebooks()}
    readers = {stem: [books[d] for d in deps if d in books] + [books[stem]] for stem, deps in READS.items()
               if stem in books}
    inside = {b.stem for chain in readers.values() for b in chain}
    return list(readers.values()) + [[b] for stem, b in books.items() if stem not in inside]


@pytest.mark.parametrize("chain", chains(), ids=lambda c: "+".join(b.name for b in c))
def test_notebook_runs(chain, tmp_path):
    import papermill as pm
    os.environ["FPREPRO_PROFILE"] = "quick"
    os.environ[HEADLESS_ENV] = "1"          # no live widgets under papermill (fprepro.console.headless)
    for book in chain:
        pm.execute_notebook(str(book), str(tmp_path / book.name), parameters=notebook_parameters(book, "quick"),
                            cwd=str(book.parent), progress_bar=False, kernel_name="python3")


def test_every_notebook_runs_once_and_readers_after_what_they_read():
    order = [b.stem for chain in chains() for b in chain]
    assert sorted(order) == sorted(b.stem for b in notebooks())
    for chain in chains():
        stems = [b.stem for b in chain]
        for reader, deps in READS.items():
            if reader in stems:
                assert all(stems.index(d) < stems.index(reader) for d in deps), stems


def test_notebooks_are_committed_without_outputs():
    import nbformat
    for book in notebooks():
        nb = nbformat.read(book, as_version=4)
        assert not any(c.get("outputs") for c in nb.cells if c.cell_type == "code"), book.name
        tags = [c.metadata.get("tags", []) for c in nb.cells if c.cell_type == "code"]
        assert ["parameters"] in tags, f"{book.name} has no cell tagged parameters"


def test_notebooks_are_clean_and_ids_stable():
    tool = Path(__file__).resolve().parent.parent / "tools" / "clean_notebooks.py"
    p = subprocess.run([sys.executable, str(tool), "--check"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr


def test_nbval_lax_runs_a_notebook():
    """``pytest --nbval-lax notebooks/`` is how many users test such a kit; keep it working (README)."""
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--nbval-lax",
                        str(ROOT / "notebooks" / "02_scan_simulation.ipynb")],
                       capture_output=True, text=True, cwd=ROOT, env={**os.environ, "FPREPRO_PROFILE": "quick"})
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
    assert " passed" in p.stdout and "failed" not in p.stdout


def test_parameters_declare_profile_only_where_it_matters():
    for book in notebooks():
        cells = json.loads(book.read_text())["cells"]
        code = "".join("".join(c["source"]) for c in cells if c["cell_type"] == "code"
                       and "parameters" not in c["metadata"].get("tags", []))
        if notebook_parameters(book, "quick"):
            assert "profile" in code, f"{book.name} declares profile but never uses it"
