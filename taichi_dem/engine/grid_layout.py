"""The cell grid's geometry and the neighbour-row length, on the host (NumPy; no Taichi).

A run works these out before Taichi starts, and `run --resume` checks a checkpoint's rows against
them, so neither needs the runtime (engine/neighbours.py builds the lists on them).
"""

import math

import numpy as np

from ..scene.periodic import MIN_PERIOD_CELLS

MAX_CELLS_PER_PARTICLE = 8   # coarsen the grid rather than allocate many empty cells


def grid_geometry(position, radius, skin, walls=(), period=None):
    """Cell size, origin and dimensions covering the particles (and a margin) on the host.

    `period` (scene.periodic.LateralPeriod): x and y cover exactly one period, origin at the box,
    floor(L / cell size) cells each way but at least MIN_PERIOD_CELLS (the scene refuses a period
    too small for that many cells of 2 r_max + skin)."""
    cell_size = 2.0 * float(np.max(radius)) + skin
    lo = position.min(axis=0) - cell_size
    hi = position.max(axis=0) + cell_size

    def dims_for(size):
        dims = np.maximum(np.ceil((hi - lo) / size).astype(int), 1)
        if period is not None:
            dims[:2] = np.maximum(np.floor(np.asarray(period.period) / size).astype(int), MIN_PERIOD_CELLS)
        return dims

    dims = dims_for(cell_size)
    limit = MAX_CELLS_PER_PARTICLE * len(radius) + 64
    while int(np.prod(dims)) > limit and (period is None or dims[2] > 1 or max(dims[:2]) > MIN_PERIOD_CELLS):
        cell_size *= 1.25
        dims = dims_for(cell_size)
    if period is not None:
        lo[:2] = period.origin
    return cell_size, tuple(float(v) for v in lo), tuple(int(d) for d in dims)


def capacity_bound(radius, skin):
    """Partners a row can need: spheres of the smallest size packed (at most 74 %) in the shell
    within reach of the largest one. Generous for monodisperse beds, exact in scaling for 10:1."""
    r_min, r_max = float(np.min(radius)), float(np.max(radius))
    reach = r_max + 2.0 * r_min + skin
    bound = 0.74 * (reach ** 3 - r_max ** 3) / r_min ** 3
    return int(min(len(radius) - 1, max(8, math.ceil(bound)))) if len(radius) > 1 else 1
