"""Energy and momentum invariants of the elastic engine, and the paper's explicit-Euler drift."""

import numpy as np
import pytest

from builders import floor, scene, sphere

D = 55e-6


def lattice_4x4x4_with_incident(v=0.5, spacing=D):
    parts = []
    for i in range(4):
        for j in range(4):
            for k in range(4):
                parts.append(sphere(((i - 1.5) * spacing, (j - 1.5) * spacing, D / 2 + k * spacing)))
    top = D / 2 + 3 * spacing
    parts.append(sphere((0.5 * spacing, 0.5 * spacing, top + D + 1e-7), (0, 0, -v), D, name="incident"))
    return parts


def _sim(sc):
    from taichi_dem import Simulation

    return Simulation(sc)


def test_lattice_energy_conserved_velocity_verlet(taichi_runtime):
    sc = scene(lattice_4x4x4_with_incident(), walls=[floor()], end_time=1.5e-6, gravity=(0, 0, 0))
    s = _sim(sc).run()
    assert s["tracked"]["incident"]["max_overlap"] > 0.0       # the impact happened
    assert abs(s["energy"]["drift"]) < 1e-3
    assert abs(s["energy"]["final"] - s["energy"]["initial"]) < 1e-3 * s["energy"]["initial"]


@pytest.mark.slow      # 14 s
def test_explicit_euler_drift_shrinks_with_dt(taichi_runtime):
    """Forward Euler gains energy (restitution error ~ +5.6/N, docs/physics.md 1.1): halving dt halves it."""
    drifts = []
    for dt in (4e-10, 2e-10, 1e-10):
        sc = scene(lattice_4x4x4_with_incident(), walls=[floor()], end_time=1.2e-6, gravity=(0, 0, 0),
                   integrator="explicit_euler", dt=dt, guards={"energy_rise": 1.0})
        drifts.append(_sim(sc).run()["energy"]["drift"])
    assert all(d > 0 for d in drifts)                # energy is created, not lost
    assert drifts[0] > drifts[1] > drifts[2]
    assert drifts[0] / drifts[1] == pytest.approx(2.0, rel=0.25)    # first order in dt
    assert drifts[1] / drifts[2] == pytest.approx(2.0, rel=0.25)


def test_momentum_conserved_free_cluster(taichi_runtime):
    rng = np.random.default_rng(3)
    parts = []
    for k in range(27):
        i, j, m = k % 3, (k // 3) % 3, k // 9
        pos = np.array([i, j, m]) * 1.02 * D + rng.normal(0, 1e-7, 3)
        vel = rng.normal(0, 0.3, 3)
        parts.append(sphere(pos, vel, D * rng.uniform(0.9, 1.1)))
    sc = scene(parts, effects=("hertz",), end_time=2e-6, gravity=(0, 0, 0))
    sim = _sim(sc)
    st = sim.engine.state
    p0 = (st.mass.to_numpy()[:, None] * st.velocity.to_numpy()).sum(axis=0)
    s = sim.run()
    assert s["max_overlap_ratio"] > 0.0
    p1 = (st.mass.to_numpy()[:, None] * st.velocity.to_numpy()).sum(axis=0)
    scale = np.abs(st.mass.to_numpy()[:, None] * st.velocity.to_numpy()).sum()
    assert np.all(np.abs(p1 - p0) <= 1e-13 * scale)


def test_newton_third_law_pair_forces_exact(taichi_runtime):
    sc = scene([sphere((0, 0, 0), (0, 0, 0.1), D, name="a"),
                sphere((1e-6, 2e-6, D * 0.999), (0, 0, -0.1), D * 1.2, name="b")],
               end_time=1e-8, gravity=(0, 0, 0))
    sim = _sim(sc)
    f = sim.engine.state.force.to_numpy()
    assert np.linalg.norm(f[0]) > 0
    np.testing.assert_array_equal(f[0], -f[1])
