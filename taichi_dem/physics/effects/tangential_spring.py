"""Incremental tangential spring with a Coulomb limit (Mindlin 1949 no-slip stiffness; the
LIGGGHTS `tangential history` / LAMMPS `tangential mindlin` form; docs/physics.md sec. 10).

Each step the stored elastic displacement xi (m) is turned into the current tangent plane,
keeping its length, then grows with the tangential velocity of the contact points:

    xi <- |xi| (xi - (xi.n) n) / |xi - (xi.n) n|,   xi += v_t dt,   F_t = -k_t xi
    k_t = 8 G* a      a: contact radius (sqrt(R* delta) loading, Thornton's radius unloading), m
    1/G* = (2 - nu1)/G1 + (2 - nu2)/G2,  G = E / (2 (1 + nu))
    |F_t| <= mu (F_cn + F_adh): beyond, F_t is scaled onto the limit and xi = -F_t / k_t (slip)

xi is seen from the row's own particle (the partner holds -xi) and resets when the contact
ends. The spring stores k_t |xi|^2 / 2; the rest of the tangential work is dissipated by slip.
No tangential damping: a stuck contact keeps oscillating at sqrt(k_t / m_t).

k_t follows the overlap while xi is held, so the stored k_t |xi|^2 / 2 changes with no matching
normal force: a stuck contact that vibrates in its normal direction trades energy with that
vibration through the spring alone. With a = a0 (1 + eps sin wt) and xi = xi0 + eta sin(wt + phi)
the spring gives out pi k0 eps xi0 eta sin(phi) per cycle (k0 = 8 G* a0; to first order in eps and
eta), which feeds the vibration wherever the two motions keep that phase: in a bed at rest it
does, contact by contact, and the drag of a preparation has to fight it. The rescaled spring
(LAMMPS `tangential mindlin_rescale`) scales xi by a / a_last first whenever the contact radius
shrinks, so that unloading lowers k_t xi as a^2 instead of a: over the same cycle it gives out
2 pi k0 eps xi0 eta sin(phi) - 2 k0 eps xi0^2, less than zero at every phase while eta < xi0 / pi.
On loading both springs are the same; as the contact radius goes to 0 (Thornton unloading, the
touching tolerance) xi goes with it. The ledger books what either spring gives out or takes in
as friction work (`dissipated_friction` is the tangential work less the stored k_t |xi|^2 / 2),
so neither shows in `energy.drift`.
"""

import taichi as ti


@ti.func
def tangential_spring_force(displacement, relative_velocity, normal, stiffness, limit, dt):
    """(force on the first body, updated displacement)."""
    length_sq = displacement.dot(displacement)
    xi = displacement - displacement.dot(normal) * normal
    turned_sq = xi.dot(xi)
    if turned_sq > 0.0:
        xi *= ti.sqrt(length_sq / turned_sq)
    xi += (relative_velocity - relative_velocity.dot(normal) * normal) * dt
    force = -stiffness * xi
    force_sq = force.dot(force)
    if force_sq > limit * limit:
        scale = limit / ti.sqrt(force_sq)
        force *= scale
        xi *= scale
    return force, xi


class MindlinSpring:
    """Tangential slot: history `tangential_displacement` (vector, m)."""

    @ti.func
    def force(geom, c, normal_load, contact_radius, stopping_inverse_mass, dt, h):
        force, h.tangential_displacement = tangential_spring_force(
            h.tangential_displacement, geom.relative_velocity, geom.normal, 8.0 * c.shear_modulus * contact_radius,
            c.friction * normal_load, dt)
        return force, h

    @ti.func
    def stored_energy(c, contact_radius, h):
        xi = h.tangential_displacement
        return 4.0 * c.shear_modulus * contact_radius * xi.dot(xi)


@ti.func
def rescaled_spring_force(displacement, last_radius, contact_radius, relative_velocity, normal, stiffness, limit,
                          dt):
    """(force on the first body, updated displacement): `tangential_spring_force` after xi is
    scaled by a / a_last if the contact radius has shrunk since the last evaluation."""
    xi = displacement
    if contact_radius < last_radius:
        xi = displacement * (contact_radius / last_radius)
    return tangential_spring_force(xi, relative_velocity, normal, stiffness, limit, dt)


class RescaledMindlinSpring(MindlinSpring):
    """Tangential slot: histories `tangential_displacement` (vector, m) and
    `tangential_contact_radius` (m, a at the last evaluation; 0 on the contact's first)."""

    @ti.func
    def force(geom, c, normal_load, contact_radius, stopping_inverse_mass, dt, h):
        force, h.tangential_displacement = rescaled_spring_force(
            h.tangential_displacement, h.tangential_contact_radius, contact_radius, geom.relative_velocity,
            geom.normal, 8.0 * c.shear_modulus * contact_radius, c.friction * normal_load, dt)
        h.tangential_contact_radius = contact_radius
        return force, h
