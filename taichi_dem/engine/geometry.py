"""Contact geometry: what every contact law needs to know about one contact, pair or wall.

    overlap                  delta = R1 + R2 - |x2 - x1| (m; > 0 in contact; wall: R - distance)
    normal                   unit vector from the body the force acts on towards the other body
    reduced_radius           R* = R1 R2 / (R1 + R2) (m; wall: R of the sphere, paper eq. 6)
    relative_velocity        v1 - v2 at the contact points (m/s; a wall is at rest); with rotation
                             + (a1 omega1 + a2 omega2) x n
    inverse_mass_sum         1/m1 + 1/m2 (1/kg; wall: 1/m1), 0 when both bodies are fixed
    inverse_mass_tangential  the same for sliding: + a1^2/I1 + a2^2/I2 with rotation (1/kg)
    arm, arm_other           distances from the two centres to the contact point (m; wall: 0)
    relative_spin            omega1 - omega2 (rad/s; 0 without rotation)
    inverse_inertia_sum      1/I1 + 1/I2 (1/(kg m^2); 0 without rotation)

Seen from the other body of a pair, the scalars are the same and the vectors exactly negated, so
the two sides' forces cancel bit for bit. With periodic sides the separation x_j - x_i is the
minimum image (engine/periodic.py), which keeps that exact negation. The struct is built with the
run's precision (a type made at import would freeze Taichi's default before `ti.init`, f32).
"""

import taichi as ti

from ..physics.effects.rotation import SolidSphere

@ti.data_oriented
class Geometry:
    def __init__(self, state, walls, real, has_rotation, box=None):
        self.state = state
        self.walls = walls
        self.box = box                      # engine.periodic.PeriodicBox, or None (walled)
        self.periodic = box is not None
        self.has_rotation = has_rotation
        vec3 = ti.types.vector(3, real)
        self.type = ti.types.struct(overlap=real, normal=vec3, reduced_radius=real, relative_velocity=vec3,
                                    inverse_mass_sum=real, inverse_mass_tangential=real, arm=real, arm_other=real,
                                    relative_spin=vec3, inverse_inertia_sum=real)
        self.body_type = ti.types.struct(position=vec3, velocity=vec3, radius=real, inverse_mass=real,
                                         angular_velocity=vec3, inverse_inertia=real)

    @ti.func
    def body(self, i):
        """What each of i's contacts reads of i, read once before the loop over its contacts and
        handed to each as one value."""
        state = self.state
        b = self.body_type(position=state.position[i], velocity=state.velocity[i], radius=state.radius[i],
                           inverse_mass=state.inverse_mass[i], angular_velocity=ti.math.vec3(0.0),
                           inverse_inertia=0.0)
        if ti.static(self.has_rotation):
            b.angular_velocity = state.angular_velocity[i]
            b.inverse_inertia = state.inverse_inertia[i]
        return b

    @ti.func
    def empty(self):
        return self.type(overlap=0.0, normal=ti.math.vec3(0.0), reduced_radius=1.0, relative_velocity=ti.math.vec3(0.0),
                         inverse_mass_sum=0.0, inverse_mass_tangential=0.0, arm=0.0, arm_other=0.0,
                         relative_spin=ti.math.vec3(0.0), inverse_inertia_sum=0.0)

    @ti.func
    def pair(self, i, j, body_i):
        state = self.state
        r_i = body_i.radius
        d = state.position[j] - body_i.position
        if ti.static(self.periodic):
            d = self.box.minimum_image(d)
        distance_sq = d.dot(d)
        r_j = state.radius[j]
        normal = ti.math.vec3(0.0, 0.0, 1.0)
        distance = 0.0
        if distance_sq > 0.0:
            # 1/|d| = |d| / |d|^2: the square root and the division run side by side, not one
            # after the other, which takes the divider's latency off each pair's longest chain
            # (1.03x on the 1,001-sphere benchmark scene, 1 thread, 2-core AMD EPYC, 2026-12-22)
            distance = ti.sqrt(distance_sq)
            normal = d * (distance * (1.0 / distance_sq))
        elif i > j:                               # coincident centres: any axis, antisymmetric
            normal = -normal
        overlap = r_i + r_j - distance
        inverse_mass_sum = body_i.inverse_mass + state.inverse_mass[j]
        geom = self.empty()
        geom.overlap = overlap
        geom.normal = normal
        geom.reduced_radius = r_i * r_j / (r_i + r_j)
        geom.relative_velocity = body_i.velocity - state.velocity[j]
        geom.inverse_mass_sum = inverse_mass_sum
        geom.inverse_mass_tangential = inverse_mass_sum
        if ti.static(self.has_rotation):
            arm_i = SolidSphere.pair_arm(r_i, overlap)
            arm_j = SolidSphere.pair_arm(r_j, overlap)
            w_i = body_i.angular_velocity
            w_j = state.angular_velocity[j]
            inertia_i = body_i.inverse_inertia
            inertia_j = state.inverse_inertia[j]
            # each sum is written so that it is the same, term for term, from either side
            geom.relative_velocity += (arm_i * w_i + arm_j * w_j).cross(normal)
            geom.inverse_mass_tangential += arm_i * arm_i * inertia_i + arm_j * arm_j * inertia_j
            geom.arm = arm_i
            geom.arm_other = arm_j
            geom.relative_spin = w_i - w_j
            geom.inverse_inertia_sum = inertia_i + inertia_j
        return geom

    @ti.func
    def wall(self, w, body_i):
        overlap, normal = self.walls.overlap(w, body_i.position, body_i.radius)
        geom = self.empty()
        geom.overlap = overlap
        geom.normal = normal
        geom.reduced_radius = body_i.radius
        geom.relative_velocity = body_i.velocity
        geom.inverse_mass_sum = body_i.inverse_mass
        geom.inverse_mass_tangential = body_i.inverse_mass
        if ti.static(self.has_rotation):
            arm = SolidSphere.wall_arm(body_i.radius, overlap)
            geom.relative_velocity += (arm * body_i.angular_velocity).cross(normal)
            geom.inverse_mass_tangential += arm * arm * body_i.inverse_inertia
            geom.arm = arm
            geom.relative_spin = body_i.angular_velocity
            geom.inverse_inertia_sum = body_i.inverse_inertia
        return geom
