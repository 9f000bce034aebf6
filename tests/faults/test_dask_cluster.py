"""The sweep on a real Dask cluster (not a stand-in): a scheduler and two workers on 127.0.0.1 as the
`dask scheduler` / `dask worker` commands (so that a worker is a process that can be killed). A
worker killed mid-sweep takes its run with it and the scheduler runs the task again on the other,
giving the results.csv of a local sweep; a lost scheduler stops the sweep with one line, and the
same command run locally finishes it. Skipped where Dask distributed is not installed
(pip install -e '.[cluster]')."""

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fault_helpers import ROOT, alive, children, cli_process, env, installed_cli, table, tracked, wait_until, write_scene
from robust_helpers import one_error, run_cli

distributed = pytest.importorskip("distributed", reason="Dask distributed is not installed (pip install -e '.[cluster]')")

GRID = """
scene = "scene.toml"
[grid]
"particles.0.velocity" = [[0.0, 0.0, -0.5], [0.0, 0.0, -0.4], [0.0, 0.0, -0.3], [0.0, 0.0, -0.2]]
"""
WORKERS = 2


def dask_command():
    script = Path(sys.executable).with_name("dask")
    if not script.is_file():
        pytest.skip("the dask command is not installed beside this Python")
    return str(script)


class Cluster:
    """`dask scheduler` on 127.0.0.1 (a free port) and WORKERS `dask worker --nthreads 1 --no-nanny`."""

    def __init__(self, folder):
        dask = dask_command()
        address_file = folder / "scheduler.json"
        quiet = {"cwd": ROOT, "env": env(), "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
        self.scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                           "--scheduler-file", str(address_file)], **quiet)
        self.workers = []
        wait_until(lambda: address_file.is_file() and address_file.stat().st_size, what="the scheduler")
        self.address = json.loads(address_file.read_text())["address"]
        self.workers = [subprocess.Popen([dask, "worker", self.address, "--nthreads", "1", "--no-nanny",
                                          "--no-dashboard", "--name", f"worker-{k}"], **quiet) for k in range(WORKERS)]
        with distributed.Client(self.address, timeout=60) as client:
            client.wait_for_workers(WORKERS, timeout=60)

    def close(self):
        for process in (*self.workers, self.scheduler):
            if process.poll() is None:
                process.kill()
            process.wait()


@pytest.fixture
def cluster(tmp_path):
    started = Cluster(tmp_path)
    try:
        yield started
    finally:
        started.close()


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dask-sweep")
    write_scene(folder)
    (folder / "sweep.toml").write_text(textwrap.dedent(GRID))
    return folder


@pytest.fixture(scope="module")
def local_sweep(sweep_folder):
    out = sweep_folder / "local"
    done = cli_process(["sweep", sweep_folder / "sweep.toml", "--out", out, "--quiet", "--workers", "2"])
    assert done.returncode == 0, done.stderr
    return out


def sweep_on(folder, out, address):
    return subprocess.Popen([*installed_cli(), "sweep", str(folder / "sweep.toml"), "--out", str(out), "--quiet",
                             "--scheduler", address], cwd=ROOT, env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_gives_the_local_results(cluster, sweep_folder, local_sweep, tmp_path):
    out = tmp_path / "out"
    sweep = sweep_on(sweep_folder, out, cluster.address)
    victim = cluster.workers[0]
    wait_until(lambda: children(victim.pid), what="a run on the first worker")
    runs = children(victim.pid)
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    for run in runs:                       # the run dies with its worker: no orphan writes into the folder
        wait_until(lambda: not alive(run), timeout=10, what=f"run {run} to die with its worker")
    stdout, stderr = sweep.communicate(timeout=300)
    assert sweep.returncode == 0, stderr
    assert table(out) == table(local_sweep)
    assert tracked(out) == tracked(local_sweep)


@pytest.mark.slow
def test_a_lost_scheduler_stops_the_sweep_and_a_local_run_finishes_it(cluster, sweep_folder, local_sweep, tmp_path):
    out = tmp_path / "out"
    sweep = sweep_on(sweep_folder, out, cluster.address)
    wait_until(lambda: any(children(worker.pid) for worker in cluster.workers), what="a run on the cluster")
    cluster.scheduler.send_signal(signal.SIGKILL)
    stdout, stderr = sweep.communicate(timeout=120)
    line = one_error(stderr.splitlines())
    assert sweep.returncode == 2 and "the Dask scheduler dropped the sweep's runs" in line, stderr
    assert "run the same command again to resume" in line
    runs = [run for worker in cluster.workers for run in children(worker.pid)]
    cluster.close()                        # the workers (and with them their runs) stop too
    for run in runs:
        wait_until(lambda: not alive(run), timeout=10, what=f"run {run} to die with its worker")
    done = cli_process(["sweep", sweep_folder / "sweep.toml", "--out", out, "--quiet"])
    assert done.returncode == 0, done.stderr
    assert table(out) == table(local_sweep)


def test_a_task_that_fails_on_a_worker_is_a_failed_run(tmp_path, monkeypatch, capsys):
    """A real (in-process) cluster whose task raises on the worker: that grid point is a failed run with
    the worker's error, the other runs, the sweep exits 1 without a traceback. The task itself is
    replaced so that no run process starts (the point is the cluster's side)."""
    from taichi_dem.studies import sweep

    write_scene(tmp_path)
    (tmp_path / "sweep.toml").write_text(textwrap.dedent(GRID))
    points = sweep.expand_grid(sweep.load_sweep(tmp_path / "sweep.toml"))

    def task(run):
        if run.run_id == points[1].run_id:
            raise OSError(30, "Read-only file system", run.run_dir)
        os.makedirs(run.run_dir)
        with open(os.path.join(run.run_dir, sweep.SUMMARY), "w") as f:
            json.dump({"status": "ok", "wall_time_s": 1.0}, f)
        return sweep.RunResult("ok", wall_time_s=1.0)

    monkeypatch.setattr(sweep, "execute_run", task)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as local:
        code, err = run_cli(["sweep", tmp_path / "sweep.toml", "--out", tmp_path / "out", "--quiet",
                             "--scheduler", local.scheduler_address], capsys)
    assert code == 1 and one_error(err).startswith("error: 1 of 4 runs failed")
    rows = table(tmp_path / "out")
    assert [row["status"] for row in rows] == ["ok", "failed", "ok", "ok"]
    assert rows[1]["error"].startswith("on the Dask cluster: OSError: [Errno 30] Read-only file system")
