"""Number-weighted sphere diameter distributions.

All distributions here describe the *number* distribution of the diameter d
[m]: the fraction of spheres (not of mass) with a diameter below d.  Sizes
measured by mass (sieving, laser diffraction) must be converted first
(Hatch-Choate: a q-th-moment-weighted log-normal has mu_q = mu + q sigma^2).

Log-normal, d = exp(mu + sigma Z), Z ~ N(0, 1), parameterised by the
arithmetic mean m and standard deviation s of d (exact moment matching):

    sigma^2 = ln(1 + s^2 / m^2),    mu = ln m - sigma^2 / 2.

For m = 55 um, s = 6 um: sigma = 0.10876842, mu = 4.00141790 (d in um).
By default it is not truncated, so ``mean`` and ``std`` are exactly m and s;
``truncation=k`` keeps |Z| <= k (e.g. k = 3 gives 39.5..75.8 um for 55 +- 6)
and then ``mean`` and ``std`` are those of the truncated distribution.

Every distribution has ``sample(n, rng)`` with an explicit
``numpy.random.Generator``, ``cdf(d)`` (for Kolmogorov-Smirnov tests),
``moment(k)`` = E[d^k], ``mean``, ``std`` and a JSON-serialisable
``describe()`` that ``distribution_from_description`` turns back into it.
"""

import math

import numpy as np

from packing.errors import PackingError, require_count, require_finite, require_non_negative, require_positive


def _require_generator(rng):
    if not isinstance(rng, np.random.Generator):
        raise PackingError(f"rng = {rng!r} is not a numpy.random.Generator; pass numpy.random.default_rng(seed)")
    return rng


class _FromMoments:
    """Mean and standard deviation of the diameter [m] from the raw moments ``moment(k)``."""

    @property
    def mean(self):
        """Arithmetic mean diameter [m]."""
        return self.moment(1)

    @property
    def std(self):
        """Standard deviation of the diameter [m]."""
        return math.sqrt(max(self.moment(2) - self.moment(1) ** 2, 0.0))


class LogNormal(_FromMoments):
    """Log-normal number distribution of diameters, optionally truncated at +-truncation sigma."""

    name = "lognormal"

    def __init__(self, mu, sigma, truncation=None):
        """mu, sigma: mean and SD of ln(d / 1 m); truncation: None or k > 0 (keep |Z| <= k)."""
        self.mu = require_finite("mu", mu)
        self.sigma = require_non_negative("sigma", sigma, unit="")
        self.truncation = None if truncation is None else require_positive("truncation", truncation, unit="sigma")
        if self.sigma == 0.0:
            raise PackingError("sigma = 0.0 gives equal spheres; use Monodisperse(diameter) instead")

    @classmethod
    def from_mean_std(cls, mean=55e-6, std=6e-6, truncation=None):
        """From the arithmetic mean and SD [m] of the number-weighted diameter (of the untruncated law)."""
        mean = require_positive("mean", mean)
        std = require_non_negative("std", std)
        if std == 0.0:
            raise PackingError("std = 0.0 gives equal spheres; use the monodisperse distribution instead")
        sigma_squared = math.log1p((std / mean) ** 2)
        return cls(math.log(mean) - 0.5 * sigma_squared, math.sqrt(sigma_squared), truncation)

    def _z_bounds(self):
        if self.truncation is None:
            return -math.inf, math.inf
        return -self.truncation, self.truncation

    def moment(self, k):
        """E[d^k] [m^k]; truncated log-normal: exp(k mu + k^2 sigma^2/2) [Phi(b - k sigma) - Phi(a - k sigma)] / [Phi(b) - Phi(a)]."""
        from scipy.special import ndtr     # imported where used: a command that draws no sizes skips it

        low, high = self._z_bounds()
        kept = ndtr(high) - ndtr(low)
        shifted = ndtr(high - k * self.sigma) - ndtr(low - k * self.sigma)
        return float(math.exp(k * self.mu + 0.5 * (k * self.sigma) ** 2) * shifted / kept)

    def sample(self, n, rng):
        """``n`` diameters [m] drawn with the Generator ``rng``."""
        n = require_count("n", n)
        rng = _require_generator(rng)
        if self.truncation is None:
            z = rng.standard_normal(n)
        else:
            from scipy.special import ndtr, ndtri

            low, high = self._z_bounds()
            z = ndtri(rng.uniform(ndtr(low), ndtr(high), n))
        return np.exp(self.mu + self.sigma * z)

    def cdf(self, diameter):
        """Fraction of spheres with a diameter below ``diameter`` [m]."""
        from scipy.special import ndtr

        z = (np.log(np.asarray(diameter, dtype=np.float64)) - self.mu) / self.sigma
        low, high = self._z_bounds()
        return np.clip((ndtr(z) - ndtr(low)) / (ndtr(high) - ndtr(low)), 0.0, 1.0)

    def describe(self):
        return {
            "name": self.name,
            "weighting": "number",
            "mean": self.mean,
            "std": self.std,
            "mu": self.mu,
            "sigma": self.sigma,
            "truncation_sigma": self.truncation,
        }


