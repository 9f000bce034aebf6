import json
import math

import numpy as np
import pytest

from packing import Bed, cubic_lattice, metrics
from packing.metrics import contact_pairs, porosity_profile

RADIUS = 10e-6


def two_spheres(separation, periodic, width=100e-6):
    """Two spheres on the floor, the second ``separation`` [m] right of the first (wrapped if periodic)."""
    x = np.array([-0.5 * width + RADIUS, -0.5 * width + RADIUS + separation])
    if periodic:
        x = (x + 0.5 * width) % width - 0.5 * width
    positions = np.column_stack([x, np.zeros(2), np.full(2, RADIUS)])
    return Bed(positions, np.full(2, RADIUS), [-0.5 * width, -0.5 * width, 0.0], [0.5 * width, 0.5 * width, 2 * RADIUS], periodic)


def test_contact_across_the_periodic_boundary_counts():
    # One sphere at each side wall: through the periodic boundary they touch.
    bed = two_spheres(100e-6 - 2 * RADIUS, periodic=True)
    assert metrics(bed)["n_contacts"] == 1
    walled = two_spheres(100e-6 - 2 * RADIUS, periodic=False)
    assert metrics(walled)["n_contacts"] == 0


def test_overlap_ratio_uses_the_smaller_diameter():
    positions = np.array([[0.0, 0.0, 20e-6], [25e-6, 0.0, 20e-6]])
    bed = Bed(positions, [20e-6, 6e-6], [-1e-4, -1e-4, 0.0], [1e-4, 1e-4, 4e-5])
    i, j, overlap = contact_pairs(bed)
    assert overlap[0] == pytest.approx(1e-6)
    assert metrics(bed)["max_overlap_ratio"] == pytest.approx(1e-6 / 12e-6)


def test_profile_integrates_to_the_global_porosity():
    lattice = cubic_lattice(4, 4, 6, 50e-6)
    z, porosity = porosity_profile(lattice, bin_width=lattice.top / 60)
    assert z.size == 60
    assert np.mean(porosity) == pytest.approx(metrics(lattice)["global_porosity"], rel=1e-12)
    assert metrics(lattice)["global_porosity"] == pytest.approx(1 - math.pi / 6, rel=1e-12)


def test_metrics_are_json_serialisable_with_the_documented_keys():
    result = metrics(cubic_lattice(5, 5, 5, 50e-6))
    json.dumps(result)
    for key in (
        "n",
        "bulk_porosity",
        "bulk_region",
        "global_porosity",
        "porosity_profile",
        "mean_coordination",
        "n_contacts",
        "size_stats",
        "max_overlap_ratio",
        "top",
    ):
        assert key in result
    assert result["size_stats"]["mean"] == pytest.approx(50e-6)


def test_bed_too_small_for_a_bulk_region_reports_none():
    assert metrics(cubic_lattice(3, 3, 3, 50e-6))["bulk_porosity"] is None
