"""Test order for ``pytest -n 2 --dist load --maxschedchunk 1`` (``bash run.sh test``): the longest tests first,
each handed to whichever worker is free, so that the two finish together (longest processing time first).
xdist's default chunks would give the first worker a run of the longest tests (measured: 479 s of pytest
against 405 s of work per worker)."""

SLOW_FIRST = ("test_notebook_runs[06_", "test_notebook_runs[10_", "test_notebook_runs[11_",
              "test_notebook_runs[04_", "test_run_navigates_the_goals_a_small_plan_offers",
              "test_sweep_on_a_command_line_cluster", "test_the_same_seed_gives_the_same_episode_byte_for_byte",
              "test_sweep_on_dask_equals_the_serial_run", "test_a_stopped_run_picks_up_from_its_checkpoint",
              "test_notebook_runs[05_", "test_notebook_runs[03_", "test_ours_tracks_and_estimates_the_scale",
              "test_localize_tum_writes_the_truth_beside_it", "test_a_real_discrepancy_episode_runs")


def _rank(item) -> int:
    return next((i for i, name in enumerate(SLOW_FIRST) if item.name.startswith(name)), len(SLOW_FIRST))


def pytest_collection_modifyitems(config, items):
    items.sort(key=_rank)          # stable: the rest keep their order
