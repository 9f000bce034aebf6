"""The ``Bed``: spheres in a box container, as handed to the simulator.

A bed is ``positions`` (N, 3) and ``radii`` (N,) in metres, the container
``box_min``/``box_max`` (floor at ``box_min[2]``, side walls at the x and y
bounds unless ``periodic``), the ``seed`` and the ``params`` that made it.
The free top surface is the highest sphere top, max(z + r); builders set
``box_max[2]`` to it.  Arrays are copied to float64 and made read-only so a
bed cannot change after it is built.
"""

from dataclasses import dataclass, field

import numpy as np

from packing.errors import PackingError


def _read_only_float_array(name, value, shape):
    array = np.array(value, dtype=np.float64, copy=True)
    if array.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, array.shape)):
        expected = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise PackingError(f"{name} has shape {array.shape}; expected {expected}")
    if not np.all(np.isfinite(array)):
        raise PackingError(f"{name} contains NaN or infinite values; give finite numbers")
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Bed:
    """Spheres in a box container.

    positions: (N, 3) sphere centres [m]; radii: (N,) sphere radii [m];
    box_min, box_max: (3,) container corners [m]; periodic: lateral (x, y)
    periodicity; seed: the seed that made the bed (None if not random);
    params: JSON-serialisable parameters of the builder, with what was reached.
    """

    positions: np.ndarray
    radii: np.ndarray
    box_min: np.ndarray
    box_max: np.ndarray
    periodic: bool = False
    seed: int | None = None
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        positions = _read_only_float_array("positions", self.positions, (None, 3))
        radii = _read_only_float_array("radii", self.radii, (positions.shape[0],))
        box_min = _read_only_float_array("box_min", self.box_min, (3,))
        box_max = _read_only_float_array("box_max", self.box_max, (3,))
        if positions.shape[0] < 1:
            raise PackingError("positions is empty; a bed needs at least one sphere")
        if np.any(radii <= 0.0):
            raise PackingError(f"radii has a value {radii.min()!r} <= 0; radii must be > 0")
        if np.any(box_max <= box_min):
            raise PackingError(f"box_max = {box_max.tolist()} is not above box_min = {box_min.tolist()} in every axis")
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "radii", radii)
        object.__setattr__(self, "box_min", box_min)
        object.__setattr__(self, "box_max", box_max)
        object.__setattr__(self, "periodic", bool(self.periodic))
        object.__setattr__(self, "seed", None if self.seed is None else int(self.seed))
        object.__setattr__(self, "params", dict(self.params))

    @property
    def n(self):
        """Number of spheres."""
        return int(self.radii.shape[0])

    @property
    def diameters(self):
        """Sphere diameters [m]."""
        return 2.0 * self.radii

    @property
    def top(self):
        """Height of the free surface, the highest sphere top max(z + r) [m]."""
        return float(np.max(self.positions[:, 2] + self.radii))

    @property
    def footprint(self):
        """Lateral size (LX, LY) of the container [m]."""
        size = self.box_max - self.box_min
        return float(size[0]), float(size[1])
