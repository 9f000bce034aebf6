import json
import os

import numpy as np
import pytest
from packing_estimators import bulk_bounds, monte_carlo_solid_fraction
from scipy import stats
from scipy.spatial import cKDTree

from packing import (
    LogNormal,
    Monodisperse,
    PackingError,
    TableDistribution,
    metrics,
    plot_bed,
    random_bed,
    reachable_porosity_range,
)

N_SPHERES = 1500
# Any seed works; with alpha = 0.01 one seed in a hundred fails the KS test by
# chance, and this one is fixed so the run is deterministic.
SEED = 1
MONTE_CARLO_POINTS = 250_000
DISTRIBUTIONS = {
    "lognormal": LogNormal.from_mean_std(mean=55e-6, std=6e-6),
    "monodisperse": Monodisperse(55e-6),
}
CASES = [(porosity, name, False) for porosity in (0.40, 0.48, 0.55) for name in DISTRIBUTIONS] + [
    (0.48, "lognormal", True),
    (0.40, "monodisperse", True),
]


@pytest.fixture(scope="module", params=CASES, ids=lambda case: f"{case[0]}-{case[1]}-{'periodic' if case[2] else 'walls'}")
def case(request):
    porosity, name, periodic = request.param
    bed = random_bed(porosity=porosity, n=N_SPHERES, distribution=DISTRIBUTIONS[name], seed=SEED, periodic=periodic)
    return porosity, name, bed


def independent_bulk_porosity(bed, seed=99):
    low, high = bulk_bounds(bed.positions, bed.radii, bed.box_min, bed.box_max, bed.periodic)
    period = (bed.box_max - bed.box_min)[:2] if bed.periodic else None
    solid, error = monte_carlo_solid_fraction(
        bed.positions, bed.radii, low, high, MONTE_CARLO_POINTS, np.random.default_rng(seed), period, bed.box_min[:2]
    )
    return 1.0 - solid, error


def largest_overlap_ratio(bed):
    """Largest overlap / smaller diameter, computed apart from packing.metrics (periodic images included)."""
    positions = bed.positions - bed.box_min
    if bed.periodic:
        boxsize = [*(bed.box_max - bed.box_min)[:2], 10.0 * (bed.top - bed.box_min[2])]
        tree = cKDTree(positions, boxsize=boxsize)
    else:
        tree = cKDTree(positions)
    pairs = tree.query_pairs(2.0 * bed.radii.max(), output_type="ndarray")
    delta = positions[pairs[:, 1]] - positions[pairs[:, 0]]
    if bed.periodic:
        period = (bed.box_max - bed.box_min)[:2]
        delta[:, :2] -= period * np.round(delta[:, :2] / period)
    distance = np.linalg.norm(delta, axis=1)
    radius_i, radius_j = bed.radii[pairs[:, 0]], bed.radii[pairs[:, 1]]
    return float(np.max((radius_i + radius_j - distance) / (2.0 * np.minimum(radius_i, radius_j))))


def test_bulk_porosity_on_target_by_monte_carlo(case):
    porosity, _, bed = case
    estimate, error = independent_bulk_porosity(bed)
    assert error < 1e-3
    assert abs(estimate - porosity) <= 0.005
    # The exact volumes of packing.metrics agree with the estimate within its error.
    assert metrics(bed)["bulk_porosity"] == pytest.approx(estimate, abs=4.0 * error)


def test_overlaps_below_bound(case):
    _, _, bed = case
    assert largest_overlap_ratio(bed) < 0.005
    assert bed.params["achieved"]["max_overlap_ratio"] < 0.005


def test_spheres_inside_container(case):
    _, _, bed = case
    x, z, r = bed.positions[:, :2], bed.positions[:, 2], bed.radii
    assert np.all(z - r >= bed.box_min[2])
    assert np.all(z + r <= bed.box_max[2])
    assert bed.box_max[2] == bed.top
    if bed.periodic:
        assert np.all(x >= bed.box_min[:2]) and np.all(x < bed.box_max[:2])
    else:
        assert np.all(x - r[:, None] >= bed.box_min[:2]) and np.all(x + r[:, None] <= bed.box_max[:2])


def test_sizes_follow_the_distribution(case):
    _, name, bed = case
    assert bed.n == N_SPHERES
    if name == "lognormal":
        assert stats.kstest(bed.diameters, DISTRIBUTIONS[name].cdf).pvalue > 0.01
    else:
        np.testing.assert_array_equal(bed.diameters, np.full(bed.n, 55e-6))