class Monodisperse:
    """All spheres have one diameter [m]."""

    name = "monodisperse"

    def __init__(self, diameter):
        self.diameter = require_positive("diameter", diameter)

    def moment(self, k):
        return self.diameter**k

    @property
    def mean(self):
        return self.diameter

    @property
    def std(self):
        return 0.0

    def sample(self, n, rng):
        n = require_count("n", n)
        _require_generator(rng)
        return np.full(n, self.diameter)

    def cdf(self, diameter):
        return (np.asarray(diameter, dtype=np.float64) >= self.diameter).astype(np.float64)

    def describe(self):
        return {"name": self.name, "weighting": "number", "mean": self.mean, "std": 0.0, "diameter": self.diameter}


class TableDistribution(_FromMoments):
    """A user table of diameters [m] with number weights (fractions of spheres), sampled with replacement."""

    name = "table"

    def __init__(self, diameters, weights):
        diameters = np.array(diameters, dtype=np.float64).ravel()
        weights = np.array(weights, dtype=np.float64).ravel()
        if diameters.size < 1:
            raise PackingError("table diameters is empty; give at least one diameter")
        if weights.shape != diameters.shape:
            raise PackingError(
                f"table weights has {weights.size} entries but diameters has {diameters.size}; give one weight per diameter"
            )
        if not (np.all(np.isfinite(diameters)) and np.all(np.isfinite(weights))):
            raise PackingError("table contains NaN or infinite values; give finite diameters and weights")
        if np.any(diameters <= 0.0):
            raise PackingError(f"table diameter {diameters.min()!r} m must be > 0; give positive diameters")
        if np.any(weights < 0.0) or weights.sum() <= 0.0:
            raise PackingError("table weights must be >= 0 with a positive sum; give number fractions or counts")
        order = np.argsort(diameters, kind="stable")
        self.diameters = diameters[order]
        self.weights = weights[order] / weights.sum()

    def moment(self, k):
        return float(np.sum(self.weights * self.diameters**k))

    def sample(self, n, rng):
        n = require_count("n", n)
        return _require_generator(rng).choice(self.diameters, size=n, p=self.weights)

    def cdf(self, diameter):
        cumulative = np.concatenate(([0.0], np.cumsum(self.weights)))
        index = np.searchsorted(self.diameters, np.asarray(diameter, dtype=np.float64), side="right")
        return np.minimum(cumulative[index], 1.0)

    def describe(self):
        return {
            "name": self.name,
            "weighting": "number",
            "mean": self.mean,
            "std": self.std,
            "diameters": self.diameters.tolist(),
            "weights": self.weights.tolist(),
        }


DISTRIBUTION_NAMES = ("lognormal", "monodisperse", "table")


def distribution_from_name(name="lognormal", mean=55e-6, std=6e-6, table=None):
    """The distribution called ``name``: "lognormal" (mean, std), "monodisperse" (mean; std is ignored)
    or "table" (table = (diameters, weights); mean and std are ignored)."""
    if name == "lognormal":
        return LogNormal.from_mean_std(mean, std)
    if name == "monodisperse":
        return Monodisperse(mean)
    if name == "table":
        if table is None:
            raise PackingError("distribution = 'table' needs table = (diameters, weights); give the table")
        diameters, weights = table
        return TableDistribution(diameters, weights)
    raise PackingError(f"distribution = {name!r} is unknown; choose one of {', '.join(DISTRIBUTION_NAMES)}")


def distribution_from_description(description):
    """Rebuild a distribution from its ``describe()`` dictionary."""
    name = description.get("name")
    if name == "lognormal":
        return LogNormal(description["mu"], description["sigma"], description.get("truncation_sigma"))
    if name == "monodisperse":
        return Monodisperse(description["diameter"])
    if name == "table":
        return TableDistribution(description["diameters"], description["weights"])
    raise PackingError(f"distribution = {name!r} is unknown; choose one of {', '.join(DISTRIBUTION_NAMES)}")
