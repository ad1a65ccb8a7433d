"""A sweep on a real Dask cluster: a scheduler and two workers started from the ``dask`` command line, as a
user starts them on machines of their own, and ``python -m fprepro sweep --scheduler`` writes the CSV that the
LocalCluster run writes, byte for byte (README, "Sweeps on a Dask cluster")."""
import json
import os
import signal
import subprocess
import sys
import time
from contextlib import ExitStack
from pathlib import Path

import pytest

from fprepro.errors import FpreproError
from fprepro.experiments import sweep
from fprepro.paths import REPO

DASK = Path(sys.executable).with_name("dask")        # the project's .venv
SWEEP = ("--experiment", "kidnap", "--scenes", "hm3d_1")   # a small sweep: 3 replays of one scene's recording
START_S, SWEEP_S, STOP_S = 60, 600, 20               # bounded waits: a start, a sweep, a shutdown


def _env(tmp_path: Path) -> dict:
    """The project's environment for every process: one BLAS thread, the profile, the shared FPREPRO_CACHE
    (inherited), results (the figure) under ``tmp_path``."""
    return {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
            "FPREPRO_PROFILE": os.environ.get("FPREPRO_PROFILE", "quick"), "MPLBACKEND": "Agg",
            "FPREPRO_RESULTS": str(tmp_path / "results")}


def _start(stack: ExitStack, args: list, log: Path, env: dict) -> subprocess.Popen:
    """A ``dask`` process in a session of its own, stopped (its process group, SIGTERM, then SIGKILL) on exit."""
    out = stack.enter_context(open(log, "w"))
    p = subprocess.Popen([str(DASK), *args], cwd=REPO, env=env, stdout=out, stderr=subprocess.STDOUT,
                         start_new_session=True)

    def stop():
        for sig in (signal.SIGTERM, signal.SIGKILL):
            if p.poll() is not None:
                return
            os.killpg(p.pid, sig)
            try:
                p.wait(STOP_S)
            except subprocess.TimeoutExpired:
                continue
    stack.callback(stop)
    return p


def _address(scheduler_file: Path, scheduler: subprocess.Popen, log: Path) -> str:
    deadline = time.monotonic() + START_S
    while time.monotonic() < deadline:
        if scheduler.poll() is not None:
            pytest.fail(f"dask scheduler exited ({scheduler.returncode}):\n{log.read_text()}")
        if scheduler_file.exists() and scheduler_file.stat().st_size:
            return json.loads(scheduler_file.read_text())["address"]
        time.sleep(0.2)
    pytest.fail(f"no scheduler file after {START_S} s:\n{log.read_text()}")


@pytest.fixture
def cluster(tmp_path):
    """``dask scheduler`` on 127.0.0.1 (a free port) and two ``dask worker ADDRESS --nworkers 1 --nthreads 1``;
    yields (address, a Client to inspect the workers)."""
    from distributed import Client
    env = _env(tmp_path)
    with ExitStack() as stack:
        file, log = tmp_path / "scheduler.json", tmp_path / "scheduler.log"
        scheduler = _start(stack, ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                   "--scheduler-file", str(file), "--idle-timeout", str(SWEEP_S)], log, env)
        address = _address(file, scheduler, log)
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            _start(stack, ["worker", address, "--host", "127.0.0.1", "--nworkers", "1", "--nthreads", "1",
                           "--no-dashboard", "--name", f"w{i}", "--death-timeout", str(START_S),
                           "--local-directory", str(tmp_path / f"w{i}")], tmp_path / f"worker{i}.log", env)
        client = stack.enter_context(Client(address, timeout=START_S))
        client.wait_for_workers(2, timeout=START_S)
        yield address, client


def _sweep(tmp_path: Path, name: str, *how: str) -> Path:
    out = tmp_path / name
    p = subprocess.run([sys.executable, "-m", "fprepro", "sweep", *SWEEP, "--out", str(out), *how], cwd=REPO,
                       env=_env(tmp_path), capture_output=True, text=True, timeout=SWEEP_S)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-4000:]
    return out


def test_sweep_on_a_command_line_cluster_writes_the_local_clusters_csv(cluster, tmp_path):
    """The kidnapping sweep (quick profile) through ``--scheduler tcp://...``, then on a 2-worker LocalCluster."""
    address, client = cluster
    on_cluster = _sweep(tmp_path, "cluster.csv", "--scheduler", address)
    ran = client.run(lambda dask_worker: hasattr(dask_worker, "fprepro_cache"))
    assert len(ran) == 2 and any(ran.values()), f"the episodes ran on the command-line workers: {ran}"
    assert json.loads(on_cluster.with_suffix(".json").read_text())["workers"] == f"scheduler {address}"
    local = _sweep(tmp_path, "local.csv", "--workers", "2")
    stamps = [p.with_name(p.name + ".version").read_text() for p in (on_cluster, local)]
    assert stamps[0] == stamps[1], "the kit changed between the two runs (an edit in the checkout): run it again"
    assert on_cluster.read_bytes() == local.read_bytes()
    assert len(on_cluster.read_text().splitlines()) == 1 + 3, "a header and the sweep's three episodes"
    with pytest.raises(FpreproError, match="restart them after an edit"):      # a worker of another kit version
        client.submit(sweep._worker_prepared, "hm3d:hm3d_1", "another version of the kit", pure=False).result()
