"""A sweep killed outright (SIGKILL): its runs die with it, a second sweep on the same folder is
refused while the first holds it (naming its pid), and once it is dead the folder is taken over and
the sweep finishes to the table an uninterrupted sweep gives."""

import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from fault_helpers import ROOT, alive, children, cli_process, env, installed_cli, table, tracked, wait_until, write_scene
from robust_helpers import one_error

SEED = 13
GRID = """
scene = "scene.toml"
[grid]
"particles.0.velocity" = [[0.0, 0.0, -0.5], [0.0, 0.0, -0.4], [0.0, 0.0, -0.3]]
"""


# ----------------------------------------------------------------------------- the mechanism, fast

PARENT = """
import subprocess, sys, time
from taichi_dem.studies.lifeline import child_env
child = subprocess.Popen([sys.executable, "-c", sys.argv[1]], **({"env": child_env()} if sys.argv[2] == "1" else {}))
print(child.pid, flush=True)
time.sleep(120)
"""
CHILD = """
import time
from taichi_dem.studies.lifeline import die_with_parent
die_with_parent()
print("armed", flush=True)
time.sleep(120)
"""


@pytest.mark.parametrize("lifeline", [True, False], ids=["with-lifeline", "without"])
def test_a_run_started_by_a_study_dies_with_it(lifeline):
    """The child of a SIGKILLed parent dies at once when the parent passed it the lifeline (as a sweep
    does for its runs); without it, it lives on (the orphan a killed sweep used to leave)."""
    parent = subprocess.Popen([sys.executable, "-c", PARENT, CHILD, "1" if lifeline else "0"], cwd=ROOT,
                              stdout=subprocess.PIPE, text=True, env=env())
    child = int(parent.stdout.readline())
    assert parent.stdout.readline().strip() == "armed"
    parent.kill()
    parent.wait()
    try:
        if lifeline:
            wait_until(lambda: not alive(child), timeout=10, what="the child to die with its parent")
        else:
            time.sleep(0.5)
            assert alive(child)
    finally:
        if alive(child):
            os.kill(child, signal.SIGKILL)


# ----------------------------------------------------------------------------- real sweeps

def sweep_argv(folder, out, *options):
    return ["sweep", folder / "sweep.toml", "--out", out, "--quiet", *options]


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    write_scene(folder)
    (folder / "sweep.toml").write_text(textwrap.dedent(GRID))
    return folder


@pytest.fixture(scope="module")
def reference_sweep(sweep_folder):
    """The sweep uninterrupted, two runs at a time (the installed taichi-dem)."""
    out = sweep_folder / "reference"
    done = cli_process(sweep_argv(sweep_folder, out, "--workers", "2"))
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.slow
def test_a_killed_sweep_blocks_a_second_until_dead_then_is_taken_over(sweep_folder, reference_sweep, tmp_path):
    out = tmp_path / "out"
    argv = [str(a) for a in sweep_argv(sweep_folder, out, "--workers", "1")]
    first = subprocess.Popen([*installed_cli(), *argv], cwd=ROOT, env=env(), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    try:
        # killed while its (k+1)-th run is under way, k seeded: 0 or 1 runs finished before
        finished = random.Random(SEED).randrange(0, 2)
        wait_until(lambda: len(list(out.glob("runs/*/summary.json"))) >= finished and children(first.pid),
                   what="the sweep's run")
        second = cli_process(argv)
        line = one_error(second.stderr.splitlines())
        assert second.returncode == 2 and f"in use by another sweep (pid {first.pid}" in line
        runs = children(first.pid)
        kept = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/summary.json")}
        first.send_signal(signal.SIGKILL)
        first.wait()
        for run in runs:                      # its runs end with it, not go on writing into the folder
            wait_until(lambda: not alive(run), timeout=10, what=f"run {run} to die with the sweep")
    finally:
        if first.poll() is None:
            first.kill()
    done = cli_process(argv)
    assert done.returncode == 0, done.stderr
    assert table(out) == table(reference_sweep)
    assert tracked(out) == tracked(reference_sweep)
    assert {p: p.stat().st_mtime_ns for p in kept} == kept          # finished runs kept, not run again
