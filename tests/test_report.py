"""results/index.html (fprepro.experiments.report): tables beside the paper's numbers with the difference, figures."""
import json

from fprepro.experiments.report import comparison, write_index
from fprepro.paths import DATA


def _table3():
    cell = {"sr": 1.0, "spl": 0.9, "spl_first": 0.8}
    return {"profile": "quick", "seeds": 1, "scenes": ["hm3d_1"], "note": "a hand-made table",
            "rows": {"SLAM": {"hm3d_1": cell, "average": cell}, "Ours, estimated pose": {"hm3d_1": cell, "average": cell}}}


def test_a_cell_shows_the_kit_the_paper_and_the_difference():
    paper = json.loads((DATA / "paper_table3.json").read_text())
    rows = comparison("table3", _table3(), paper)
    assert rows[0][:4] == ["method", "hm3d_1 SR", "hm3d_1 SPL", "hm3d_1 SPL_FIRST"]
    slam = rows[1]
    # the paper's SLAM on scene 9 (hm3d_1): SR 1.00, SPL 0.96, SPL_first 0.91
    assert slam[1:4] == ["1.000 (1.000, +0.000)", "0.900 (0.960, -0.060)", "0.800 (0.910, -0.110)"]
    assert rows[2][1] == "1.000"                     # no paper value for the kit's own row: the value alone


def test_a_cell_of_several_seeds_shows_its_std():
    table = _table3()
    table["seeds"] = 3
    table["rows"]["SLAM"]["hm3d_1"] = {"sr": 1.0, "spl": 0.9, "spl_first": 0.8, "spl_std": 0.05}
    rows = comparison("table3", table, json.loads((DATA / "paper_table3.json").read_text()))
    assert rows[1][2] == "0.900 ± 0.050 (0.960, -0.060)" and rows[1][1] == "1.000 (1.000, +0.000)"


def test_the_index_page_has_both_tables_every_figure_and_says_its_profile(tmp_path):
    (tmp_path / "tables").mkdir()
    (tmp_path / "figures").mkdir()
    (tmp_path / "tables" / "table3_quick.json").write_text(json.dumps(_table3()))
    (tmp_path / "figures" / "08_episode.png").write_bytes(b"\x89PNG")
    page = write_index("quick", tmp_path).read_text()
    assert "Profile: <b>quick</b>" in page and "the quick profile" in page
    assert "0.900 (0.960, -0.060)" in page and "figures/08_episode.png" in page
    assert "table2_quick.json is missing" in page     # a table not computed yet is said to be missing


def test_reproduce_skips_a_notebook_only_when_notebook_profile_and_kit_are_the_same(tmp_path):
    from fprepro.reproduce import read_stamps, stage_key, write_stamps
    book = tmp_path / "01_x.ipynb"
    book.write_text('{"cells": []}')
    key = stage_key(book, "quick", "kit-a")
    assert key == stage_key(book, "quick", "kit-a")
    assert key != stage_key(book, "full", "kit-a") and key != stage_key(book, "quick", "kit-b")
    book.write_text('{"cells": [1]}')
    assert stage_key(book, "quick", "kit-a") != key, "an edited notebook is rerun"
    write_stamps(tmp_path, {book.name: {"key": key, "seconds": 3.0}})
    assert read_stamps(tmp_path)[book.name]["key"] == key and read_stamps(tmp_path / "none") == {}


def test_kit_version_follows_the_package_source(tmp_path, monkeypatch):
    from fprepro import paths
    before = paths.kit_version()
    fake = tmp_path / "fprepro"
    fake.mkdir()
    (fake / "a.py").write_text("x = 1\n")
    for name, folder in (("REPO", tmp_path), ("ENVIRONMENT", tmp_path / "environment"), ("DATA", tmp_path / "data")):
        monkeypatch.setattr(paths, name, folder)
    one = paths.kit_version()
    (fake / "a.py").write_text("x = 2\n")
    assert paths.kit_version() != one and one != before


