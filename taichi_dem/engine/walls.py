"""Sphere-plane walls: a point, a unit normal pointing to the particles' side, a material.

A wall contact uses the particle-particle law with the wall's geometry (R* = R of the sphere,
m* = m of the sphere, E* from both materials): see `contact_model.ContactModel`.
"""

import numpy as np
import taichi as ti

from .runtime import host_real


@ti.data_oriented
class WallSet:
    def __init__(self, walls, material_index, real):
        self.n = len(walls)
        size = max(self.n, 1)            # Taichi fields cannot be empty; loops run over self.n only
        self.point = ti.Vector.field(3, real, size)
        self.normal = ti.Vector.field(3, real, size)
        self.material = ti.field(ti.i32, size)
        self.host_real = host_real(real)
        self.load(walls, material_index)

    def load(self, walls, material_index):
        """Geometry and materials of `walls`, as many as this set was made for."""
        if self.n:
            self.point.from_numpy(np.array([w.point for w in walls], dtype=self.host_real))
            self.normal.from_numpy(np.array([w.normal for w in walls], dtype=self.host_real))
            self.material.from_numpy(np.array(material_index, dtype=np.int32))

    @ti.func
    def overlap(self, w, position, radius):
        """Overlap of a sphere with wall w (> 0 in contact) and the unit normal from sphere to wall."""
        normal = -self.normal[w]
        distance = (position - self.point[w]).dot(self.normal[w])
        return radius - distance, normal
