"""Particle state as Taichi fields, SI units: a structure of arrays, except what a contact reads of
its partner, which is interleaved particle by particle.

Fixed particles have `inverse_mass` = 0: they exert forces but are never moved. Diagnostics
are kept per particle so that every reduction is done on the host in a fixed order (float
atomics would make 2-thread runs irreproducible).
"""

import numpy as np
import taichi as ti

from .runtime import host_real

ENERGY_PARTS = ("kinetic", "rotational", "elastic", "tangential_elastic", "adhesion", "gravity", "active_dissipated")


@ti.data_oriented
class ParticleState:
    def __init__(self, n, real, has_friction=False, has_rotation=False):
        self.n = n
        self.real = real
        self.has_rotation = has_rotation
        # What a contact reads of its partner is placed together, particle by particle (one or two
        # cache lines per partner instead of one per field); the fields are used as any other.
        self.position = ti.Vector.field(3, real)               # m
        self.velocity = ti.Vector.field(3, real)               # m/s
        self.radius = ti.field(real)                           # m
        self.inverse_mass = ti.field(real)                     # 1/kg, 0 for fixed particles
        self.material = ti.field(ti.i32)                       # index into the material-pair table
        self.n_contacts = ti.field(ti.i32)                     # contacts at the last force evaluation
        partner_view = [self.position, self.velocity, self.radius, self.inverse_mass, self.material, self.n_contacts]
        if has_rotation:
            self.angular_velocity = ti.Vector.field(3, real)   # rad/s
            self.inverse_inertia = ti.field(real)              # 1/(kg m^2), 0 for fixed particles
            partner_view += [self.angular_velocity, self.inverse_inertia]
        ti.root.dense(ti.i, n).place(*partner_view)
        self.force = ti.Vector.field(3, real, n)               # N, sum of all forces at the last evaluation
        self.position_initial = ti.Vector.field(3, real, n)    # m, at t = 0 (gravity potential reference)
        self.mass = ti.field(real, n)                          # kg
        # diagnostics
        self.contacts_counted = ti.field(ti.i32, n)            # scratch: this evaluation's count
        self.max_overlap = ti.field(real, n)                   # m, largest overlap over its contacts so far
        self.max_overlap_ratio = ti.field(real, n)             # largest overlap / R* so far
        self.first_contact_step = ti.field(ti.i32, n)          # step of the first contact, -1 if none yet
        self.last_contact_end_step = ti.field(ti.i32, n)       # step its last contact ended, -1 if none yet
        self.dissipated_plastic = ti.field(real, n)            # J, ended contacts (half of each pair)
        self.dissipated_friction = ti.field(real, n)           # J, work friction took from this particle
        if has_friction:
            self.friction_force = ti.Vector.field(3, real, n)  # N, tangential part of `force`
        if has_rotation:
            self.torque = ti.Vector.field(3, real, n)            # N m, at the last evaluation
        # J: kinetic, rotational, elastic (normal), elastic (tangential), adhesion, gravity,
        # dissipated in contacts still active
        self.energy = ti.Vector.field(len(ENERGY_PARTS), real, n)

    def load(self, position, velocity, radius, mass, fixed, material, angular_velocity=None):
        """The particles' start, in one kernel: Taichi compiles a copy kernel for each field that
        takes `from_numpy`, about 0.07 s each, which for the nine fields here took longer than this."""
        real = host_real(self.real)
        inverse = np.where(fixed, 0.0, 1.0 / np.asarray(mass, dtype=float))
        inverse_inertia = 2.5 * inverse / np.asarray(radius, dtype=float) ** 2      # I = 2/5 m r^2
        spin = np.zeros((self.n, 3)) if angular_velocity is None else angular_velocity
        as_real = [np.ascontiguousarray(a, dtype=real)
                   for a in (position, velocity, radius, mass, inverse, inverse_inertia, spin)]
        self._load(*as_real, np.ascontiguousarray(material, dtype=np.int32), angular_velocity is not None)

    @ti.kernel
    def _load(self, position: ti.types.ndarray(), velocity: ti.types.ndarray(), radius: ti.types.ndarray(),
              mass: ti.types.ndarray(), inverse_mass: ti.types.ndarray(), inverse_inertia: ti.types.ndarray(),
              angular_velocity: ti.types.ndarray(), material: ti.types.ndarray(), with_spin: ti.i32):
        for i in range(self.n):
            x = ti.Vector([position[i, 0], position[i, 1], position[i, 2]])
            self.position[i] = x
            self.position_initial[i] = x
            self.velocity[i] = ti.Vector([velocity[i, 0], velocity[i, 1], velocity[i, 2]])
            self.radius[i] = radius[i]
            self.mass[i] = mass[i]
            self.inverse_mass[i] = inverse_mass[i]
            self.material[i] = material[i]
            self.first_contact_step[i] = -1
            self.last_contact_end_step[i] = -1
            if ti.static(self.has_rotation):
                self.inverse_inertia[i] = inverse_inertia[i]
                if with_spin:
                    self.angular_velocity[i] = ti.Vector([angular_velocity[i, 0], angular_velocity[i, 1],
                                                          angular_velocity[i, 2]])

    # fields a checkpoint must carry (friction_force only with a tangential law, rotation's with rotation)
    @property
    def snapshot_fields(self):
        names = ("position", "velocity", "force", "position_initial", "radius", "mass", "inverse_mass", "material",
                 "n_contacts", "max_overlap", "max_overlap_ratio", "first_contact_step", "last_contact_end_step",
                 "dissipated_plastic", "dissipated_friction", "friction_force", "angular_velocity", "torque",
                 "inverse_inertia")
        return tuple(name for name in names if hasattr(self, name))
