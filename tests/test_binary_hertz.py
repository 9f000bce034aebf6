"""Binary elastic impacts against Hertz theory (Johnson 1987), sphere-sphere and sphere-wall."""

import pytest

from builders import BRONZE, GLASS, e_star, floor, hertz_contact_time, hertz_max_overlap, scene, sphere, sphere_mass

MATERIALS = {"bronze": BRONZE, "glass": GLASS}
D = 55e-6
GAP = 2e-8


def _run(sc, taichi_runtime):
    from taichi_dem import Simulation

    return Simulation(sc).run()


@pytest.mark.parametrize("material", ["bronze", "glass"])
def test_sphere_sphere(material, taichi_runtime):
    v = 0.2
    mat = MATERIALS[material]
    m_star = sphere_mass(D, mat) / 2.0
    r_star = D / 4.0
    es = e_star(mat)
    t_c = hertz_contact_time(m_star, r_star, es, v)
    dt = t_c / 1000.0
    end = GAP / v + 1.5 * t_c
    sc = scene([sphere((0, 0, 0), (0, 0, v / 2), D, material, "a"),
                sphere((0, 0, D + GAP), (0, 0, -v / 2), D, material, "b")],
               dt=dt, end_time=end, gravity=(0, 0, 0))
    s = _run(sc, taichi_runtime)
    a = s["tracked"]["a"]
    assert a["max_overlap"] == pytest.approx(hertz_max_overlap(m_star, r_star, es, v), rel=5e-3)
    assert a["contact_duration"] == pytest.approx(t_c, rel=5e-3)
    rebound = s["tracked"]["b"]["final_velocity"][2] - a["final_velocity"][2]
    assert rebound == pytest.approx(v, rel=5e-3)


@pytest.mark.parametrize("material", ["bronze", "glass"])
def test_sphere_wall(material, taichi_runtime):
    v = 1.0
    mat = MATERIALS[material]
    m_star = sphere_mass(D, mat)
    r_star = D / 2.0
    es = e_star(mat)
    t_c = hertz_contact_time(m_star, r_star, es, v)
    dt = t_c / 1000.0
    sc = scene([sphere((0, 0, D / 2 + GAP), (0, 0, -v), D, material, "a")], walls=[floor(material)],
               dt=dt, end_time=GAP / v + 1.5 * t_c, gravity=(0, 0, 0))
    s = _run(sc, taichi_runtime)
    a = s["tracked"]["a"]
    assert a["max_overlap"] == pytest.approx(hertz_max_overlap(m_star, r_star, es, v), rel=5e-3)
    assert a["contact_duration"] == pytest.approx(t_c, rel=5e-3)
    assert a["final_velocity"][2] == pytest.approx(v, rel=5e-3)


def test_unequal_materials_pair(taichi_runtime):
    """Bronze on glass: E* mixes both materials (paper eq. 7), m* and R* both spheres."""
    v = 0.5
    d_glass = 80e-6
    m1, m2 = sphere_mass(D, BRONZE), sphere_mass(d_glass, GLASS)
    m_star = m1 * m2 / (m1 + m2)
    r_star = (D / 2) * (d_glass / 2) / (D / 2 + d_glass / 2)
    es = e_star(BRONZE, GLASS)
    t_c = hertz_contact_time(m_star, r_star, es, v)
    sc = scene([sphere((0, 0, 0), (0, 0, 0), D, "bronze", "a"),
                sphere((0, 0, D / 2 + d_glass / 2 + GAP), (0, 0, -v), d_glass, "glass", "b")],
               dt=t_c / 1000, end_time=GAP / v + 1.5 * t_c, gravity=(0, 0, 0))
    s = _run(sc, taichi_runtime)
    assert s["tracked"]["a"]["max_overlap"] == pytest.approx(hertz_max_overlap(m_star, r_star, es, v), rel=5e-3)
    assert s["tracked"]["a"]["contact_duration"] == pytest.approx(t_c, rel=5e-3)
