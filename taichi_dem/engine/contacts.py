"""Per-contact history: one struct of the enabled effects' history fields per contact slot.

The fields are declared by the effects (registry `HistoryField` rows: name, unit, meaning, reset
rule); this store knows none of them by name. Slots line up with the neighbour rows: entry
[i, k] belongs to i's k-th partner, entry [i, capacity + w] to wall w. Both rows of a pair hold
the same value (vectors negated) wherever the host or a rebuild reads them: where both sides
evaluate a pair each computes the identical update; where the owner evaluates it once and the
partner reads its record, only the owner's row is written while stepping, and the partner's is
filled from it (`fill_from_owners`) before a rebuild and before the engine returns to the host.
Writing both rows at every step cost a scattered store per pair: 0.8x the speed at 97,336
spheres with the spring and rotation. Every field resets to zero when its contact ends.

On a neighbour rebuild the history is carried over generically: each new (i, j) entry finds j in
i's previous row and copies its struct; a pair new to the row starts from zero.
"""

import taichi as ti


@ti.data_oriented
class ContactHistory:
    def __init__(self, fields, n, capacity, n_walls, real):
        self.fields = fields                                   # registry HistoryField rows
        self.n = n
        self.capacity = capacity
        self.type = ti.types.struct(**{f.name: ti.types.vector(3, real) if f.vector else real for f in fields})
        self._signs = tuple((f.name, -1.0 if f.vector else 1.0) for f in fields)
        self.value = self.type.field(shape=(n, capacity + n_walls))
        self.previous = self.type.field(shape=(n, capacity))
        self.previous_partner = ti.field(ti.i32, (n, capacity))
        self.previous_count = ti.field(ti.i32, n)

    @ti.func
    def empty(self):
        return self.type()        # every field zero

    @ti.func
    def mirrored(self, h):
        """The same history seen from the partner: vectors negated."""
        return self.type(**{name: sign * h[name] for name, sign in ti.static(self._signs)})

    @ti.func
    def fill_from_owners(self, neighbours):
        """Each row's lower partners (slots from owned_count[i] on) from their owners' rows, mirrored.
        With symmetric rows and owned counts that match them (as a build leaves them), it reads
        owned slots only and writes the others: as a parallel loop it has no race."""
        for i in range(self.n):
            for k in range(neighbours.owned_count[i], neighbours.partner_count[i]):
                self.value[i, k] = self.mirrored(self.value[neighbours.partner[i, k], neighbours.mirror[i, k]])

    @ti.func
    def wall_slot(self, w):
        return self.capacity + w

    @ti.func
    def holds(self, i, col):
        """Whether slot col of i's row keeps a history (a contact whose end has not been seen)."""
        h = self.value[i, col]
        held = False
        for f in ti.static(self.fields):
            if ti.static(f.vector):
                held = held or h[f.name].norm_sqr() != 0.0
            else:
                held = held or h[f.name] != 0.0
        return held

    @ti.func
    def save(self, neighbours):
        for i in range(self.n):
            self.previous_count[i] = neighbours.partner_count[i]
            for k in range(neighbours.partner_count[i]):
                self.previous_partner[i, k] = neighbours.partner[i, k]
                self.previous[i, k] = self.value[i, k]

    @ti.func
    def carry_over(self, neighbours, capacity):
        """Each new (i, j) entry from j's place in i's previous row; nothing when the build needed
        rows longer than `capacity` (the cut rows are never used)."""
        for i in range(self.n):
            if neighbours.needed_capacity[None] > capacity:
                continue
            for k in range(neighbours.partner_count[i]):
                j = neighbours.partner[i, k]
                value = self.type()
                for m in range(self.previous_count[i]):
                    if self.previous_partner[i, m] == j:
                        value = self.previous[i, m]
                self.value[i, k] = value

    def checkpoint_fields(self):
        """name -> field for a checkpoint: each history field by its registry name."""
        return {f"history.{f.name}": getattr(self.value, f.name) for f in self.fields}
