"""Constant adhesion (paper eq. 12): conservative alone, sticking with plasticity.

The energy balance of the paper's model (docs/physics.md 3.4), solved here in closed form:
loading  W_L(delta*) - F_adh delta* = 1/2 m* V^2,
rebound  KE = 2/5 F* (delta* - delta_p) - F_adh delta*;  stick iff KE < 0.
"""

import math

import pytest
from scipy.optimize import brentq

from builders import BRONZE, e_star, hertz_contact_time, scene, sphere, sphere_mass

D = 55e-6


class PaperModel:
    """Closed-form outcome of one impact on a fixed sphere (m* = m, R* = R/2)."""

    def __init__(self, yield_stress, surface_energy, material=BRONZE, diameter=D):
        self.m = sphere_mass(diameter, material)
        self.r = diameter / 4
        self.e = e_star(material)
        self.y = yield_stress
        self.k = 4 / 3 * self.e * math.sqrt(self.r)
        self.d_y = (math.pi * yield_stress / (2 * self.e)) ** 2 * self.r
        self.f_y = self.k * self.d_y ** 1.5
        self.f_adh = 1.5 * math.pi * self.r * surface_energy

    def load_force(self, d):
        return self.k * d ** 1.5 if d <= self.d_y else self.f_y + math.pi * self.r * self.y * (d - self.d_y)

    def load_work(self, d):
        if d <= self.d_y:
            return 0.4 * self.k * d ** 2.5
        x = d - self.d_y
        return 0.4 * self.k * self.d_y ** 2.5 + self.f_y * x + 0.5 * math.pi * self.r * self.y * x * x

    def rebound_energy(self, v):
        ke = 0.5 * self.m * v * v
        d_max = brentq(lambda d: self.load_work(d) - self.f_adh * d - ke, 1e-14, 1e-5, xtol=1e-22)
        f_max = self.load_force(d_max)
        if d_max > self.d_y:
            a3 = (self.r * d_max) ** 1.5
            r_p = 4 * self.e * a3 / (3 * f_max)
            d_p = d_max - self.r * d_max / r_p
        else:
            d_p = 0.0
        return 0.4 * f_max * (d_max - d_p) - self.f_adh * d_max

    def restitution(self, v):
        ke = self.rebound_energy(v)
        return math.sqrt(ke / (0.5 * self.m * v * v)) if ke > 0 else 0.0

    def sticking_speed(self):
        return brentq(self.rebound_energy, 1e-3, 10.0, xtol=1e-10)


def test_closed_form_reproduces_reference_values():
    model = PaperModel(0.4e9, 0.1)
    for v, e in [(0.1, 0.52925), (0.3, 0.41123), (0.52, 0.36108), (1.0, 0.30867), (2.0, 0.26088)]:
        assert model.restitution(v) == pytest.approx(e, abs=2e-5)


def _on_fixed_sphere(v, yield_stress, surface_energy, effects, n_contact_times=3.0, steps_per_contact=1000):
    from taichi_dem import Simulation

    m = sphere_mass(D, BRONZE)
    t_c = hertz_contact_time(m, D / 4, e_star(BRONZE), v)
    gap = 1e-8
    materials = {"bronze": dict(BRONZE, yield_stress=yield_stress, surface_energy=surface_energy)}
    sc = scene([sphere((0, 0, 0), (0, 0, 0), D, fixed=True),
                sphere((0, 0, D + gap), (0, 0, -v), D, name="incident")],
               effects=effects, materials=materials, gravity=(0, 0, 0), dt=t_c / steps_per_contact,
               end_time=gap / v + n_contact_times * t_c)
    return Simulation(sc).run()


def test_adhesion_alone_is_conservative(taichi_runtime):
    v = 0.5
    s = _on_fixed_sphere(v, 0.4e9, 0.4, ("hertz", "adhesion"))
    inc = s["tracked"]["incident"]
    assert inc["n_contacts"] == 0
    assert inc["final_velocity"][2] == pytest.approx(v, rel=2e-3)


@pytest.mark.parametrize("v", [0.3, pytest.param(1.0, marks=pytest.mark.slow)])
def test_plastic_adhesive_restitution(v, taichi_runtime):
    s = _on_fixed_sphere(v, 0.4e9, 0.1, ("hertz", "plasticity", "adhesion"), n_contact_times=5.0)
    inc = s["tracked"]["incident"]
    assert inc["n_contacts"] == 0
    assert inc["final_velocity"][2] / v == pytest.approx(PaperModel(0.4e9, 0.1).restitution(v), rel=1e-2)


@pytest.mark.parametrize("surface_energy", [0.4, pytest.param(0.2, marks=pytest.mark.slow)])
def test_sticking_threshold(surface_energy, taichi_runtime):
    y = 0.2e9
    v_stick = PaperModel(y, surface_energy).sticking_speed()
    below = _on_fixed_sphere(0.85 * v_stick, y, surface_energy, ("hertz", "plasticity", "adhesion"),
                             n_contact_times=6.0)["tracked"]["incident"]
    above = _on_fixed_sphere(1.15 * v_stick, y, surface_energy, ("hertz", "plasticity", "adhesion"),
                             n_contact_times=6.0)["tracked"]["incident"]
    assert below["n_contacts"] == 1                      # stuck: still in contact
    assert above["n_contacts"] == 0 and above["final_velocity"][2] > 0


def test_sticking_speed_falls_with_surface_energy():
    speeds = [PaperModel(0.2e9, g).sticking_speed() for g in (0.6, 0.4, 0.2, 0.1)]
    assert all(a > b for a, b in zip(speeds, speeds[1:]))
    # y = 0.2 GPa, Gamma = 0.4 J/m^2 on a fixed sphere sticks near 0.24 m/s (docs/physics.md 3.4 table)
    assert 0.15 < speeds[1] < 0.35
