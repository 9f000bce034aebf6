"""Per-material-pair contact coefficients, one struct per pair of materials.

The coefficients are those the enabled effects declare in the registry, mixed once on the host
(`physics.mixing`). Changing a value changes field data only, never the compiled kernels; a
coefficient no enabled effect reads is not allocated.
"""

import numpy as np
import taichi as ti

from .runtime import host_real


@ti.data_oriented
class PairTable:
    def __init__(self, tables, n_materials, real):
        self.names = tuple(tables)
        # A struct type needs a member: a scene with no contact law keeps a placeholder.
        members = {name: real for name in self.names} or {"unused": real}
        self.table = ti.Struct.field(members, shape=(n_materials, n_materials))
        self.host_real = host_real(real)
        self.load(tables)

    def load(self, tables):
        """The coefficients of `tables`, which name the same coefficients this table was made for."""
        for name, values in tables.items():
            getattr(self.table, name).from_numpy(np.ascontiguousarray(values, dtype=self.host_real))

    @ti.func
    def get(self, mat_a, mat_b):
        return self.table[mat_a, mat_b]
