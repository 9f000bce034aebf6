"""Verlet neighbour lists built from a uniform cell grid.

Each particle keeps its own row of partners j with |x_i - x_j| < r_i + r_j + skin (both sides
of a pair list each other, so forces are gathered per particle without atomics). The lists are
rebuilt when some particle has moved more than skin/2 since the last build, so no contact can
appear between two builds. Cells are at least 2 r_max + skin wide; a particle outside the grid is
clamped into the border cell, which keeps neighbouring particles in neighbouring cells.

With periodic sides (`engine/periodic.py`) the grid spans exactly one period in x and y, in at
least three cells each way, and wraps: the cells beyond the last are the first ones. The engine
wraps positions into the box just before each build, and separations take the minimum image.

Order is deterministic: particles are binned by a serial counting sort in id order and cells are
visited in a fixed order, so a row lists its partners in the same order on any thread count.
A row lists the partners with a higher id first (`owned_count[i]` of them: i owns those pairs),
then the lower ones. For pair-once evaluation, `mirror[i, k]` is where i stands in the row of its
k-th partner and `owned_start[i]` is where i's owned pairs begin in a list of all pairs in owner
order (a prefix sum of `owned_count`).

Walls are listed per particle too, at each build: wall w is in i's list when i lies within
r_i (1 + tol) + skin of its plane (tol: the contact model's touching tolerance, a fraction of R*,
which is R for a wall). A particle moves less than skin/2 between builds and walls do not move
while stepping, so an unlisted wall cannot touch it before the next build; a wall moved between
steps (the press plate of a bed's preparation) gets its lists made again (`Engine.move_wall`).
Most particles of a bed are far from every wall: listing walls made scene (a) step 1.08-1.09
times as fast (README).

Rows have a fixed capacity. A build that needs more records the length it needed; the engine
then stops before using the rows, and the run continues on an engine with longer rows (see
`Engine.grown`), so an overflow never loses a contact. The grid's geometry and the rows' first
length come from the host (engine/grid_layout.py).
"""

import numpy as np
import taichi as ti


