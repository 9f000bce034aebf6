"""Hertz elastic normal contact, paper eq. 3-7 (Hertz 1896; Johnson 1987).

    F_cn = k delta^(3/2),  k = 4/3 E* sqrt(R*)               (eq. 3, 5)
    R* = R1 R2 / (R1 + R2)          reduced radius, m        (eq. 6; sphere-wall: R* = R)
    1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2   effective modulus, Pa (eq. 7)
    delta = R1 + R2 - |x2 - x1|     overlap, m (> 0 in contact)

Stored elastic energy (2/5) k delta^(5/2) = (2/5) F delta.
"""

import taichi as ti


@ti.func
def normal_hertz_force(overlap, reduced_radius, effective_modulus):
    # k delta^(3/2) = (4/3) E* a delta with the contact radius a = sqrt(R* delta): one square
    # root, not two (sqrt(R*) sqrt(delta)); 1.03x the particle-steps/s on the 1,001-sphere
    # benchmark scene (1 thread, 2-core AMD EPYC, 2026-12-22)
    return 4.0 / 3.0 * effective_modulus * ti.sqrt(reduced_radius * overlap) * overlap


@ti.func
def normal_hertz_energy(overlap, reduced_radius, effective_modulus):
    return 0.4 * normal_hertz_force(overlap, reduced_radius, effective_modulus) * overlap


class Hertz:
    """Normal slot: elastic Hertz, no history. `c` holds the pair's coefficients."""

    @ti.func
    def force(overlap, reduced_radius, c, h):
        return normal_hertz_force(overlap, reduced_radius, c.effective_modulus), h

    @ti.func
    def stored_energy(overlap, reduced_radius, c, h):
        return normal_hertz_energy(overlap, reduced_radius, c.effective_modulus)

    @ti.func
    def dissipated_energy(reduced_radius, c, h):
        return 0.0

    @ti.func
    def contact_radius(overlap, reduced_radius, c, h):
        return ti.sqrt(reduced_radius * overlap)
