"""Sweeps (fprepro.experiments.sweep): a Dask run gives the serial run's table; the same seed, the same bytes."""
import json
import subprocess
import sys

import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.experiments import sweep
from fprepro.paths import REPO
from helpers import cli_main

SCENE = ("hm3d_1",)


def _bytes(table: dict) -> bytes:
    return json.dumps(table, sort_keys=True).encode()


def test_episode_seeds_come_from_seed_sequence_spawn():
    seeds = sweep.episode_seeds(3, root=7)
    want = [int(c.generate_state(1)[0]) for c in np.random.SeedSequence(7).spawn(3)]
    assert seeds == want and len(set(seeds)) == 3
    assert sweep.episode_seeds(2, root=7) == seeds[:2], "adding seeds keeps the earlier ones"
    with pytest.raises(FpreproError, match="at least 1"):
        sweep.episode_seeds(0)


def test_tasks_are_one_per_episode():
    tasks = sweep.make_tasks("scale", "quick", seeds=2, scenes=SCENE)
    assert len(tasks) == 2 * (1 + len(sweep.SCALES_GIVEN))
    assert {t.param for t in tasks if t.row == "AMCL"} == set(sweep.SCALES_GIVEN)
    assert len({t.label() for t in tasks}) == len(tasks)
    with pytest.raises(FpreproError, match="unknown experiment"):
        sweep.make_tasks("table4")
    with pytest.raises(FpreproError, match="no row"):
        sweep.make_tasks("table3", rows=["Ours (F + W Node)", "RRT*"])


