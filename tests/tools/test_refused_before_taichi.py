"""Bad input is refused before Taichi starts: the `error:` line is all a refused command prints.

Taichi prints `[Taichi] version ...` when it is imported and `[Taichi] Starting on arch=...` when it
starts; a scene, time step, preparation or checkpoint the host can judge is refused before either.
Each case runs the installed command line in its own process, as a user would, and checks the exit
status, the whole of stdout and stderr, and that nothing was written. (`--arch` without its device,
which only a started Taichi can tell, is in test_commands.py.)
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from builders import BRONZE_FLOOR_TOML, lattice_impact, write_scene

REPO = Path(__file__).resolve().parents[2]
# two bronze spheres and a floor, ~50 steps, a checkpoint every 10
TWO_SPHERES = """
[simulation]
dt = "auto"
end_time = 1e-7
effects = ["hertz"]

[output]
checkpoint_every = 10

[[particles]]
position = [0.0, 0.0, 1e-4]
velocity = [0.0, 0.0, -0.2]
diameter = 5.5e-5
material = "bronze"

[[particles]]
position = [2e-4, 0.0, 1e-4]
diameter = 5.5e-5
material = "bronze"

""" + BRONZE_FLOOR_TOML


def two_spheres(folder):
    path = folder / "two.toml"
    path.write_text(TWO_SPHERES)
    return path


def cli(*argv):
    return subprocess.run([sys.executable, "-m", "taichi_dem.cli", *map(str, argv)], capture_output=True,
                          text=True, timeout=300, cwd=REPO, env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"))


def assert_only_the_error(done, *words):
    """Exit 2, nothing on stdout, and on stderr a single `error:` line holding `words`."""
    assert done.returncode == 2, done.stderr
    assert done.stdout == ""
    assert "[Taichi]" not in done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    for word in words:
        assert word in lines[0]


def listing(folder):
    return {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.iterdir()}


@pytest.fixture(scope="module")
def interrupted_run(tmp_path_factory):
    """A run folder as a run killed after its last checkpoint leaves it (no summary.json, no final.npz),
    written on 1 thread."""
    folder = tmp_path_factory.mktemp("interrupted")
    scene = two_spheres(folder)
    done = cli("run", scene, "--out", folder / "run", "--quiet", "--threads", "1")
    assert done.returncode == 0, done.stderr
    (folder / "run" / "summary.json").unlink()
    (folder / "run" / "final.npz").unlink()
    return folder / "run"


def test_run_far_too_long_for_its_dt(tmp_path):
    out = tmp_path / "x"
    done = cli("run", REPO / "cases" / "paper_lattice_v0.6.toml", "--set", "simulation.dt=1e-30", "--out", out)
    assert_only_the_error(done, "simulation.dt = 1e-30 s", "simulation.allow_long")
    assert not out.exists()


def test_run_above_the_stability_bound(tmp_path):
    scene = two_spheres(tmp_path)
    out = tmp_path / "x"
    done = cli("run", scene, "--set", "simulation.dt=1e-3", "--out", out)
    assert_only_the_error(done, "simulation.dt = 0.001 s is above the stability bound", "dt = \"auto\"")
    assert not out.exists()


def test_resume_with_other_threads(interrupted_run):
    before = listing(interrupted_run)
    done = cli("run", "--resume", interrupted_run, "--threads", "2")
    assert_only_the_error(done, "--threads 2 differs from the checkpoint's 1")
    assert listing(interrupted_run) == before


def test_resume_of_a_damaged_checkpoint(interrupted_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(interrupted_run, run)
    checkpoint = run / "checkpoint.npz"
    checkpoint.write_bytes(checkpoint.read_bytes()[:200])
    before = listing(run)
    done = cli("run", "--resume", run)
    assert_only_the_error(done, "is not a readable checkpoint")
    assert listing(run) == before


def test_resume_of_a_finished_run(interrupted_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(interrupted_run, run)
    (run / "summary.json").write_text('{"status": "ok", "steps": 47, "simulated_time": 1e-07}')
    before = listing(run)
    done = cli("run", "--resume", run)
    assert_only_the_error(done, "is finished", "nothing to resume")
    assert listing(run) == before


def test_prepare_without_settling(tmp_path):
    scene = write_scene(tmp_path / "s.toml", lattice_impact(n=2, end_time=1e-7, bed={"settle": False}))
    out = tmp_path / "bed.npz"
    done = cli("prepare", scene, "--out", out)
    assert_only_the_error(done, "bed.settle = false", "set bed.settle = true")
    assert not out.exists()


def test_prepare_above_the_stability_bound(tmp_path):
    scene = write_scene(tmp_path / "s.toml", lattice_impact(n=2, end_time=1e-7))
    out = tmp_path / "bed.npz"
    done = cli("prepare", scene, "--set", "simulation.dt=1e-3", "--out", out)
    assert_only_the_error(done, "simulation.dt = 0.001 s is above the stability bound")
    assert not out.exists()


@pytest.mark.slow      # a whole run in a subprocess, for the banner alone
def test_a_run_still_shows_the_banner(tmp_path):
    scene = two_spheres(tmp_path)
    done = cli("run", scene, "--out", tmp_path / "x")
    assert done.returncode == 0, done.stderr
    assert "[Taichi] version" in done.stderr and "[Taichi] Starting on arch=x64" in done.stderr
    assert done.stderr.splitlines()[-1].startswith("done: ")
