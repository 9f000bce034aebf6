"""Hard cases stay stable: fast impacts, steps at the stability limit, 10:1 sizes, overlapped
starts, long resting contacts, f32 against f64. Each asserts physics, not just 'no crash'."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from builders import (BRONZE, e_star, floor, hertz_max_overlap, lattice_impact, scene, sphere, sphere_mass,
                      write_scene)

ROOT = Path(__file__).resolve().parents[2]
D = 54e-6


def _lattice_scene(tmp_path, n=6, speed=10.0, end_time=1.5e-6):
    """An n^3 lattice hit on top of a sphere, all five effects, run to end_time."""
    from taichi_dem import load_scene

    raw = lattice_impact(n=n, speed=speed, end_time=end_time, simulation={"stop_when_decided": False})
    path = write_scene(tmp_path / "lattice.toml", raw)
    return path, load_scene(path)


def _assert_no_tunnelling(sim):
    x = sim.engine.state.position.to_numpy()
    r = sim.engine.state.radius.to_numpy()
    assert np.all(np.isfinite(x))
    assert np.all(x[:, 2] - r > -0.05 * r)                      # nothing through the floor
    from scipy.spatial import cKDTree

    pairs = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray")
    d = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    reduced = r[pairs[:, 0]] * r[pairs[:, 1]] / (r[pairs[:, 0]] + r[pairs[:, 1]])
    overlap = r[pairs[:, 0]] + r[pairs[:, 1]] - d
    assert np.all(overlap < 0.5 * reduced)                      # nobody passed through a neighbour


@pytest.mark.parametrize("speed", [pytest.param(10.0, marks=pytest.mark.slow), 20.0])
def test_fast_impact_into_lattice(speed, tmp_path, taichi_runtime):
    from taichi_dem import Simulation

    _, sc = _lattice_scene(tmp_path, speed=speed)
    sim = Simulation(sc)
    s = sim.run()
    _assert_no_tunnelling(sim)
    assert s["tracked"]["incident"]["max_overlap"] > 0
    assert abs(s["energy"]["drift"]) < 5e-3
    assert s["max_overlap_ratio"] < 0.5                          # below the guard bound
    if s["max_overlap_ratio"] > 0.1:                             # outside the laws' range: said so
        assert any("warn_overlap_ratio" in w for w in s["warnings"])


@pytest.mark.slow
def test_fast_impact_into_paper_lattice(tmp_path, taichi_runtime):
    from taichi_dem import Simulation

    _, sc = _lattice_scene(tmp_path, speed=20.0, n=10)
    sim = Simulation(sc)
    s = sim.run()
    _assert_no_tunnelling(sim)
    assert abs(s["energy"]["drift"]) < 5e-3


def test_dt_just_below_bound_is_stable_just_above_is_refused(tmp_path, taichi_runtime):
    from taichi_dem import SceneError, Simulation
    from taichi_dem.physics.timestep import STABLE_FRACTION

    path, sc = _lattice_scene(tmp_path, speed=2.0, n=4)
    probe = Simulation(sc)
    bound = probe.dt_max
    assert bound == pytest.approx(STABLE_FRACTION * min(probe.t_rayleigh, probe.t_contact))
    from taichi_dem import load_scene

    below = Simulation(load_scene(path, [f"simulation.dt={0.99 * bound!r}"]))
    s = below.run()
    _assert_no_tunnelling(below)
    assert abs(s["energy"]["drift"]) < 2e-2
    with pytest.raises(SceneError) as err:
        Simulation(load_scene(path, [f"simulation.dt={1.01 * bound!r}"]))
    assert "simulation.dt" in str(err.value) and f"{bound:.4g}" in str(err.value)


def test_size_ratio_10_binary(taichi_runtime):
    from taichi_dem import Simulation

    d_big, d_small, v = 100e-6, 10e-6, 1.0
    m1, m2 = sphere_mass(d_big, BRONZE), sphere_mass(d_small, BRONZE)
    m_star = m1 * m2 / (m1 + m2)
    r_star = (d_big / 2) * (d_small / 2) / (d_big / 2 + d_small / 2)
    es = e_star(BRONZE)
    gap = 1e-8
    sc = scene([sphere((0, 0, 0), (0, 0, 0), d_big, name="big"),
                sphere((0, 0, (d_big + d_small) / 2 + gap), (0, 0, -v), d_small, name="small")],
               gravity=(0, 0, 0), end_time=gap / v + 1e-7)
    s = Simulation(sc).run()
    small, big = s["tracked"]["small"], s["tracked"]["big"]
    assert small["max_overlap"] == pytest.approx(hertz_max_overlap(m_star, r_star, es, v), rel=5e-3)
    # elastic: relative normal speed is restored, momentum shared as theory says
    v_rel = small["final_velocity"][2] - big["final_velocity"][2]
    assert v_rel == pytest.approx(v, rel=5e-3)
    assert m1 * big["final_velocity"][2] + m2 * small["final_velocity"][2] == pytest.approx(-m2 * v, rel=1e-9)


def test_size_ratio_10_small_sphere_onto_bed_of_large(taichi_runtime):
    """A 5.4 um sphere on a bed of 54 um spheres: the target is 1000x heavier, so the impact is
    the Hertz impact on a fixed sphere (m* ~ m_small within 0.1 %)."""
    from taichi_dem import Simulation

    d_small, v = D / 10, 0.5
    parts = [sphere(((i - 1) * D, (j - 1) * D, D / 2 + k * D), diameter=D) for i in range(3) for j in range(3)
             for k in range(2)]
    top = D / 2 + D
    parts.append(sphere((0, 0, top + D / 2 + d_small / 2 + 1e-8), (0, 0, -v), d_small, name="incident"))
    sc = scene(parts, walls=[floor()], gravity=(0, 0, 0), end_time=1e-8 / v + 5e-8)
    s = Simulation(sc).run()
    inc = s["tracked"]["incident"]
    m = sphere_mass(d_small, BRONZE)
    m_big = sphere_mass(D, BRONZE)
    r_star = (D / 2) * (d_small / 2) / (D / 2 + d_small / 2)
    expected = hertz_max_overlap(m * m_big / (m + m_big), r_star, e_star(BRONZE), v)
    assert inc["max_overlap"] == pytest.approx(expected, rel=5e-3)
    assert inc["final_velocity"][2] == pytest.approx(v, rel=5e-3)


def test_overlapped_start_below_bound_separates_without_nan(taichi_runtime):
    from taichi_dem import Simulation

    r_star = D / 4
    overlap = 0.3 * r_star                      # below guards.max_overlap_ratio = 0.5
    sc = scene([sphere((0, 0, 0), (0, 0, 0), D, name="a"), sphere((0, 0, D - overlap), (0, 0, 0), D, name="b")],
               effects=("hertz", "plasticity"), gravity=(0, 0, 0), end_time=2e-6,
               guards={"energy_rise": 0.05})
    sim = Simulation(sc)
    s = sim.run()
    a, b = s["tracked"]["a"], s["tracked"]["b"]
    assert np.all(np.isfinite(a["final_velocity"] + b["final_velocity"]))
    assert a["n_contacts"] == 0 and b["final_velocity"][2] > 0 > a["final_velocity"][2]
    # momentum stays zero; the elastic energy released is at most what the start stored
    assert a["final_velocity"][2] == pytest.approx(-b["final_velocity"][2], rel=1e-12)
    k = 4 / 3 * e_star(BRONZE) * math.sqrt(r_star)
    stored = 0.4 * k * overlap ** 2.5
    kinetic = s["energy"]["parts_final"]["kinetic"]
    assert 0 < kinetic <= stored * 1.001


def test_resting_bed_under_gravity_and_adhesion_stays_put(tmp_path, taichi_runtime):
    """A settled 4x4x4 lattice left alone for 1e-4 s (~5e4 steps). Near-contacts that settling
    left a hair apart snap shut under the constant adhesion (zero range: a force step at
    delta = 0), turning adhesion energy into vibration; stated bound: the total energy is
    conserved (2 % of the adhesion energy: each snap is a force step the integrator crosses
    in one dt), kinetic energy stays below 10 % of the bed's adhesion energy and does not
    grow, and no sphere drifts by more than 0.1 % of its diameter."""
    from taichi_dem import Simulation, load_scene

    path, _ = _lattice_scene(tmp_path, n=4, speed=0.0)
    sc = load_scene(path, ["simulation.end_time=1e-4", "simulation.stop_when_decided=false",
                           "impact.height=2e-5"])
    sim = Simulation(sc)
    assert sim.settle_report["quiet"]
    bed = sim.assembly.bed_indices
    x0 = sim.engine.state.position.to_numpy()[bed]
    e0 = sim.engine.energy()
    total0 = e0["kinetic"] + e0["elastic"] + e0["adhesion"] + e0["gravity"]
    kinetic = []
    for _ in range(10):
        sim.advance(sim.n_steps // 10)
        e = sim.engine.energy()
        kinetic.append(e["kinetic"])
        assert abs(e["kinetic"] + e["elastic"] + e["adhesion"] + e["gravity"] - total0) < 2e-2 * abs(e0["adhesion"])
    assert max(kinetic) < 0.1 * abs(e0["adhesion"])
    assert max(kinetic[5:]) <= 2.0 * max(kinetic[:5]) + 1e-30        # bounded: no growth
    x1 = sim.engine.state.position.to_numpy()[bed]
    assert np.max(np.abs(x1 - x0)) < 1e-3 * D


def _cli(*args):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.run([sys.executable, "-m", "taichi_dem.cli", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True)


@pytest.mark.slow      # two subprocess runs, 16 s
def test_f32_and_f64_give_the_same_outcome(tmp_path):
    """The paper case (6x6x6 here for speed, on top of a sphere) in both precisions."""
    path, _ = _lattice_scene(tmp_path, n=6, speed=0.6, end_time=4e-6)
    outcomes = {}
    for precision in ("f64", "f32"):
        out = tmp_path / precision
        r = _cli("run", str(path), "--out", str(out), "--quiet", "--threads", "1",
                 "--set", f"simulation.precision={precision}", "--set", "simulation.stop_when_decided=true")
        assert r.returncode == 0, r.stderr
        s = json.loads((out / "summary.json").read_text())
        outcomes[precision] = s
    a, b = outcomes["f64"]["tracked"]["incident"], outcomes["f32"]["tracked"]["incident"]
    assert b["max_overlap"] == pytest.approx(a["max_overlap"], rel=2e-3)
    assert outcomes["f32"]["outcome"]["ejected_count"] == outcomes["f64"]["outcome"]["ejected_count"]
    assert outcomes["f32"]["outcome"]["incident"]["stuck"] == outcomes["f64"]["outcome"]["incident"]["stuck"]
