"""A random bed with periodic sides, prepared end to end (pytest -m slow, about 30 s): its
acceptance report against the independent estimator (its own minimum image: contacts across the
boundary count, no side walls), the saved file, and the release check."""

import json

import numpy as np
import pytest

from bed_estimators import bulk_porosity, coordination, surface_mask
from small_bed import QUIET_LIMIT, cli as _cli, file_bed, small_bed

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def prepared(tmp_path_factory, taichi_runtime):
    folder = tmp_path_factory.mktemp("periodic_bed")
    (folder / "periodic.toml").write_text(small_bed(periodic=True))
    (folder / "release.toml").write_text(file_bed("periodic.npz"))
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
