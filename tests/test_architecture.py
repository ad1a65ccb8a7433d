"""The kit's shape (shared/DESIGN.md): one-way imports, ground truth only in eval/sim, one stage table.

The checks live in :mod:`fprepro.architecture` (notebook 00 uses them too); each is a function of a
source tree, so the tests below also show that it fails when an offending import is added to a copy
of the package.
"""
from __future__ import annotations

import re
import shutil

import pytest

from fprepro.__main__ import BENCH_MODULES, COMMAND_MODULES
from fprepro.architecture import (HARNESS_RANK, PACKAGE, RANKS, ROBOT_SIDE, ground_truth_violations, import_violations,
                                  modules, rank, unexplained_nested_imports)
from fprepro.pipeline import PIPELINE, built_stages

ROOT = PACKAGE.parent


def test_imports_follow_the_one_way_order_without_cycles():
    assert import_violations(PACKAGE) == []


def test_robot_side_never_names_ground_truth():
    assert ground_truth_violations(PACKAGE) == []


def test_imports_sit_at_module_top_unless_a_comment_says_why():
    assert unexplained_nested_imports(PACKAGE) == []


def test_every_robot_side_module_has_its_stage_rank_no_exemption():
    robot = {name: rank(name) for name in modules(PACKAGE) if name.split(".")[1:2] and name.split(".")[1] in ROBOT_SIDE}
    assert robot and all(r == RANKS[name.split(".")[1]] for name, r in robot.items()), robot


def test_the_commands_and_benchmarks_sit_in_one_package_at_the_harness_rank():
    named = [*COMMAND_MODULES, *BENCH_MODULES.values()]
    assert all(name.startswith("fprepro.commands.") for name in named if name != "fprepro.reproduce"), named
    mods = modules(PACKAGE)
    assert set(named) <= set(mods), set(named) - set(mods)
    commands = [name for name in mods if name.startswith("fprepro.commands")]
    assert {rank(name) for name in commands} == {HARNESS_RANK}, commands


@pytest.fixture()
def package_copy(tmp_path):
    dst = tmp_path / "fprepro"
    shutil.copytree(PACKAGE, dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def test_the_checks_fail_on_an_offending_import(package_copy):
    occupancy = package_copy / "perception" / "occupancy.py"
    occupancy.write_text(occupancy.read_text() + "\nfrom fprepro.sim.observation import GroundTruth\n")
    found = import_violations(package_copy)
    assert any("fprepro.perception.occupancy" in v and "fprepro.sim.observation" in v for v in found), found
    assert any("GroundTruth" in v for v in ground_truth_violations(package_copy))


def test_a_command_module_in_a_robot_side_stage_is_not_exempt(package_copy):
    (package_copy / "navigation" / "cli.py").write_text("from fprepro.eval.navigation import run_episodes\n"
                                                        "true_pose = None\n")
    found = import_violations(package_copy)
    assert any("fprepro.navigation.cli" in v and "fprepro.eval.navigation" in v for v in found), found
    assert any("navigation/cli.py" in v and "true_pose" in v for v in ground_truth_violations(package_copy))


def test_the_checks_fail_on_a_cycle_and_on_an_unexplained_nested_import(package_copy):
    scan = package_copy / "scan.py"
    scan.write_text(scan.read_text() + "\n\ndef _late():\n    import fprepro.timing\n")
    timing = package_copy / "timing.py"
    timing.write_text(timing.read_text() + "\nimport fprepro.scan\n")
    found = import_violations(package_copy)
    assert any(v.startswith("import cycle") and "fprepro.scan" in v and "fprepro.timing" in v for v in found), found
    assert any("scan.py" in v for v in unexplained_nested_imports(package_copy))


def test_the_stage_table_is_the_one_source_for_readme_and_notebook_00():
    readme = (ROOT / "README.md").read_text()
    rows = [line for line in readme.splitlines() if re.match(r"\|\s*III-[A-E]", line)]
    sections = [r.split("|")[1].strip() for r in rows]
    built = [st.section for st in built_stages()]
    assert sections == built, f"README stage table {sections} != built stages {built}"
    for st in built_stages():
        row = rows[sections.index(st.section)]
        assert st.notebook[:2] in row, f"README row for {st.section} does not name notebook {st.notebook}"
    assert [st.section for st in PIPELINE][:len(built)] == built, "stages are built in the order data flows"
    overview = (ROOT / "notebooks" / "00_overview.ipynb").read_text()
    assert "built_stages" in overview and "draw_pipeline" in overview
