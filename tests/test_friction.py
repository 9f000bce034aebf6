"""Coulomb friction (paper eq. 13): deceleration mu g, no creep on a slope, zero-cost when off."""

import math

import numpy as np
import pytest

from builders import BRONZE, e_star, scene, sphere, sphere_mass

D = 55e-6
G = 9.81


def resting_height(material=BRONZE, diameter=D, g=G, cos_angle=1.0):
    """Centre height above a wall of the same material at the static Hertz overlap."""
    m = sphere_mass(diameter, material)
    estar = 1.0 / (2 * (1 - material["poisson_ratio"] ** 2) / material["youngs_modulus"])
    k = 4 / 3 * estar * math.sqrt(diameter / 2)
    overlap = (m * g * cos_angle / k) ** (2 / 3)
    return diameter / 2 - overlap


def test_sliding_decelerates_at_mu_g(taichi_runtime):
    from taichi_dem import Simulation

    mu, v0, duration = 0.2, 2e-3, 2e-4
    materials = {"bronze": dict(BRONZE, friction=mu)}
    sc = scene([sphere((0, 0, resting_height()), (v0, 0, 0), D, name="s")],
               walls=[{"point": [0, 0, 0], "normal": [0, 0, 1], "material": "bronze"}],
               effects=("hertz", "gravity", "friction"), materials=materials, end_time=duration,
               track_every=1000)
    s = Simulation(sc).run()
    vx = s["tracked"]["s"]["final_velocity"][0]
    deceleration = (v0 - vx) / s["simulated_time"]
    assert deceleration == pytest.approx(mu * G, rel=1e-2)


def test_no_creep_on_slope_below_friction_angle(taichi_runtime):
    """Resting on a 5 degree slope with mu = 0.2 (friction angle 11.3 degrees): the creep speed
    stays at the stated bound, one step of unresisted tangential acceleration g sin(theta) dt
    (the capped impulse stops the sliding measured at the start of each step; 1.7e-9 m/s here)."""
    from taichi_dem import Simulation

    theta = math.radians(5.0)
    normal = [-math.sin(theta), 0.0, math.cos(theta)]
    h = resting_height(cos_angle=math.cos(theta))
    start = [h * n for n in normal]
    sc = scene([sphere(start, (0, 0, 0), D, name="s")],
               walls=[{"point": [0, 0, 0], "normal": normal, "material": "bronze"}],
               effects=("hertz", "gravity", "friction"), end_time=1e-4, track_every=1000)
    sim = Simulation(sc)
    s = sim.run()
    moved = np.subtract(s["tracked"]["s"]["final_position"], start)
    along_slope = abs(moved[0] * math.cos(theta) + moved[2] * math.sin(theta))
    creep_bound = G * math.sin(theta) * sim.dt            # m/s
    assert along_slope <= 1.02 * creep_bound * s["simulated_time"]
    speed = np.linalg.norm(s["tracked"]["s"]["final_velocity"])
    assert speed <= 1.02 * creep_bound


def _lattice_impact(effects, materials, integrator="velocity_verlet"):
    parts = []
    for i in range(3):
        for j in range(3):
            for k in range(3):
                parts.append(sphere(((i - 1) * D, (j - 1) * D, D / 2 + k * D)))
    parts.append(sphere((0.3 * D, 0.2 * D, 2.5 * D + D + 1e-7), (0.05, 0.0, -0.5), D, name="incident"))
    return scene(parts, walls=[{"point": [0, 0, 0], "normal": [0, 0, 1], "material": "bronze"}],
                 effects=effects, materials=materials, end_time=1e-6, integrator=integrator)


@pytest.mark.parametrize("effect,key", [("friction", "friction"),
                                        pytest.param("adhesion", "surface_energy", marks=pytest.mark.slow)])
def test_effect_off_equals_zero_coefficient_bitwise(effect, key, taichi_runtime):
    from taichi_dem import Simulation

    zero = {"bronze": dict(BRONZE, **{key: 0.0})}
    off = Simulation(_lattice_impact(("hertz", "gravity", "plasticity"), zero))
    on = Simulation(_lattice_impact(("hertz", "gravity", "plasticity", effect), zero))
    off.run()
    on.run()
    x_off, x_on = off.engine.state.position.to_numpy(), on.engine.state.position.to_numpy()
    assert np.any(x_off != off.assembly.position)          # something moved
    np.testing.assert_array_equal(x_off, x_on)
    np.testing.assert_array_equal(off.engine.state.velocity.to_numpy(), on.engine.state.velocity.to_numpy())


def test_disabled_effects_allocate_nothing(taichi_runtime):
    from taichi_dem import Simulation

    sim = Simulation(_lattice_impact(("hertz",), None))
    assert sim.engine.history is None
    assert sim.engine.pairs.names == ("effective_modulus",)
    assert not hasattr(sim.engine.state, "friction_force")
    full = Simulation(_lattice_impact(("hertz", "plasticity", "adhesion", "friction"), None))
    assert [f.name for f in full.engine.history.fields] == ["overlap_max"]
    assert set(full.engine.pairs.names) == {"effective_modulus", "yield_stress", "surface_energy", "friction"}
    assert hasattr(full.engine.state, "friction_force")
