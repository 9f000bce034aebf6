"""Samples of the tracked particles, buffered on the device between host reads.

One sample per tracked particle every `every` steps; the columns are defined once here (the
angular velocity only with rotation). With periodic sides the position is the path continued
across the boundary (x + image L, engine/periodic.py), so a track never jumps by a period.
"""

import numpy as np
import taichi as ti

COLUMNS = ("step", "x", "y", "z", "vx", "vy", "vz", "n_contacts", "max_overlap")
SPIN_COLUMNS = ("wx", "wy", "wz")


@ti.data_oriented
class TrackBuffer:
    def __init__(self, state, n_tracked, every, buffer, real, has_rotation=False, box=None):
        self.state = state
        self.box = box
        self.periodic = box is not None
        self.has_rotation = has_rotation
        self.columns = COLUMNS + (SPIN_COLUMNS if has_rotation else ())
        self.n_tracked = n_tracked
        self.every = every
        self.buffer = buffer
        self.real = real
        self.ids = ti.field(ti.i32, max(n_tracked, 1))
        self.samples = ti.Vector.field(len(self.columns), real, (buffer, max(n_tracked, 1)))
        self.count = ti.field(ti.i32, ())
        self.host_copy = np.zeros((buffer, n_tracked, len(self.columns)))   # `take` copies into it

    @ti.func
    def due(self, step):
        """True after the steps that are sampled."""
        due = False
        if ti.static(self.n_tracked > 0):
            due = step % self.every == 0
        return due

    def due_on_host(self, step):
        return self.n_tracked > 0 and step % self.every == 0

    @ti.func
    def sample(self, step):
        if ti.static(self.n_tracked > 0):
            if self.due(step) and self.count[None] < self.buffer:
                row = self.count[None]
                for t in range(self.n_tracked):
                    i = self.ids[t]
                    x = self.state.position[i]
                    if ti.static(self.periodic):
                        x = self.box.unwrapped(i, x)
                    v = self.state.velocity[i]
                    if ti.static(self.has_rotation):
                        w = self.state.angular_velocity[i]
                        self.samples[row, t] = ti.Vector([
                            ti.cast(step, self.real), x[0], x[1], x[2], v[0], v[1], v[2],
                            ti.cast(self.state.n_contacts[i], self.real), self.state.max_overlap[i], w[0], w[1], w[2]])
                    else:
                        self.samples[row, t] = ti.Vector([
                            ti.cast(step, self.real), x[0], x[1], x[2], v[0], v[1], v[2],
                            ti.cast(self.state.n_contacts[i], self.real), self.state.max_overlap[i]])
                self.count[None] = row + 1

    @ti.kernel
    def _copy_out(self, out: ti.types.ndarray(), consume: ti.i32) -> ti.i32:
        """The samples recorded since the buffer was last emptied, into `out` (float64), and their
        count; with `consume` the buffer is emptied. One launch: reading the count, copying the
        buffer and resetting the count from Python took three, about 1 ms a chunk."""
        count = self.count[None]
        for k, t in ti.ndrange(count, self.n_tracked):
            for c in ti.static(range(len(self.columns))):
                out[k, t, c] = ti.cast(self.samples[k, t][c], ti.f64)
        if consume != 0:
            self.count[None] = 0
        return count

    def warm_up(self):
        """Compile the copy that `take` makes (Taichi compiles on first call, some 40 ms), so that
        it falls outside a timed loop; the samples stay in the buffer."""
        if self.n_tracked > 0:
            self._copy_out(self.host_copy, 0)

    def take(self):
        """Samples recorded since the last call, as (n_samples, n_tracked, len(self.columns)) float64."""
        if self.n_tracked == 0:
            return self.host_copy[:0].copy()
        count = self._copy_out(self.host_copy, 1)
        return self.host_copy[:count].copy()
