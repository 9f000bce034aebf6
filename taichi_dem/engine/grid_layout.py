"""The cell grid's geometry and the neighbour-row length, on the host (NumPy; no Taichi).

A run works these out before Taichi starts, and `run --resume` checks a checkpoint's rows against
them, so neither needs the runtime (engine/neighbours.py builds the lists on them).
"""

import math

import numpy as np

from ..scene.periodic import MIN_PERIOD_CELLS, near_pairs

MAX_CELLS_PER_PARTICLE = 8   # coarsen the grid rather than allocate many empty cells
ROW_MARGIN = 1.25            # rows start this much longer than the longest row at the start,
ROW_SPARE = 2                # plus this many slots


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


def row_capacity(position, radius, skin, period=None):
    """The rows' first length: the longest row the first build makes (partners j with
    |x_i - x_j| < r_i + r_j + skin, by the minimum image with periodic sides), ROW_MARGIN longer
    plus ROW_SPARE, at most `capacity_bound`.

    The bound fits the densest packing of the smallest spheres around the largest: 31 slots for
    a monodisperse lattice whose rows hold 6, 70 for the 1,000-sphere bed of
    cases/random_bed_impact.toml, whose longest row at the start holds 12 (17 slots by this rule).
    The per-contact records and history take a row's length in memory whether it is used or not,
    and at 10,000 spheres with rotation, springs and plasticity those arrays no longer fit the
    caches: rows cut to their need stepped about 1.3x faster there (`bench_engine.py
    --rows`), and the 10,000-sphere bed prepared in 1,557 s instead of 2,118 (README, "Benchmarks").
    A row that outgrows its length grows (Engine.grown); the results are the same bit for bit."""
    bound = capacity_bound(radius, skin)
    n = len(radius)
    if n < 2:
        return bound
    position = np.asarray(position, dtype=float).reshape(-1, 3)
    radius = np.asarray(radius, dtype=float)
    i, j, delta = near_pairs(position, 2.0 * float(radius.max()) + skin, period)
    within = np.einsum("ij,ij->i", delta, delta) < (radius[i] + radius[j] + skin) ** 2
    rows = np.bincount(np.concatenate([i[within], j[within]]), minlength=n)
    longest = int(rows.max()) if len(rows) else 0
    return int(min(bound, math.ceil(ROW_MARGIN * longest) + ROW_SPARE))


def skin_and_capacity(simulation, position, radius, period=None, rows=None):
    """A run's neighbour skin (m: simulation.skin, default half the smallest radius) and its rows'
    first length: `rows` when already known (a checkpoint's, which may have grown), else
    simulation.neighbour_capacity, else row_capacity."""
    skin = simulation.skin if simulation.skin is not None else 0.5 * float(np.min(radius))
    capacity = rows or simulation.neighbour_capacity or row_capacity(position, radius, skin, period)
    return skin, capacity
