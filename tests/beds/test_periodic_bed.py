"""A random bed with periodic sides, prepared end to end (pytest -m slow, about 30 s): its
acceptance report against the independent estimator (its own minimum image: contacts across the
boundary count, no side walls), the saved file, and the release check."""

import json
import math

import numpy as np
import pytest

from bed_estimators import bulk_porosity, coordination, surface_mask

pytestmark = pytest.mark.slow

PERIODIC_BED = """
[simulation]
dt = "auto"
end_time = 1e-5
integrator = "velocity_verlet"
effects = ["hertz", "gravity", "plasticity", "adhesion", "friction"]

[bed]
kind = "random"
periodic = true
porosity = 0.48
n = 250
seed = 1
material = "bronze"
prep_surface_energy = 0.1
settle_load_time = 3e-4
compaction = 0.007
min_coordination = 2.0
min_surface_coordination = 1.0
max_contactless_fraction = 0.1
max_force_ratio = 5.0
porosity_tolerance = 0.05
"""

RELEASE = """
[simulation]
dt = "auto"
end_time = 1e-5
integrator = "velocity_verlet"
effects = ["hertz", "gravity", "plasticity", "adhesion", "friction"]

[bed]
kind = "file"
path = "periodic.npz"
material = "bronze"
"""

# 1e-3 of the kinetic energy of a 55 um bronze sphere (8800 kg/m^3) at 0.2 m/s
QUIET_LIMIT = 1e-3 * 0.5 * 8800.0 * math.pi / 6.0 * (55e-6) ** 3 * 0.2 ** 2


def _cli(*argv):
    from taichi_dem.cli import main

    return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def prepared(tmp_path_factory, taichi_runtime):
    folder = tmp_path_factory.mktemp("periodic_bed")
    (folder / "periodic.toml").write_text(PERIODIC_BED)
    (folder / "release.toml").write_text(RELEASE)
    assert _cli("prepare", folder / "periodic.toml", "--out", folder / "periodic.npz", "--quiet") == 0
    with np.load(folder / "periodic.npz") as data:
        arrays = {k: data[k] for k in data.files}
    return folder, arrays, json.loads(str(arrays["preparation"]))


def test_the_bed_is_saved_periodic_and_in_its_box(prepared):
    _, a, report = prepared
    assert bool(a["periodic"]) and report["accepted"]
    assert np.all((a["positions"][:, :2] >= a["box_min"][:2]) & (a["positions"][:, :2] < a["box_max"][:2]))


def test_coordination_counts_the_contacts_across_the_boundary(prepared):
    _, a, report = prepared
    p, r, lo, hi = a["positions"], a["radii"], a["box_min"], a["box_max"]
    z = coordination(p, r, lo, hi, periodic=True)
    without = coordination(p, r, lo, hi, side_walls=False)        # the same bed, the boundary ignored
    surface = surface_mask(p, r)
    assert np.sum(z) - np.sum(without) >= 20                     # contacts through the boundary
    assert report["coordination_mean"] == pytest.approx(z.mean(), abs=1e-12)
    assert report["surface_coordination_mean"] == pytest.approx(z[surface].mean(), abs=1e-12)
    assert report["contactless_count"] == int(np.sum(z == 0))
    assert report["coordination_histogram"] == {str(k): int(c) for k, c in enumerate(np.bincount(z)) if c}
    assert z.mean() > 3.0 and np.mean(z == 0) <= 0.01


def test_bulk_porosity_spans_the_period(prepared):
    _, a, report = prepared
    estimate = bulk_porosity(a["positions"], a["radii"], a["box_min"], a["box_max"], periodic=True)
    assert report["bulk_porosity_after"] == pytest.approx(estimate, abs=0.005)


def test_the_released_bed_stays_quiet(prepared):
    folder, a, _ = prepared
    assert _cli("run", folder / "release.toml", "--out", folder / "release", "--quiet") == 0
    summary = json.loads((folder / "release" / "summary.json").read_text())
    assert summary["settle"]["method"] == "file" and summary["bed"]["periodic"] is True
    assert summary["bed"]["n_walls"] == 1                         # the floor alone
    assert summary["energy"]["parts_final"]["kinetic"] < QUIET_LIMIT
