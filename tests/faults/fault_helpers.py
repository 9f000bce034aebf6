"""Shared by the fault-injection tests: a tiny checkpointed scene, the installed command line, a
comparison of two run folders (and of two sweeps' tables) bit for bit, tmpfs mounts (a full disk, a
read-only folder) and the processes a process started."""

import contextlib
import csv
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from robust_helpers import tiny, write
from taichi_dem.io import checkpoint

ROOT = Path(__file__).resolve().parents[2]
FAULTS = Path(__file__).resolve().parent
INJECT = FAULTS / "inject.py"
CHECKPOINT_EVERY = 50
HOST_STOP = 10                    # guards.check_every: the host loop stops (and records) every 10 steps

# Two spheres and a wall, both spheres landing on the wall (plastic, adhesive, with friction, so the
# contacts carry history): 467 steps of 2.14 ns; host-side stops every 10 steps, a frame every 30,
# a checkpoint every CHECKPOINT_EVERY.
SCENE = tiny(simulation={"end_time": 1e-6, "effects": ["hertz", "plasticity", "adhesion", "friction"]},
             guards={"check_every": HOST_STOP}, output={"track_every": 5, "frames_every": 30})
SCENE["particles"][0].update(position=[0.0, 0.0, 2.76e-5], velocity=[0.0, 0.0, -0.5])
SCENE["particles"][1].update(position=[2e-4, 0.0, 2.77e-5], velocity=[0.0, 0.0, -0.3])
STEPS = 467

# summary keys that differ between two runs of one scene: clocks, the command line, the scene file's place
VARYING_KEYS = ("wall_time_s", "timings_s", "step_time_s", "particle_steps_per_s", "provenance", "scene")
PLACE_KEYS = ("scene_source", "scene_base_dir")      # a checkpoint's: where its scene file lies


def _without(table, keys):
    return {k: v for k, v in table.items() if k not in keys}


def write_scene(folder):
    return write(Path(folder) / "scene.toml", SCENE)


def run_args(scene, out):
    # the session's thread count (conftest.THREADS): the reference run is made in the session's process
    return ["run", str(scene), "--out", str(out), "--checkpoint-every", str(CHECKPOINT_EVERY), "--threads", "1",
            "--quiet"]


def env():
    # the Taichi cache: the one tests/conftest.py chose for this test process
    return dict(os.environ, TI_SKIP_VERSION_CHECK="ON")


def installed_cli():
    """The `taichi-dem` console script of this environment, else `python -m taichi_dem`."""
    script = Path(sys.executable).with_name("taichi-dem")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "taichi_dem"]


def cli_process(argv, fault=None, **kw):
    """`taichi-dem ARGV` in its own process; with `fault` (inject.py's FAULT) killed by SIGKILL there."""
    command = [sys.executable, str(INJECT), fault, "--", *argv] if fault else [*installed_cli(), *argv]
    return subprocess.run([str(a) for a in command], cwd=ROOT, env=env(), capture_output=True, text=True,
                          timeout=120, **kw)


def hidden(folder):
    """Files a finished run folder should not hold: temporaries and series part files."""
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob(".*"))


def assert_same_run(ours, reference):
    """Two run folders hold the same results, bit for bit: summary (but its clocks), final state, every
    series and frame; and `ours` holds no leftover temporary or part file."""
    a = json.loads((Path(ours) / "summary.json").read_text())
    b = json.loads((Path(reference) / "summary.json").read_text())
    assert a["status"] == "ok" and a["steps"] == STEPS
    assert _without(a, VARYING_KEYS) == _without(b, VARYING_KEYS)
    for name in ("final.npz", "checkpoint.npz"):
        (arrays, meta), (arrays_ref, meta_ref) = (checkpoint.load(Path(folder) / name) for folder in (ours, reference))
        assert sorted(arrays) == sorted(arrays_ref)
        for key, value in arrays_ref.items():
            assert arrays[key].dtype == value.dtype and np.array_equal(arrays[key], value), (name, key)
        assert _without(meta, PLACE_KEYS) == _without(meta_ref, PLACE_KEYS), name
    names = sorted(p.name for p in Path(reference).iterdir())
    assert sorted(p.name for p in Path(ours).iterdir()) == names
    for name in ("tracks.csv", "energy.csv", "frames.pvd"):
        assert (Path(ours) / name).read_bytes() == (Path(reference) / name).read_bytes(), name
    frames = sorted(p.name for p in (Path(reference) / "frames").iterdir())
    assert sorted(p.name for p in (Path(ours) / "frames").iterdir()) == frames
    for name in frames:
        assert (Path(ours) / "frames" / name).read_bytes() == (Path(reference) / "frames" / name).read_bytes(), name
    assert hidden(ours) == []


def _mount(folder, size):
    try:
        return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(folder)],
                              capture_output=True, text=True)
    except FileNotFoundError:                   # no mount command
        return subprocess.CompletedProcess([], 1, "", "no mount command")


@functools.cache
def mount_refusal():
    """None where this process may mount a tmpfs (root with CAP_SYS_ADMIN), else why not."""
    with tempfile.TemporaryDirectory() as probe:
        done = _mount(probe, "4k")
        if done.returncode == 0:
            subprocess.run(["umount", probe], capture_output=True)
            return None
        return done.stderr.strip() or "mount failed"


@contextlib.contextmanager
def tmpfs(folder, size):
    """A tmpfs of `size` (mount's syntax, e.g. "96k") at `folder`, unmounted afterwards; the test is
    skipped where mounting is not allowed."""
    if mount_refusal() is not None:
        pytest.skip(f"cannot mount a tmpfs here ({mount_refusal()})")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    done = _mount(folder, size)
    assert done.returncode == 0, done.stderr
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def remount(folder, options):
    """Change a tmpfs mount in place ("ro", "rw", "size=1m")."""
    subprocess.run(["mount", "-o", f"remount,{options}", str(folder)], check=True, capture_output=True)


# ----------------------------------------------------------------------------- sweeps and processes

class InstantRuns:
    """A sweep pool whose runs finish at once, leaving the summary.json a finished run leaves."""

    def __init__(self):
        self.ran = []

    def results(self, tasks):
        from taichi_dem.studies import sweep

        for task in tasks:
            self.ran.append(task.run_id)
            Path(task.run_dir).mkdir(parents=True)
            (Path(task.run_dir) / sweep.SUMMARY).write_text(json.dumps({"status": "ok", "wall_time_s": 1.0}))
            yield task, sweep.RunResult("ok", wall_time_s=1.0)


def table(out):
    """results.csv but its wall-clock column."""
    with open(out / "results.csv", newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(f)]


def tracked(out):
    return {p.parent.name: json.loads(p.read_text())["tracked"] for p in sorted(out.glob("runs/*/summary.json"))}


def children(pid):
    """The pids of the live (not zombie) processes whose parent is `pid`."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                found.append(int(entry))
    return found


def alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_until(condition, timeout=60.0, what="the condition"):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)
