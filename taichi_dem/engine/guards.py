"""Stability guards: cheap in-kernel trips, decoded on the host.

A trip records the first (step, particle, quantity) by an integer atomic_min on one key, so the
report is the same on any thread count. Once tripped, a serial chunk stops stepping at once.
"""

import taichi as ti

NO_TRIP = 2 ** 62


@ti.data_oriented
class Guard:
    def __init__(self, n):
        self.n = n
        self.key = ti.field(ti.i64, ())
        self.key[None] = NO_TRIP

    @ti.func
    def trip(self, step, particle, code):
        ti.atomic_min(self.key[None], (ti.cast(step, ti.i64) * self.n + particle) * 8 + code)

    @ti.func
    def tripped(self):
        return self.key[None] != ti.i64(NO_TRIP)

    @ti.func
    def tripped_before(self, step):
        """True if a trip was recorded at a step before `step` (later trips do not change the
        answer: the key grows with the step)."""
        return self.key[None] < ti.cast(step, ti.i64) * self.n * 8

    def decode(self):
        """(step, particle, code) of the first trip, or None."""
        key = int(self.key[None])
        if key == NO_TRIP:
            return None
        code = key % 8
        rest = key // 8
        return rest // self.n, rest % self.n, code
