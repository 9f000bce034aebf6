"""Twisting resistance: Coulomb friction over the contact disc against the relative spin about
the normal (beyond the paper; docs/physics.md sec. 10).

    M_tw = -(3 pi / 16) mu a N s / |s|,   s = ((omega_i - omega_j) . n) n

a is the contact radius of the normal law, N = F_cn + F_adh the friction load and mu the
`friction` of the pair. 3 pi / 16 a mu N is the torque that full slip over a disc under Hertz's
pressure p0 sqrt(1 - rho^2 / a^2) transmits (Lubkin 1951; Johnson, Contact Mechanics, 1985):
mu integral(p rho dA) = pi^2 mu p0 a^3 / 8 with p0 = 3 N / (2 pi a^2). Without it the spin about
a contact normal is free, and a chain of spheres hanging from the bed by adhesion turns about its
own axis under gravity and never comes to rest. Like rolling resistance, the torque impulse is
capped at what stops s in one step, shared among the contacts that stop it; the partner
receives -M_tw.
"""

import taichi as ti

FULL_SLIP_ARM = 3.0 * ti.math.pi / 16.0     # torque / (mu a N) of full slip under Hertz pressure


@ti.func
def twisting_sliding_torque(relative_spin, normal, friction, contact_radius, normal_load,
                            stopping_inverse_inertia, dt):
    twist = relative_spin.dot(normal)
    damp = stopping_inverse_inertia * dt
    torque = ti.math.vec3(0.0, 0.0, 0.0)
    if twist != 0.0 and damp > 0.0:
        limit = FULL_SLIP_ARM * friction * contact_radius * normal_load
        magnitude = ti.min(limit, ti.abs(twist) / damp)
        torque = -magnitude * ti.math.sign(twist) * normal
    return torque


class SlidingTorque:
    """Twisting slot: no history."""

    @ti.func
    def torque(geom, c, normal_load, contact_radius, shares, dt):
        return twisting_sliding_torque(geom.relative_spin, geom.normal, c.friction, contact_radius, normal_load,
                                       geom.inverse_inertia_sum * shares, dt)
