"""A checkpointed run resumed from its last checkpoint ends bit-identical to an uninterrupted run."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from builders import lattice_impact, write_scene

ROOT = Path(__file__).resolve().parent.parent

SCENE = lattice_impact(end_time=2.1e-6, simulation={"stop_when_decided": False},
                       output={"track_every": 10, "frames_every": 200})
# the same with rotation, a tangential spring (vector history) and rolling resistance
ROTATING = lattice_impact(end_time=2.1e-6, effects=("hertz", "gravity", "plasticity", "adhesion", "tangential_spring",
                                                    "rotation", "rolling_resistance"),
                          simulation={"stop_when_decided": False}, output={"track_every": 10, "frames_every": 200},
                          materials={"bronze": {"rolling_friction": 0.05}})


def _cli(*args, **kw):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.run([sys.executable, "-m", "taichi_dem.cli", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, **kw)


def _final_state(out):
    from taichi_dem.io import checkpoint

    arrays, meta = checkpoint.load(out)
    return arrays, meta


# Slow: the default run resumes the paper's effects bit-identically after a real SIGKILL
# (tests/faults/test_kill_resume.py).
@pytest.mark.parametrize("raw", [pytest.param(SCENE, marks=pytest.mark.slow), pytest.param(ROTATING, marks=pytest.mark.slow)],
                         ids=["paper", "rotating"])
def test_resume_is_bit_identical(raw, tmp_path):
    scene = write_scene(tmp_path / "scene.toml", raw)
    full, part = tmp_path / "full", tmp_path / "part"
    r = _cli("run", str(scene), "--out", str(full), "--threads", "2", "--quiet", "--checkpoint-every", "400")
    assert r.returncode == 0, r.stderr
    # the same run stopped early: its last checkpoint is at step 400, then resumed to the end
    r = _cli("run", str(scene), "--out", str(part), "--threads", "2", "--quiet", "--checkpoint-every", "400",
             "--set", "simulation.end_time=1.0e-6")
    assert r.returncode == 0, r.stderr
    _, meta = _final_state(part)
    assert meta["scene_raw"]["simulation"]["end_time"] == 1.0e-6
    # extend the stored scene's end time to the full run's, then resume
    from taichi_dem.io import checkpoint
    arrays, meta = checkpoint.load(part)
    meta["scene_raw"]["simulation"]["end_time"] = 2.1e-6
    checkpoint.save(part / checkpoint.CHECKPOINT_NAME, arrays, meta)
    (part / "summary.json").unlink()
    r = _cli("run", "--resume", str(part), "--threads", "2", "--quiet")
    assert r.returncode == 0, r.stderr
    a = json.loads((full / "summary.json").read_text())
    b = json.loads((part / "summary.json").read_text())
    assert a["steps"] == b["steps"]
    assert a["tracked"] == b["tracked"]
    assert a["energy"]["parts_final"] == b["energy"]["parts_final"]
    assert (full / "tracks.csv").read_text() == (part / "tracks.csv").read_text()
    assert (full / "energy.csv").read_text() == (part / "energy.csv").read_text()
    assert not [p.name for p in part.iterdir() if p.name.endswith(".part")]
    fa, _ = _final_state(full)
    fb, _ = _final_state(part)
    for name in ("state.position", "state.velocity") + (("state.angular_velocity",) if raw is ROTATING else ()):
        np.testing.assert_array_equal(fa[name], fb[name])


def test_frames_read_back_with_meshio(tmp_path):
    import meshio

    scene = write_scene(tmp_path / "scene.toml", SCENE)
    out = tmp_path / "out"
    r = _cli("run", str(scene), "--out", str(out), "--quiet", "--set", "simulation.end_time=9e-7")
    assert r.returncode == 0, r.stderr
    frames = sorted((out / "frames").glob("frame_*.vtu"))
    assert len(frames) >= 3
    index = (out / "frames.pvd").read_text()
    assert all(f.name in index for f in frames)
    mesh = meshio.read(frames[-1])
    assert mesh.points.shape == (28, 3)
    for key in ("radius", "velocity", "force", "n_contacts", "id", "ejected"):
        assert key in mesh.point_data
    np.testing.assert_allclose(mesh.point_data["radius"], 27e-6)
    summary = json.loads((out / "summary.json").read_text())
    incident = summary["tracked"]["incident"]
    np.testing.assert_array_equal(mesh.points[incident["index"]], incident["final_position"])
