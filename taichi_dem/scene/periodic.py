"""Lateral periodic sides of a bed, on the host (NumPy; no Taichi).

A periodic bed repeats in x and y with its box as the period: L = box_max - box_min in x and y,
the floor (z = box_min[2]) stays, and there are no side walls. The engine's counterpart is
`engine/periodic.py`; this module states the same rules for the host's own geometry (initial
overlaps, the incident's aim, bed acceptance, ejection flights, frames):

- wrapping: a coordinate outside [box_min, box_max) moves by -k L, k = floor((x - box_min) / L);
  one inside is left exactly as it is. The engine wraps positions this way at every neighbour
  build, so between builds they lie at most half the skin outside the box; `wrap` gives the same
  numbers as the engine (the same operations in float64), so a bed saved wrapped is the bed the
  engine would hold after its next build.
- minimum image: a separation x_j - x_i is taken modulo L into [-L/2, L/2] in x and y.
- the smallest period: MIN_PERIOD_CELLS x (2 r_max + skin). The engine's cell grid wraps with
  cells at least 2 r_max + skin wide, and its 27-cell stencil must not meet the same cell twice
  (3 cells per period); then every partner within reach (< L/2) has one image only.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError

MIN_PERIOD_CELLS = 3


def minimum_period(radius_max, skin):
    """Smallest period [m] the engine accepts for spheres up to `radius_max` and a Verlet skin."""
    return MIN_PERIOD_CELLS * (2.0 * radius_max + skin)


@dataclass(frozen=True)
class LateralPeriod:
    """x and y periodicity: `origin` = box_min[:2], `period` = (LX, LY), both in m."""
    origin: tuple
    period: tuple

    @classmethod
    def of_bed(cls, bed_info):
        """The period of an assembly's bed (its `bed_info`), or None when the bed has side walls."""
        if not bed_info or not bed_info.get("periodic"):
            return None
        lo, hi = bed_info["box_min"], bed_info["box_max"]
        return cls(origin=(float(lo[0]), float(lo[1])), period=(float(hi[0] - lo[0]), float(hi[1] - lo[1])))

    def check_wide_enough(self, radius_max, skin, key, value):
        """Refuse a period too small for the minimum image (SceneError naming `key` = `value`)."""
        needed = minimum_period(radius_max, skin)
        if min(self.period) < needed:
            raise SceneError(
                f"{key} = {value} gives a periodic box of {self.period[0]:.4g} x {self.period[1]:.4g} m, narrower "
                f"than the {needed:.4g} m periodic sides need ({MIN_PERIOD_CELLS} x (largest diameter "
                f"{2.0 * radius_max:.4g} m + skin {skin:.4g} m)); make the bed at least {needed:.4g} m wide each way")

    def wrap(self, positions):
        """(positions wrapped into the box in x and y, periods shifted per sphere (n, 2) int), as the engine does."""
        wrapped = np.array(positions, dtype=np.float64).reshape(-1, 3)
        shifts = np.zeros((len(wrapped), 2), dtype=np.int64)
        for a in range(2):
            x, lo, length = wrapped[:, a], self.origin[a], self.period[a]
            outside = (x < lo) | (x >= lo + length)
            k = np.floor((x[outside] - lo) / length)
            x[outside] = x[outside] - k * length
            shifts[outside, a] = k.astype(np.int64)
        return wrapped, shifts

    def minimum_image(self, delta):
        """Separations (..., 3) taken into [-L/2, L/2] in x and y (a copy)."""
        delta = np.array(delta, dtype=np.float64)
        period = np.asarray(self.period)
        delta[..., :2] -= period * np.round(delta[..., :2] / period)
        return delta

    def unwrapped(self, positions, images):
        """Positions continued across the boundary: x + images L (images: periods crossed, (n, 2))."""
        out = np.array(positions, dtype=np.float64)
        out[:, :2] += np.asarray(images, dtype=np.float64) * np.asarray(self.period)
        return out

    def images(self, positions, low, high):
        """(points, index): every lateral image x + (a LX, b LY, 0) of the wrapped positions whose x and
        y lie within [low, high] (m, two values each); index[k] is the sphere points[k] is an image of."""
        wrapped, _ = self.wrap(positions)
        low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        points, index = [], []
        ranges = [range(math.floor((low[a] - self.origin[a]) / self.period[a]) - 1,
                        math.ceil((high[a] - self.origin[a]) / self.period[a]) + 1) for a in range(2)]
        for a in ranges[0]:
            for b in ranges[1]:
                shifted = wrapped + np.array([a * self.period[0], b * self.period[1], 0.0])
                keep = np.all((shifted[:, :2] >= low) & (shifted[:, :2] <= high), axis=1)
                points.append(shifted[keep])
                index.append(np.nonzero(keep)[0])
        return np.concatenate(points).reshape(-1, 3), np.concatenate(index).astype(np.int64)

    def box(self):
        """(box_min, box_max) in x and y."""
        return np.asarray(self.origin), np.asarray(self.origin) + np.asarray(self.period)


def near_pairs(positions, cutoff, period=None):
    """(i, j, x_j - x_i) of every pair with centre distance <= cutoff [m], i < j: the minimum image
    with periodic sides (packing's pair search, its periodic tree), else plain distances."""
    from packing.neighbours import PairFinder

    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    empty = np.zeros(0, dtype=np.intp)
    if len(positions) < 2:
        return empty, empty, np.zeros((0, 3))
    if period is None:
        finder = PairFinder(positions.min(axis=0), positions.max(axis=0), False)
    else:
        lo, hi = period.box()
        z = positions[:, 2]
        finder = PairFinder([lo[0], lo[1], float(z.min())], [hi[0], hi[1], float(z.max())], True)
    i, j = finder.candidate_pairs(positions, cutoff)
    return i, j, finder.separation(positions, i, j)
