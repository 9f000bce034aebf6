"""Thornton (1997) restitution of elastic-perfectly-plastic spheres, no adhesion.

V_y from 1/2 m* V_y^2 = 2/5 F_el delta_el, general in R*, m*, E* (docs/physics.md 2.4); e from
Thornton's closed form (2.5), checked against the table e(2, 5, 10, 20, 50).
"""

import math

import pytest

from builders import BRONZE, e_star, floor, hertz_contact_time, scene, sphere, sphere_mass

D = 55e-6
V_IMPACT = 0.5


def thornton_e(ratio):
    """e(V_i / V_y); 1 below yield."""
    if ratio <= 1.0:
        return 1.0
    q = 1.0 / ratio
    return math.sqrt(6 * math.sqrt(3) / 5) * math.sqrt(1 - q * q / 6) * (
        q / (q + 2 * math.sqrt(6 / 5 - q * q / 5))) ** 0.25


def test_closed_form_matches_published_table():
    for ratio, e in [(2, 0.93063), (5, 0.77334), (10, 0.65856), (20, 0.55711), (50, 0.44461)]:
        assert thornton_e(ratio) == pytest.approx(e, abs=1e-5)


def yield_stress_for(v_yield, r_star, m_star, estar):
    # V_y = [pi^5 R*^3 p_y^5 / (30 E*^4 m*)]^(1/2)  ->  p_y
    return (v_yield ** 2 * 30 * estar ** 4 * m_star / (math.pi ** 5 * r_star ** 3)) ** 0.2


def _impact(pair, ratio, taichi_runtime):
    from taichi_dem import Simulation

    m = sphere_mass(D, BRONZE)
    m_star, r_star = (m / 2, D / 4) if pair else (m, D / 2)
    estar = e_star(BRONZE)
    y = yield_stress_for(V_IMPACT / ratio, r_star, m_star, estar)
    materials = {"bronze": dict(BRONZE, yield_stress=y)}
    t_c = hertz_contact_time(m_star, r_star, estar, V_IMPACT)
    gap = 1e-8
    if pair:
        parts = [sphere((0, 0, 0), (0, 0, V_IMPACT / 2), D, name="a"),
                 sphere((0, 0, D + gap), (0, 0, -V_IMPACT / 2), D, name="b")]
        walls = []
    else:
        parts = [sphere((0, 0, D / 2 + gap), (0, 0, -V_IMPACT), D, name="a")]
        walls = [floor()]
    sc = scene(parts, walls=walls, effects=("hertz", "plasticity"), materials=materials, dt=t_c / 2000,
               end_time=gap / V_IMPACT + 4.0 * t_c, gravity=(0, 0, 0))
    s = Simulation(sc).run()
    assert s["tracked"]["a"]["n_contacts"] == 0       # the contact has ended
    if pair:
        return (s["tracked"]["b"]["final_velocity"][2] - s["tracked"]["a"]["final_velocity"][2]) / V_IMPACT, s
    return s["tracked"]["a"]["final_velocity"][2] / V_IMPACT, s


# every ratio of the table; four of them in the default run (each run compiles its own engine)
@pytest.mark.parametrize("ratio", [0.5, 2.0, 10.0, 100.0]
                         + [pytest.param(r, marks=pytest.mark.slow) for r in (1.0, 5.0, 20.0, 50.0)])
def test_sphere_wall_restitution(ratio, taichi_runtime):
    e, s = _impact(False, ratio, taichi_runtime)
    assert e == pytest.approx(thornton_e(ratio), rel=1e-2)
    assert abs(s["energy"]["drift"]) < 1e-3         # plastic dissipation accounts for the loss


@pytest.mark.parametrize("ratio", [2.0, 50.0]
                         + [pytest.param(r, marks=pytest.mark.slow) for r in (0.5, 10.0, 100.0)])
def test_free_pair_restitution(ratio, taichi_runtime):
    e, _ = _impact(True, ratio, taichi_runtime)
    assert e == pytest.approx(thornton_e(ratio), rel=1e-2)