def test_longest_expected_tasks_go_first():
    """LPT: Table III's estimated-pose episodes (the longest) first, every task once; a localization task's
    cost counts its recording, so the full profile's replays come before the quick profile's."""
    env = sweep.load_environment()
    tasks = sweep.make_tasks("table3", "full", seeds=1)
    order = sweep.longest_first(tasks, env)
    assert sorted(order) == list(range(len(tasks)))
    costs = [sweep.expected_seconds(tasks[i], env) for i in order]
    assert costs == sorted(costs, reverse=True)
    assert tasks[order[0]].row == "Ours, estimated pose"
    mixed = sweep.make_tasks("table2", "quick", scenes=SCENE) + sweep.make_tasks("table2", "full", scenes=SCENE)
    first = sweep.longest_first(mixed, env)[: len(mixed) // 2]
    assert {mixed[i].profile for i in first} == {"full"}


def test_default_workers_are_the_cores_unless_fprepro_workers_says(monkeypatch):
    from fprepro import timing
    monkeypatch.delenv(timing.WORKERS_ENV, raising=False)
    assert timing.default_workers() == timing.cores()
    monkeypatch.setenv(timing.WORKERS_ENV, "3")
    assert timing.default_workers() == 3
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(timing.WORKERS_ENV, bad)
        with pytest.raises(FpreproError, match="FPREPRO_WORKERS must be a whole number"):
            timing.default_workers()


def test_tidy_csv_round_trips_exactly(tmp_path):
    rows = [sweep._tidy({"experiment": "table3", "profile": "quick", "scene": "hm3d_1", "row": "SLAM",
                         "seed_index": 0, "seed": 123, "route": 1, "success": True, "spl": 0.1 + 0.2,
                         "path_m": 5.0, "shortest_m": 4.7, "time_s": 12.5})]
    back = sweep.read_csv(sweep.write_csv(rows, tmp_path / "t.csv"))
    assert back == rows and back[0]["spl"] == 0.1 + 0.2 and back[0]["param"] is None


TWO_ROWS = ["AMCL (s=1.0)", "Ours (kit: outlier floor + sensor resetting)"]      # one of each filter


def test_sweep_on_dask_equals_the_serial_run(tmp_path):
    """Two rows of Table II on one scene, two seeds: serially, then on a 2-worker LocalCluster, then from the CSV."""
    serial, rows = sweep.run_experiment("table2", "quick", 2, 0, SCENE, workers=1, out=tmp_path / "serial.csv",
                                        rows=TWO_ROWS)
    dask, dask_rows = sweep.run_experiment("table2", "quick", 2, 0, SCENE, workers=2, out=tmp_path / "dask.csv",
                                           rows=TWO_ROWS)
    assert dask_rows == rows
    from_csv = sweep.table_from_rows("table2", sweep.read_csv(tmp_path / "dask.csv")) | {"root_seed": 0}
    assert _bytes(dask) == _bytes(serial) == _bytes(from_csv)
    assert serial["seeds"] == 2 and all(v["hm3d_1"]["ate_std"] > 0 for v in serial["rows"].values())


def test_reuse_needs_the_same_kit_and_tasks(tmp_path):
    out = tmp_path / "k.csv"
    first, _ = sweep.run_experiment("kidnap", "quick", 1, 0, SCENE, out=out)
    stamp, mtime = out.with_name(out.name + ".version"), out.stat().st_mtime_ns
    again, _ = sweep.run_experiment("kidnap", "quick", 1, 0, SCENE, out=out, reuse=True)
    assert _bytes(again) == _bytes(first) and out.stat().st_mtime_ns == mtime, "reused, not rerun"
    stamp.write_text("another version of the kit")
    sweep.run_experiment("kidnap", "quick", 1, 0, SCENE, out=out, reuse=True)
    assert out.stat().st_mtime_ns != mtime, "a CSV from another version of the kit is never reused"


def test_a_stopped_run_picks_up_from_its_checkpoint(tmp_path):
    """The checkpoint of a run stopped after one task (its last line cut off mid-write): the next run takes
    that task's rows from it (here marked, so a rerun would show) and runs only the rest; another version's
    checkpoint is never used, and a finished run removes its checkpoint.  The run from scratch at the end gives
    the first run's table and CSV byte for byte (the same seed, the same bytes)."""
    out = tmp_path / "t.csv"
    table, rows = sweep.run_experiment("table2", "quick", 1, 0, SCENE, out=out)
    first_csv = out.read_bytes()
    tasks = sweep.make_tasks("table2", "quick", 1, 0, SCENE)
    part = sweep.Checkpoint(out.with_name(out.name + ".partial"), sweep.run_version(tasks))
    marked = [{**rows[0], "ate_m": 123.0}]
    part.add(0, marked)
    with open(part.path, "a") as f:
        f.write('{"task": 1, "rows": [{"exper')
    assert set(part.load()) == {0}
    lines = []
    _, again = sweep.run_experiment("table2", "quick", 1, 0, SCENE, out=out, progress=lines.append)
    assert again[0]["ate_m"] == 123.0 and again[1:] == rows[1:]
    assert any("1/" in line and "checkpoint" in line for line in lines)
    assert not part.path.exists(), "a finished run leaves no checkpoint"
    sweep.Checkpoint(part.path, "another version of the kit").add(0, marked)
    fresh_table, fresh = sweep.run_experiment("table2", "quick", 1, 0, SCENE, out=out)
    assert fresh == rows and _bytes(fresh_table) == _bytes(table) and out.read_bytes() == first_csv


def test_a_stopped_run_that_keeps_episodes_takes_them_from_its_checkpoint(tmp_path):
    """Notebook 08 keeps every route's episode for its figures: a stopped Table III run's checkpoint holds each
    finished task's route results beside its rows, and the next run takes the task from it (its rows marked, so
    a rerun would show), trajectories included; a task whose line has no route results runs again."""
    out, only = tmp_path / "t3.csv", ["F Node Only"]
    first = {}
    _, rows = sweep.run_experiment("table3", "quick", 1, 0, out=out, rows=only, keep=first)
    task, = sweep.make_tasks("table3", "quick", 1, 0, rows=only)
    part = sweep.Checkpoint(out.with_name(out.name + ".partial"), sweep.run_version([task]))
    part.add(0, [{**r, "spl": 0.123} for r in rows], first[task])
    again, lines = {}, []
    _, rows2 = sweep.run_experiment("table3", "quick", 1, 0, out=out, rows=only, keep=again, progress=lines.append)
    assert [r["spl"] for r in rows2] == [0.123] * len(rows) and any("1/1 tasks from the checkpoint" in x for x in lines)
    assert np.array_equal(again[task][0].trajectory_px, first[task][0].trajectory_px)
    assert not part.path.exists() and not part.path.with_name(part.path.name + ".payloads").exists()
    part.add(0, [{**r, "spl": 0.456} for r in rows])                 # no route results: the task runs again
    third = {}
    _, rows3 = sweep.run_experiment("table3", "quick", 1, 0, out=out, rows=only, keep=third)
    assert rows3 == rows and np.array_equal(third[task][0].trajectory_px, first[task][0].trajectory_px)


def test_swapped_stage_is_never_mistaken_for_the_kit():
    class Flat:
        dim = 4

        def embed_scans(self, scans):
            return np.full((len(scans), 4), 0.5, np.float32)
    assert sweep.SetupCache().signature() == ""
    assert sweep.SetupCache(encoder_override=Flat()).signature() != ""
    with pytest.raises(FpreproError, match="workers=1"):
        sweep.run_experiment("table2", "quick", 1, 0, SCENE, workers=2, cache=sweep.SetupCache(encoder_override=Flat()))


def test_sweep_command_line_rejects_bad_arguments_in_one_line():
    for args, msg in ((["--seeds", "0"], "--seeds"), (["--workers", "0"], "--workers"), (["--out", "x.txt"], ".csv"),
                      (["--design", "full"], "--design"), (["--scenes", "nope"], "unknown scene"),
                      (["--rows", "Ours, estimated pose"], "no row")):
        p = cli_main("sweep", "--experiment", "scale", *args)
        assert p.returncode == 2 and msg in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
