"""Coulomb sliding friction, paper eq. 13, without rotation (the paper's choice).

    F_ct = -mu (F_cn + F_adh) t,   t = v_t / |v_t|,   v_t = v_rel - (v_rel . n) n

F_cn is the magnitude of the repulsive (elastic-plastic) normal force and F_adh the pull-off
magnitude: this reading of eq. 13 equals Thornton & Yin's (1991) adhesive friction limit
mu (N + 2 F_c) for the net normal load N = F_cn - F_adh. Two materials: mu = min(mu_1, mu_2).

At vanishing tangential speed t is undefined: the impulse |F_ct| dt is capped at the impulse
that just stops the relative sliding in one step, so the force cannot reverse v_t and never
chatters. A sphere touching n others is stopped by all n contacts at once, so each contact's cap
is m* |v_t| / n with n the larger contact count of the pair (from the previous step, the same
for both sides): with the plain m* |v_t| cap, six capped lattice contacts reverse the sliding
five-fold every step and the bed vibrates itself apart.

Cost: nothing without a normal load, else one division, and a square root (|v_t|) only while it
slides. (A lattice's side-by-side spheres are placed touching at zero overlap; skipping such
contacts made the 1,001-sphere benchmark run 1.056x as fast at one thread: README, "Against
LIGGGHTS".)
With s = 1/m* x n (1/kg), the cap m* |v_t| / (n dt) wins exactly when mu N s dt >= |v_t|,
compared squared (the two comparisons can differ only within rounding of the boundary, where both
forces are the same to rounding); then F = -(1/(s dt)) v_t, else F = -(mu N / |v_t|) v_t.
"""

import taichi as ti


@ti.func
def friction_coulomb_force(relative_velocity, normal, friction, normal_load, stopping_inverse_mass, dt):
    """Force on the body whose velocity relative to the other is `relative_velocity`;
    stopping_inverse_mass = n / m* (1/kg) sets the cap (0 for two fixed bodies: no force)."""
    tangential = relative_velocity - relative_velocity.dot(normal) * normal
    speed_sq = tangential.dot(tangential)
    damp = stopping_inverse_mass * dt
    force = ti.math.vec3(0.0, 0.0, 0.0)
    limit = friction * normal_load
    if speed_sq > 0.0 and damp > 0.0 and limit > 0.0:
        reach = limit * damp                 # m/s: the sliding speed one step of the limit can stop
        if reach * reach >= speed_sq:
            force = -(1.0 / damp) * tangential
        else:
            force = -limit / ti.sqrt(speed_sq) * tangential
    return force


class CoulombCapped:
    """Tangential slot: the paper's law, no history. With rotation the relative velocity is that of
    the contact points and the cap uses the effective tangential mass (geometry.py)."""

    @ti.func
    def force(geom, c, normal_load, contact_radius, stopping_inverse_mass, dt, h):
        return friction_coulomb_force(geom.relative_velocity, geom.normal, c.friction, normal_load,
                                      stopping_inverse_mass, dt), h

    @ti.func
    def stored_energy(c, contact_radius, h):
        return 0.0
