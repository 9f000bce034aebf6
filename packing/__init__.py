"""Sphere beds for taichi-dem: simple cubic lattices and random beds at a target porosity.

Pure NumPy/SciPy (plus meshio and matplotlib for files and figures); imports
nothing from the simulator, which takes a ``Bed`` from here.
"""

from packing.bed import Bed
from packing.distributions import (
    LogNormal,
    Monodisperse,
    TableDistribution,
    distribution_from_description,
    distribution_from_name,
)
from packing.errors import PackingError
from packing.io import load_bed, save_bed
from packing.lattice import cubic_lattice
from packing.metrics import metrics
from packing.random_bed import random_bed, random_bed_count, reachable_porosity_range


def __getattr__(name):
    # matplotlib (0.8 s to import) only for a figure, not for every process that builds a bed
    if name == "plot_bed":
        from packing.plot import plot_bed
        return plot_bed
    raise AttributeError(f"module 'packing' has no attribute {name!r}")

__all__ = [
    "Bed",
    "LogNormal",
    "Monodisperse",
    "PackingError",
    "TableDistribution",
    "cubic_lattice",
    "distribution_from_description",
    "distribution_from_name",
    "load_bed",
    "metrics",
    "plot_bed",
    "random_bed",
    "random_bed_count",
    "reachable_porosity_range",
    "save_bed",
]
