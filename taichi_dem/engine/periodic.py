"""Lateral periodic boundaries in the engine: wrapping at neighbour builds and the minimum image.

A periodic bed repeats in x and y with period L = (LX, LY) from `origin` (its box_min); the rules
are those of `scene/periodic.py`, which the host uses for its own geometry:

- positions are wrapped into [origin, origin + L) at every neighbour build, a deterministic moment
  (the same steps on any thread count), never inside a step: between builds a sphere moves less than
  half the skin, so the step itself needs nothing but the minimum image of each pair separation;
- `image[i]` counts the periods sphere i was moved by since t = 0 (a wrap that moves it by -L adds
  +1), so x + image L is its path continued across the boundary (tracks, gravity potential). It is
  persistent state: checkpoints carry it;
- the minimum image of a separation d = x_j - x_i subtracts L where |d| > L/2. Compares, not
  round(): both sides of a pair get exactly opposite separations (so the pair forces cancel bit
  for bit), and positions within half a skin of the box keep |d| < 3L/2, where one shift is enough.

Everything here is compiled in only for periodic beds (`ti.static` on the engine configuration).
"""

import taichi as ti


@ti.data_oriented
class PeriodicBox:
    def __init__(self, n, origin, period):
        self.n = n
        self.origin = tuple(float(v) for v in origin)          # m, box_min in x and y
        self.period = tuple(float(v) for v in period)          # m, LX and LY
        self.upper = tuple(o + p for o, p in zip(self.origin, self.period))   # as scene/periodic.py computes it
        self.half = tuple(0.5 * p for p in self.period)
        self.image = ti.Vector.field(2, ti.i32, n)            # periods crossed since t = 0; reset by begin_run

    @ti.func
    def wrap(self, position):
        """Move every sphere outside the box by whole periods into it, counting them in `image`."""
        for i in range(self.n):
            x = position[i]
            for a in ti.static(range(2)):
                if x[a] < self.origin[a] or x[a] >= self.upper[a]:
                    k = ti.floor((x[a] - self.origin[a]) / self.period[a])
                    x[a] = x[a] - k * self.period[a]
                    self.image[i][a] += ti.cast(k, ti.i32)
            position[i] = x

    @ti.func
    def minimum_image(self, d):
        for a in ti.static(range(2)):
            if d[a] > self.half[a]:
                d[a] -= self.period[a]
            elif d[a] < -self.half[a]:
                d[a] += self.period[a]
        return d

    @ti.func
    def unwrapped(self, i, x):
        """Sphere i's position continued across the boundary (m)."""
        image = self.image[i]
        return x + ti.Vector([image[0] * self.period[0], image[1] * self.period[1], 0.0])

    @ti.func
    def reset_images(self):
        for i in range(self.n):
            self.image[i] = ti.Vector([0, 0])