def test_parameters_and_achievement_are_recorded(case):
    porosity, name, bed = case
    json.dumps(bed.params)
    json.dumps(metrics(bed))
    assert bed.params["porosity"] == porosity
    assert bed.params["distribution"]["name"] == name
    assert bed.params["seed"] == bed.seed == SEED
    assert abs(bed.params["achieved"]["bulk_porosity"] - porosity) <= 0.4 * 0.005 + 1e-12


def test_same_seed_gives_a_bit_identical_bed():
    first = random_bed(0.48, n=600, seed=3)
    second = random_bed(0.48, n=600, seed=3)
    np.testing.assert_array_equal(first.positions, second.positions)
    np.testing.assert_array_equal(first.radii, second.radii)
    np.testing.assert_array_equal(first.box_max, second.box_max)
    assert first.params == second.params
    other = random_bed(0.48, n=600, seed=4)
    assert not np.array_equal(first.radii, other.radii)


@pytest.mark.parametrize("porosity", [0.20, 0.9, 0.3699, 0.6201])
def test_unreachable_target_is_refused_with_the_range(porosity):
    low, high = reachable_porosity_range()
    assert (low, high) == (0.37, 0.62)
    with pytest.raises(PackingError, match=rf"porosity = {porosity}.*0\.37\.\.0\.62") as error:
        random_bed(porosity, n=500)
    assert "\n" not in str(error.value)


def test_unmet_tolerance_says_what_was_reached():
    with pytest.raises(PackingError, match=r"was not met: reached bulk porosity 0\.4\d+"):
        random_bed(0.48, n=300, tolerance=1e-15)


@pytest.mark.parametrize(
    "arguments, fragment",
    [
        ({"n": 0}, "n = 0"),
        ({"n": 2.5}, "n = 2.5"),
        ({"n": 40}, "n = 40 gives a bed .* mean diameters wide"),
        ({"porosity": float("nan")}, "porosity = nan"),
        ({"max_overlap": -0.01}, "max_overlap = -0.01"),
        ({"tolerance": 0.0}, "tolerance = 0.0"),
        ({"footprint": (-1e-3, 1e-3)}, r"footprint\[0\] = -0.001"),
        ({"footprint": (1e-3,)}, "footprint = "),
        ({"footprint": (1e-4, 1e-3), "n": 2000}, "footprint = "),
        ({"seed": -1}, "seed = -1"),
        ({"bulk_margin": -1.0}, "bulk_margin = -1.0"),
        ({"distribution": "lognormal"}, "distribution = 'lognormal' is not a size distribution"),
    ],
)
def test_bad_parameters_are_named(arguments, fragment):
    with pytest.raises(PackingError, match=fragment) as error:
        random_bed(**{"n": 500, **arguments})
    assert "\n" not in str(error.value)


def test_footprint_fixes_the_box_and_the_height_follows():
    footprint = (0.9e-3, 0.6e-3)
    bed = random_bed(0.45, footprint=footprint, seed=2)
    np.testing.assert_allclose(bed.box_max[:2] - bed.box_min[:2], footprint, rtol=1e-12)
    height = bed.top - bed.box_min[2]
    assert 0.8 * 0.75e-3 < height < 1.3 * 0.75e-3
    assert bed.n == bed.params["n"]
    given = random_bed(0.45, n=2500, footprint=footprint, seed=2)
    assert given.n == 2500
    np.testing.assert_allclose(given.box_max[:2] - given.box_min[:2], footprint, rtol=1e-12)


def test_n_alone_gives_a_square_footprint_about_as_high_as_wide():
    bed = random_bed(0.48, n=1000, seed=1)
    width_x, width_y = bed.footprint
    assert width_x == pytest.approx(width_y, rel=1e-12)
    assert 0.85 < (bed.top - bed.box_min[2]) / width_x < 1.25
    np.testing.assert_allclose(bed.box_min[:2], [-width_x / 2, -width_y / 2], rtol=1e-12)


def test_table_distribution_bed():
    table = TableDistribution([45e-6, 55e-6, 65e-6], [1.0, 2.0, 1.0])
    bed = random_bed(0.48, n=800, distribution=table, seed=5)
    assert set(np.unique(bed.diameters)) <= {45e-6, 55e-6, 65e-6}
    assert abs(metrics(bed)["bulk_porosity"] - 0.48) <= 0.005


def test_plot_is_written_atomically(tmp_path):
    bed = random_bed(0.48, n=300, seed=1)
    plot_bed(bed, tmp_path / "bed.png")
    assert os.listdir(tmp_path) == ["bed.png"]
    assert (tmp_path / "bed.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
