"""Every notebook runs top to bottom in a fresh kernel in the quick profile (papermill).

A notebook's assertions check its section's claims, so a notebook run is a test.
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fprepro.reproduce import notebooks


@pytest.mark.parametrize("book", notebooks(), ids=lambda p: p.name)
def test_notebook_runs(book, tmp_path):
    import papermill as pm
    os.environ["FPREPRO_PROFILE"] = "quick"
    pm.execute_notebook(str(book), str(tmp_path / book.name), parameters={"profile": "quick"},
                        cwd=str(book.parent), progress_bar=False, kernel_name="python3")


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
