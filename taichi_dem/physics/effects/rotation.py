"""Rotation of solid spheres (beyond the paper, which has none; docs/physics.md sec. 10).

    I = 2/5 m r^2                          moment of inertia of a solid sphere, kg m^2
    d(omega)/dt = tau / I                  tau: torque of the tangential forces and the couples, N m
    v_rel = v_i - v_j + (a_i omega_i + a_j omega_j) x n     velocity of i's contact point relative to j's

n points from i to j; a is the distance from a centre to the contact point: r - delta/2 for a
pair, r - delta against a wall. A tangential force F_t on i at its contact point gives i the
torque a_i n x F_t, and its partner a_j n x F_t (the force and the arm both flip).
"""

import taichi as ti


class SolidSphere:
    """Rotation slot: how a sphere turns; no contact law of its own."""

    @ti.func
    def inverse_inertia(inverse_mass, radius):
        """1/I = 5 / (2 m r^2) (0 for a fixed sphere)."""
        return 2.5 * inverse_mass / (radius * radius)

    @ti.func
    def pair_arm(radius, overlap):
        return radius - 0.5 * ti.max(overlap, 0.0)

    @ti.func
    def wall_arm(radius, overlap):
        return radius - ti.max(overlap, 0.0)
