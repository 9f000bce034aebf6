import itertools
import math

import numpy as np
import pytest
from packing_estimators import bulk_bounds, monte_carlo_solid_fraction

from packing import PackingError, cubic_lattice, metrics
from packing.metrics import contact_pairs

DIAMETER = 54e-6
SC_POROSITY = 1.0 - math.pi / 6.0


@pytest.fixture(scope="module")
def paper_lattice():
    return cubic_lattice(10, 10, 10, DIAMETER)


def lattice_neighbour_pairs(nx, ny, nz):
    """Index pairs of face neighbours, with the lattice's ordering (i fastest, then j, then k)."""
    index = np.arange(nx * ny * nz).reshape(nz, ny, nx)
    pairs = set()
    for shifted, base in (
        (index[:, :, 1:], index[:, :, :-1]),
        (index[:, 1:, :], index[:, :-1, :]),
        (index[1:, :, :], index[:-1, :, :]),
    ):
        pairs.update(zip(base.ravel().tolist(), shifted.ravel().tolist()))
    return pairs


def test_positions_are_exact(paper_lattice):
    r = DIAMETER / 2.0
    expected = [
        ((i - 4.5) * DIAMETER, (j - 4.5) * DIAMETER, r + k * DIAMETER)
        for k, j, i in itertools.product(range(10), range(10), range(10))
    ]
    assert paper_lattice.n == 1000
    np.testing.assert_array_equal(paper_lattice.positions, np.array(expected))
    np.testing.assert_array_equal(paper_lattice.radii, np.full(1000, r))
    assert paper_lattice.positions[:, 2].min() - r == 0.0
    np.testing.assert_allclose(paper_lattice.box_min, [-5 * DIAMETER, -5 * DIAMETER, 0.0], rtol=0, atol=1e-18)
    np.testing.assert_allclose(paper_lattice.box_max, [5 * DIAMETER, 5 * DIAMETER, 10 * DIAMETER], rtol=1e-15)
    assert paper_lattice.top == pytest.approx(10 * DIAMETER, rel=1e-15)


def test_bulk_porosity_is_simple_cubic_by_monte_carlo(paper_lattice):
    rng = np.random.default_rng(20240611)
    low, high = bulk_bounds(paper_lattice.positions, paper_lattice.radii, paper_lattice.box_min, paper_lattice.box_max, False)
    solid, error = monte_carlo_solid_fraction(paper_lattice.positions, paper_lattice.radii, low, high, 400_000, rng)
    assert error < 1e-3
    assert abs((1.0 - solid) - SC_POROSITY) < max(1e-3, 4.0 * error)


def test_metrics_bulk_porosity_is_simple_cubic(paper_lattice):
    assert metrics(paper_lattice)["bulk_porosity"] == pytest.approx(SC_POROSITY, abs=1e-8)


def test_no_overlaps(paper_lattice):
    assert metrics(paper_lattice)["max_overlap_ratio"] < 1e-12


def test_all_2700_neighbour_pairs_are_contacts(paper_lattice):
    i, j, _ = contact_pairs(paper_lattice)
    found = set(zip(np.minimum(i, j).tolist(), np.maximum(i, j).tolist()))
    assert len(found) == 2700
    assert found == lattice_neighbour_pairs(10, 10, 10)
    result = metrics(paper_lattice)
    assert result["n_contacts"] == 2700
    assert result["mean_coordination"] == pytest.approx(5.4)


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (1.37e-3, -2.9e-3, 0.5e-3)])
def test_contacts_do_not_depend_on_rounding_of_the_coordinates(paper_lattice, offset):
    shifted = type(paper_lattice)(
        paper_lattice.positions + np.array(offset),
        paper_lattice.radii,
        paper_lattice.box_min + np.array(offset),
        paper_lattice.box_max + np.array(offset),
    )
    i, _, overlap = contact_pairs(shifted)
    assert i.size == 2700
    # Rounding leaves some pairs a hair apart and others a hair overlapping;
    # the stated tolerance treats both the same.
    assert np.max(np.abs(overlap)) < 1e-12 * DIAMETER


def test_a_real_gap_is_not_a_contact():
    separated = cubic_lattice(3, 3, 3, DIAMETER, gap=1e-6 * DIAMETER)
    assert metrics(separated)["n_contacts"] == 0
    assert separated.positions[1, 0] - separated.positions[0, 0] == pytest.approx(DIAMETER * (1 + 1e-6), rel=1e-12)


def test_precompression_overlaps_every_neighbour_pair():
    pressed = cubic_lattice(4, 4, 4, DIAMETER, precompression=0.01 * DIAMETER)
    result = metrics(pressed)
    assert result["n_contacts"] == 3 * 4 * 4 * 3
    assert result["max_overlap_ratio"] == pytest.approx(0.01, rel=1e-9)
    assert pressed.positions[:, 2].min() == pytest.approx(DIAMETER / 2)


@pytest.mark.parametrize(
    "arguments, fragment",
    [
        ((0, 10, 10, DIAMETER), "nx = 0"),
        ((10, 10, 10, -1e-6), "diameter = -1e-06"),
        ((10, 10, 10, 0.0), "diameter = 0.0"),
        ((10, 10, 10, float("nan")), "diameter = nan"),
        ((10, 2.5, 10, DIAMETER), "ny = 2.5"),
    ],
)
def test_bad_parameters_are_named(arguments, fragment):
    with pytest.raises(PackingError, match=fragment.replace(".", r"\.")) as error:
        cubic_lattice(*arguments)
    assert "\n" not in str(error.value)


def test_precompression_above_diameter_is_refused():
    with pytest.raises(PackingError, match="precompression"):
        cubic_lattice(2, 2, 2, DIAMETER, precompression=DIAMETER)
