"""The contact model: the enabled laws composed in the registry's slot order.

Slots (MercuryDPM `Interaction::computeForce`, LAMMPS `GranularModel::calculate_forces`):
normal law (Hertz, or Thornton plasticity, which replaces it) -> adhesion (adds to the normal
force, hands its magnitude to the tangential, rolling and twisting laws) -> tangential law (the
paper's Coulomb friction, or a tangential spring) -> rolling resistance -> twisting resistance
(the last two: couples, torques with no force). The body slot (gravity) acts on
particles, not contacts; the rotation slot changes the geometry (contact-point velocities). A slot that is off is not compiled
(`ti.static`), and the laws are looked up in the registry, never by name here.

One model serves particle pairs and walls alike: it sees a `ContactGeometry` and the contact's
history struct `h` (or 0 when no enabled effect keeps history). Sign convention: the normal
points from the body the force acts on towards the other body; the repulsive force on that body
is -F n.
"""

import taichi as ti

from ..physics.effects import EFFECTS, history_fields, slot_laws


@ti.data_oriented
class ContactModel:
    def __init__(self, effects, pairs, contact_tolerance):
        laws = slot_laws(effects)
        self.has_contacts = "normal" in laws
        self.has_adhesion = "adhesion" in laws
        self.has_tangential = "tangential" in laws
        self.has_rotation = "rotation" in laws
        self.has_rolling = "rolling" in laws
        self.has_twisting = "twisting" in laws
        self.has_history = bool(history_fields(effects))
        # a contact that ends books the work its history says it dissipated (plasticity)
        self.books_ended_work = any("dissipated_plastic" in EFFECTS[e].energy for e in effects)
        self.normal = laws["normal"].law_class() if self.has_contacts else None
        self.adhesion = laws["adhesion"].law_class() if self.has_adhesion else None
        self.tangential = laws["tangential"].law_class() if self.has_tangential else None
        self.rolling = laws["rolling"].law_class() if self.has_rolling else None
        self.twisting = laws["twisting"].law_class() if self.has_twisting else None
        self.pairs = pairs
        self.contact_tolerance = contact_tolerance   # touching while overlap > -tol R*

    @ti.func
    def touching(self, geom):
        return geom.overlap > -self.contact_tolerance * geom.reduced_radius

    @ti.func
    def force(self, geom, mat_a, mat_b, shares, h, dt):
        """(force on the first body, its tangential part, the couple on it (rolling and twisting
        torque), updated history) of a touching contact.

        `shares` (>= 1) divides the tangential, rolling and twisting stopping impulses among the
        contacts that stop the same motion (see `physics.effects.friction`)."""
        c = self.pairs.get(mat_a, mat_b)
        compression = ti.max(geom.overlap, 0.0)
        repulsive, h = self.normal.force(compression, geom.reduced_radius, c, h)
        pulloff = 0.0
        if ti.static(self.has_adhesion):
            pulloff = self.adhesion.pulloff_force(geom.reduced_radius, c)
        force = -(repulsive - pulloff) * geom.normal
        contact_radius = 0.0
        if ti.static(self.has_tangential or self.has_twisting):
            contact_radius = self.normal.contact_radius(compression, geom.reduced_radius, c, h)
        tangential = ti.math.vec3(0.0, 0.0, 0.0)
        if ti.static(self.has_tangential):
            tangential, h = self.tangential.force(geom, c, repulsive + pulloff, contact_radius,
                                                  geom.inverse_mass_tangential * shares, dt, h)
            force += tangential
        couple = ti.math.vec3(0.0, 0.0, 0.0)
        if ti.static(self.has_rolling):
            couple += self.rolling.torque(geom, c, repulsive + pulloff, shares, dt)
        if ti.static(self.has_twisting):
            couple += self.twisting.torque(geom, c, repulsive + pulloff, contact_radius, shares, dt)
        return force, tangential, couple, h

    @ti.func
    def energy(self, geom, mat_a, mat_b, h):
        """(normal elastic stored, tangential elastic stored, adhesion potential, work dissipated so far)
        of a touching contact, J."""
        c = self.pairs.get(mat_a, mat_b)
        compression = ti.max(geom.overlap, 0.0)
        elastic = self.normal.stored_energy(compression, geom.reduced_radius, c, h)
        dissipated = self.normal.dissipated_energy(geom.reduced_radius, c, h)
        spring = 0.0
        if ti.static(self.has_tangential):
            spring = self.tangential.stored_energy(
                c, self.normal.contact_radius(compression, geom.reduced_radius, c, h), h)
        adhesion = 0.0
        if ti.static(self.has_adhesion):
            adhesion = self.adhesion.energy(compression, self.adhesion.pulloff_force(geom.reduced_radius, c))
        return elastic, spring, adhesion, dissipated

    @ti.func
    def ended(self, geom, mat_a, mat_b, h):
        """Work dissipated by a contact that has just ended, whose history is about to reset."""
        return self.normal.dissipated_energy(geom.reduced_radius, self.pairs.get(mat_a, mat_b), h)
