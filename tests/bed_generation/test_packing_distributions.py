import math

import numpy as np
import pytest
from scipy import stats

from packing import LogNormal, Monodisperse, PackingError, TableDistribution
from packing.distributions import distribution_from_description, distribution_from_name

MICROMETRE = 1e-6


def test_lognormal_parameters_from_mean_and_std():
    law = LogNormal.from_mean_std(mean=55e-6, std=6e-6)
    assert law.sigma == pytest.approx(0.10876842, abs=5e-9)
    assert law.mu - math.log(MICROMETRE) == pytest.approx(4.00141790, abs=5e-9)
    assert law.mean == pytest.approx(55e-6, rel=1e-12)
    assert law.std == pytest.approx(6e-6, rel=1e-12)


def test_lognormal_sample_moments_physics_test_l1():
    law = LogNormal.from_mean_std(mean=55e-6, std=6e-6)
    diameters = law.sample(1_000_000, np.random.default_rng(1)) / MICROMETRE
    assert abs(diameters.mean() - 55.0) < 0.02
    assert abs(diameters.std() - 6.0) < 0.02


def test_lognormal_sample_passes_kolmogorov_smirnov():
    law = LogNormal.from_mean_std(mean=55e-6, std=6e-6)
    assert stats.kstest(law.sample(20_000, np.random.default_rng(2)), law.cdf).pvalue > 0.01


def test_truncated_lognormal_stays_in_bounds_and_reports_its_own_moments():
    law = LogNormal.from_mean_std(mean=55e-6, std=6e-6, truncation=3.0)
    diameters = law.sample(200_000, np.random.default_rng(3))
    low, high = np.exp(law.mu - 3 * law.sigma), np.exp(law.mu + 3 * law.sigma)
    assert low / MICROMETRE == pytest.approx(39.5, abs=0.05)
    assert high / MICROMETRE == pytest.approx(75.8, abs=0.05)
    assert diameters.min() >= low and diameters.max() <= high
    assert diameters.mean() == pytest.approx(law.mean, rel=1e-3)
    assert diameters.std() == pytest.approx(law.std, rel=1e-2)
    assert law.std < 6e-6
    assert stats.kstest(diameters, law.cdf).pvalue > 0.01


def test_third_moment_matches_physics_reference():
    law = LogNormal.from_mean_std(mean=55e-6, std=6e-6)
    assert law.moment(3) / 55e-6**3 == pytest.approx(1.0361, abs=1e-4)


def test_monodisperse():
    law = Monodisperse(54e-6)
    np.testing.assert_array_equal(law.sample(5, np.random.default_rng(0)), np.full(5, 54e-6))
    assert law.mean == 54e-6 and law.std == 0.0
    np.testing.assert_array_equal(law.cdf([53e-6, 54e-6, 55e-6]), [0.0, 1.0, 1.0])


def test_table_frequencies_and_cdf():
    law = TableDistribution([60e-6, 40e-6, 50e-6], [1.0, 1.0, 2.0])
    diameters = law.sample(40_000, np.random.default_rng(4))
    counts = np.array([np.sum(diameters == d) for d in (40e-6, 50e-6, 60e-6)])
    assert stats.chisquare(counts, 40_000 * np.array([0.25, 0.5, 0.25])).pvalue > 0.01
    np.testing.assert_allclose(law.cdf([39e-6, 40e-6, 55e-6, 60e-6]), [0.0, 0.25, 0.75, 1.0])
    assert law.mean == pytest.approx(50e-6)


def test_sampling_needs_an_explicit_generator():
    with pytest.raises(PackingError, match="numpy.random.Generator"):
        LogNormal.from_mean_std().sample(10, 0)


def test_same_generator_seed_same_sample():
    law = LogNormal.from_mean_std()
    first = law.sample(100, np.random.default_rng(7))
    np.testing.assert_array_equal(first, law.sample(100, np.random.default_rng(7)))


@pytest.mark.parametrize("law", [LogNormal.from_mean_std(), Monodisperse(3e-5), TableDistribution([1e-5, 2e-5], [3, 1])])
def test_description_round_trip(law):
    rebuilt = distribution_from_description(law.describe())
    assert rebuilt.describe() == law.describe()


def test_factory_names():
    assert isinstance(distribution_from_name("lognormal", 55e-6, 6e-6), LogNormal)
    assert isinstance(distribution_from_name("monodisperse", 55e-6, 6e-6), Monodisperse)
    assert isinstance(distribution_from_name("table", table=([1e-5], [1.0])), TableDistribution)


@pytest.mark.parametrize(
    "build, fragment",
    [
        (lambda: LogNormal.from_mean_std(-55e-6, 6e-6), "mean = -5.5e-05"),
        (lambda: LogNormal.from_mean_std(55e-6, -6e-6), "std = -6e-06"),
        (lambda: LogNormal.from_mean_std(float("inf"), 6e-6), "mean = inf"),
        (lambda: LogNormal.from_mean_std(55e-6, 0.0), "std = 0.0"),
        (lambda: Monodisperse(0.0), "diameter = 0.0"),
        (lambda: LogNormal.from_mean_std().sample(0, np.random.default_rng()), "n = 0"),
        (lambda: distribution_from_name("gaussian", 55e-6, 6e-6), "distribution = 'gaussian'"),
        (lambda: distribution_from_name("table", 55e-6, 6e-6), "needs table"),
        (lambda: TableDistribution([1e-5, -1e-5], [1, 1]), "diameter"),
        (lambda: TableDistribution([1e-5], [1, 1]), "weights"),
    ],
)
def test_bad_parameters_are_named(build, fragment):
    with pytest.raises(PackingError, match=fragment.replace(".", r"\.").replace("(", r"\(")) as error:
        build()
    assert "\n" not in str(error.value)