def test_the_index_page_shows_the_gallery_when_it_was_run(tmp_path):
    from fprepro.experiments.gallery import gallery_table
    row = {"name": "hm3d_4", "kind": "HM3D map", "meters_per_pixel": 0.0225, "ftg_nodes_raw": 40,
           "ftg_nodes_clean": 40, "ftg_components_raw": 1, "ftg_components_clean": 1, "retrieval_top10": 0.8,
           "ate_m": 0.1, "rpe_m": 0.01, "scale_error_pct": -1.0, "global_start_frames": 12, "sr_true": 1.0,
           "spl_true": 0.9, "sr_estimated": 0.5, "spl_estimated": 0.4, "goals": 2, "seconds": 60.0}
    (tmp_path / "tables").mkdir()
    assert "Gallery" not in write_index("quick", tmp_path).read_text()
    (tmp_path / "tables" / "gallery_quick.json").write_text(json.dumps(gallery_table([row], "quick")))
    page = write_index("quick", tmp_path).read_text()
    assert "Gallery: plans the kit was not tuned on" in page and "<td>hm3d_4</td>" in page


def _record(**kw):
    from fprepro.experiments.report import RunRecord
    base = dict(profile="quick", commit="abc1234567", date="2026-12-21 10:00 UTC", machine="2 cores, Test CPU, Linux",
                wall_s=534.0, jobs=2, notebooks={"00_overview": 8.4, "08_navigation": 114.1},
                executed=("08_navigation",), kit="kit-a")
    return RunRecord(**{**base, **kw})


def test_the_results_page_says_where_its_numbers_came_from(tmp_path):
    from fprepro.experiments.report import RESULTS_BEGIN, RESULTS_END, results_markdown
    (tmp_path / "tables").mkdir()
    (tmp_path / "tables" / "table3_quick.json").write_text(json.dumps(_table3()))
    page = results_markdown("quick", tmp_path, _record())
    for text in ("| commit | abc1234567 |", "| machine | 2 cores, Test CPU, Linux |", "| wall time | 8.9 min (534 s), 2",
                 "| date | 2026-12-21 10:00 UTC |", "Table III: 1", "| 08_navigation | 114 (over the 90 s budget) | yes |",
                 "| 00_overview | 8 | done before, same kit |"):
        assert text in page, text
    glance = page[page.index(RESULTS_BEGIN):page.index(RESULTS_END)]
    # the paper's SLAM, average of its three scenes: SR 1.00, SPL 0.93, SPL_first 0.76
    assert "| SLAM | 1.00 (1.00) | 0.90 (0.93) | 0.80 (0.76) |" in glance
    assert "| Ours, estimated pose | 1.00 | 0.90 | 0.80 |" in glance      # the kit's own row: no paper value
    assert "table2_quick.json was not computed" in glance and "Quick profile" in glance


def test_the_readme_gets_the_block_of_the_results_page_and_one_without_markers_is_refused(tmp_path):
    import pytest
    from fprepro.errors import FpreproError
    from fprepro.experiments.report import RESULTS_BEGIN, RESULTS_END, block_of, write_results
    (tmp_path / "tables").mkdir()
    (tmp_path / "tables" / "table3_quick.json").write_text(json.dumps(_table3()))
    readme = tmp_path / "README.md"
    readme.write_text(f"# kit\n\nbefore\n{RESULTS_BEGIN}\nold numbers\n{RESULTS_END}\nafter\n")
    docs, _ = write_results("quick", tmp_path, tmp_path / "docs", readme, _record())
    text = readme.read_text()
    assert block_of(text) == block_of(docs.read_text()) and "old numbers" not in text
    assert text.startswith("# kit\n\nbefore\n") and text.endswith("\nafter\n")
    bare = tmp_path / "BARE.md"
    bare.write_text("# no markers\n")
    with pytest.raises(FpreproError, match="no <!-- results:begin -->"):
        write_results("quick", tmp_path, tmp_path / "docs2", bare, _record())
    assert not (tmp_path / "docs2").exists() and bare.read_text() == "# no markers\n"   # nothing half-written


def test_notebooks_side_by_side_get_one_thread_and_in_quick_no_cluster_of_their_own():
    from fprepro.reproduce import THREAD_VARIABLES, side_by_side_environment
    from fprepro.timing import WORKERS_ENV
    assert side_by_side_environment("quick", 1, {}) == {}
    quick = side_by_side_environment("quick", 2, {})
    assert quick[WORKERS_ENV] == "1" and all(quick[v] == "1" for v in THREAD_VARIABLES)
    assert WORKERS_ENV not in side_by_side_environment("full", 2, {})          # full: a cluster per notebook
    assert WORKERS_ENV not in side_by_side_environment("quick", 2, {WORKERS_ENV: "3"})   # the user's stays