@ti.data_oriented
class NeighbourList:
    def __init__(self, n, capacity, skin, cell_size, origin, dims, real, with_mirror=False, box=None,
                 walls=None, contact_tolerance=0.0, wall_history=None):
        self.n = n
        self.with_mirror = with_mirror
        self.box = box                                # engine.periodic.PeriodicBox, or None (walled)
        self.periodic = box is not None
        self.cell_width = (cell_size,) * 3            # m; with periodic sides the cells span the period exactly
        if self.periodic:
            self.cell_width = (box.period[0] / dims[0], box.period[1] / dims[1], cell_size)
        self.rebuild_distance_sq = (0.5 * skin) ** 2
        self.capacity = capacity
        self.skin = skin
        self.cell_size = cell_size
        self.origin = origin
        self.dims = dims
        self.n_cells = dims[0] * dims[1] * dims[2]
        self.particle_cell = ti.field(ti.i32, n)
        self.cell_count = ti.field(ti.i32, self.n_cells)
        self.cell_start = ti.field(ti.i32, self.n_cells + 1)
        self.cell_particles = ti.field(ti.i32, n)
        self.partner = ti.field(ti.i32, (n, capacity))
        self.partner_count = ti.field(ti.i32, n)
        self.owned_count = ti.field(ti.i32, n)        # the row's first entries: partners j > i
        if with_mirror:
            self.mirror = ti.field(ti.i32, (n, capacity))
            self.owned_start = ti.field(ti.i32, n + 1)
            self.max_pairs = max(1, n * capacity // 2)    # each pair fills two row entries
        self.position_at_build = ti.Vector.field(3, real, n)
        self.needs_rebuild = ti.field(ti.i32, ())
        self.needed_capacity = ti.field(ti.i32, ())    # largest row length asked for at any build
        self.builds = ti.field(ti.i32, ())
        self.walls = walls                            # engine.walls.WallSet, or None
        self.n_walls = walls.n if walls is not None else 0
        self.contact_tolerance = contact_tolerance
        # engine.contacts.ContactHistory, or None: a wall stays listed while i's history of it holds
        # anything, so that a sphere that leaves a wall and its reach in one step (a skin shorter
        # than a step's travel) is evaluated once more apart from it, which books the contact's
        # end and clears the history
        self.wall_history = wall_history
        self.keeps_held_walls = wall_history is not None
        if self.n_walls:
            self.wall_count = ti.field(ti.i32, n)
            self.near_wall = ti.field(ti.i32, (n, self.n_walls))   # the first wall_count[i]: i's walls, in order

    @ti.func
    def cell_coords(self, position):
        c = ti.Vector([0, 0, 0])
        for d in ti.static(range(3)):
            k = ti.cast(ti.floor((position[d] - self.origin[d]) / self.cell_width[d]), ti.i32)
            c[d] = ti.min(ti.max(k, 0), self.dims[d] - 1)
        return c

    @ti.func
    def cell_index(self, c):
        return (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]

    @ti.func
    def mark_if_moved(self, i, position):
        moved = position - self.position_at_build[i]
        if moved.dot(moved) > self.rebuild_distance_sq:
            self.needs_rebuild[None] = 1

    @ti.func
    def build(self, position, radius):
        for i in range(self.n):
            self.particle_cell[i] = self.cell_index(self.cell_coords(position[i]))
        # counting sort by cell, serial so that each cell lists its particles in id order
        for _ in range(1):
            for c in range(self.n_cells):
                self.cell_count[c] = 0
            for i in range(self.n):
                self.cell_count[self.particle_cell[i]] += 1
            self.cell_start[0] = 0
            for c in range(self.n_cells):
                self.cell_start[c + 1] = self.cell_start[c] + self.cell_count[c]
                self.cell_count[c] = 0
            for i in range(self.n):
                c = self.particle_cell[i]
                self.cell_particles[self.cell_start[c] + self.cell_count[c]] = i
                self.cell_count[c] += 1
        for i in range(self.n):
            x_i = position[i]
            r_i = radius[i]
            home = self.cell_coords(x_i)
            count = 0
            owned = 0
            for higher in range(2):          # partners with a higher id first, then the lower ones
                for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
                    c = home + ti.Vector([dx, dy, dz])
                    if ti.static(self.periodic):       # x and y wrap; three or more cells: no cell twice
                        c[0] = (c[0] + self.dims[0]) % self.dims[0]
                        c[1] = (c[1] + self.dims[1]) % self.dims[1]
                    if 0 <= c[0] < self.dims[0] and 0 <= c[1] < self.dims[1] and 0 <= c[2] < self.dims[2]:
                        cell = self.cell_index(c)
                        for s in range(self.cell_start[cell], self.cell_start[cell + 1]):
                            j = self.cell_particles[s]
                            d = position[j] - x_i
                            if ti.static(self.periodic):
                                d = self.box.minimum_image(d)
                            reach = r_i + radius[j] + self.skin
                            if (j > i) == (higher == 0) and j != i and d.dot(d) < reach * reach:
                                if count < self.capacity:
                                    self.partner[i, count] = j
                                count += 1
                if higher == 0:
                    owned = count
            self.owned_count[i] = ti.min(owned, self.capacity)
            self.partner_count[i] = ti.min(count, self.capacity)
            ti.atomic_max(self.needed_capacity[None], count)
            self.position_at_build[i] = x_i
            self._list_walls(i, x_i, r_i)
        if ti.static(self.with_mirror):
            self.index_pairs()
        self.needs_rebuild[None] = 0
        self.builds[None] += 1

    @ti.func
    def _list_walls(self, i, x_i, r_i):
        if ti.static(self.n_walls):
            count = 0
            for w in range(self.n_walls):
                overlap, _ = self.walls.overlap(w, x_i, r_i)
                listed = overlap > -(self.contact_tolerance * r_i + self.skin)
                if ti.static(self.keeps_held_walls):
                    listed = listed or self.wall_history.holds(i, self.wall_history.wall_slot(w))
                if listed:
                    self.near_wall[i, count] = w
                    count += 1
            self.wall_count[i] = count

    @ti.func
    def list_walls(self, radius):
        """The wall lists from the positions at the last build (after rows are loaded)."""
        for i in range(self.n):
            self._list_walls(i, self.position_at_build[i], radius[i])

    @ti.func
    def wall_slots(self, i):
        """How many walls i's contact loop visits."""
        count = 0
        if ti.static(self.n_walls):
            count = self.wall_count[i]
        return count

    @ti.func
    def wall(self, i, k):
        """i's k-th listed wall (k < wall_slots(i))."""
        w = 0
        if ti.static(self.n_walls):
            w = self.near_wall[i, k]
        return w

    @ti.func
    def index_pairs(self):
        """`mirror` and `owned_start` from the rows (at each build, and after rows are loaded)."""
        for i in range(self.n):
            for k in range(self.partner_count[i]):
                j = self.partner[i, k]
                for m in range(self.partner_count[j]):
                    if self.partner[j, m] == i:
                        self.mirror[i, k] = m
        for _ in range(1):
            self.owned_start[0] = 0
            for i in range(self.n):
                self.owned_start[i + 1] = self.owned_start[i] + self.owned_count[i]

    def brute_force_pairs(self, position, radius):
        """All pairs within reach, O(N^2) on the host: the reference for tests."""
        d = np.linalg.norm(position[:, None, :] - position[None, :, :], axis=-1)
        reach = radius[:, None] + radius[None, :] + self.skin
        i, j = np.nonzero((d < reach) & ~np.eye(len(radius), dtype=bool))
        return set(zip(i.tolist(), j.tolist()))

    @ti.func
    def owned_pair(self, i, k):
        """Index, in the list of all pairs, of i's k-th partner (k < owned_count[i])."""
        return self.owned_start[i] + k

    @ti.func
    def mirrored_pair(self, i, s):
        """Index of the pair of i with its s-th partner, a lower id that owns it."""
        return self.owned_start[self.partner[i, s]] + self.mirror[i, s]

    def pairs(self):
        partner = self.partner.to_numpy()
        count = self.partner_count.to_numpy()
        return {(i, int(partner[i, k])) for i in range(self.n) for k in range(count[i])}
