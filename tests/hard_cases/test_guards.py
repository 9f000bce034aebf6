"""Stability guards stop a run with exit 3, name particle, quantity and step, suggest a dt, and
leave a last checkpoint and frame."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCENE = """
[simulation]
dt = {dt}
allow_unstable = true
end_time = 2e-6
integrator = "{integrator}"
effects = ["hertz"]

[[particles]]
name = "a"
position = [0.0, 0.0, 0.0]
velocity = [0.0, 0.0, 1.0]
diameter = 5.5e-5
material = "bronze"

[[particles]]
name = "b"
position = [0.0, 0.0, 5.6e-5]
velocity = [0.0, 0.0, -1.0]
diameter = 5.5e-5
material = "bronze"

[output]
frames_every = 100
"""


def _run(tmp_path, dt, integrator="velocity_verlet", extra=()):
    path = tmp_path / "scene.toml"
    path.write_text(textwrap.dedent(SCENE.format(dt=dt, integrator=integrator)))
    out = tmp_path / "out"
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    r = subprocess.run([sys.executable, "-m", "taichi_dem.cli", "run", str(path), "--out", str(out), "--quiet",
                        *extra], cwd=ROOT, env=env, capture_output=True, text=True)
    return r, out


def test_huge_step_trips_with_exit_3(tmp_path):
    r, out = _run(tmp_path, 2e-7)                  # 15x the stability bound
    assert r.returncode == 3, r.stderr
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")][0]
    assert "guard tripped at step" in line and "simulation.dt" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "tripped"
    assert summary["trip"]["quantity"] in ("overlap_ratio", "step_displacement", "position", "energy")
    assert 0 < summary["trip"]["suggested_dt"] < 2e-7
    assert (out / "checkpoint.npz").exists() and (out / "frames.pvd").exists()


def test_fast_move_trips_displacement_guard_naming_the_particle(tmp_path):
    r, out = _run(tmp_path, 5e-6, extra=["--set", "particles.1.position=[0.0, 0.0, 1e-3]"])
    assert r.returncode == 3, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trip"]["quantity"] == "step_displacement"
    assert summary["trip"]["particle"] in (0, 1) and summary["trip"]["step"] == 1
    assert f"particle {summary['trip']['particle']}" in summary["trip"]["message"]


def test_energy_rise_trips_forward_euler(tmp_path):
    r, out = _run(tmp_path, 1.2e-8, "explicit_euler", ["--set", "guards.energy_rise=0.02"])
    assert r.returncode == 3, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trip"]["quantity"] == "energy"
    assert "velocity_verlet" in summary["trip"]["message"]


def test_guarded_run_at_safe_dt_does_not_trip(tmp_path):
    r, out = _run(tmp_path, 1e-9)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and abs(summary["energy"]["drift"]) < 1e-4
