"""Long preparation checks (pytest -m slow): the 1,000-sphere bed of cases/random_bed_impact.toml
meets the issue's targets by an independent estimator, and pressing densifies a bed."""

import json
from pathlib import Path

import numpy as np
import pytest

from bed_estimators import bulk_porosity, coordination, surface_mask

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


def _cli(*argv):
    from taichi_dem.cli import main

    return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def case_bed(tmp_path_factory):
    import subprocess
    import sys

    out = tmp_path_factory.mktemp("case") / "case.npz"
    command = [sys.executable, "-m", "taichi_dem.cli", "prepare", str(ROOT / "cases" / "random_bed_impact.toml"),
               "--out", str(out), "--quiet", "--threads", "2"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    with np.load(out) as a:
        p, r, lo, hi = a["positions"], a["radii"], a["box_min"], a["box_max"]
        report = json.loads(str(a["preparation"]))
    z = coordination(p, r, lo, hi)
    return p, r, lo, hi, z, surface_mask(p, r), report


def test_case_bed_meets_the_targets(case_bed):
    p, r, lo, hi, z, surface, report = case_bed
    assert z.mean() >= 3.0
    assert z[surface].mean() >= 2.0
    assert np.mean(z == 0) <= 0.01
    assert abs(bulk_porosity(p, r, lo, hi) - 0.48) <= 0.01
    assert report["max_force_ratio"] < 0.1 and report["check_kinetic_max"] < 1.5e-14


def test_case_bed_has_no_surface_sphere_hanging_free(case_bed):
    _, _, _, _, z, surface, _ = case_bed
    assert np.sum(z[surface] == 0) == 0


def test_pressing_densifies_and_the_plate_leaves(tmp_path, taichi_runtime):
    scene = tmp_path / "press.toml"
    scene.write_text("""
[simulation]
effects = ["hertz", "gravity", "plasticity", "adhesion", "friction"]
end_time = 1e-6
[bed]
kind = "random"
porosity = 0.42
n = 250
seed = 1
material = "bronze"
prep_surface_energy = 0.1
settle_load_time = 3e-4
compaction = 0.07
min_coordination = 2.0
min_surface_coordination = 1.0
max_contactless_fraction = 0.1
max_force_ratio = 5.0
porosity_tolerance = 0.05
[bed.press]
porosity = 0.50
speed = 0.5
hold = 5e-6
""")
    out = tmp_path / "pressed.npz"
    assert _cli("prepare", scene, "--out", out, "--quiet") == 0
    with np.load(out) as a:
        report = json.loads(str(a["preparation"]))
        p, r, lo, hi = a["positions"], a["radii"], a["box_min"], a["box_max"]
    press = report["press"]
    assert press["peak_pressure"] > 0.0
    assert press["pressed"]["bulk_porosity"] < press["before"]["bulk_porosity"] - 0.02
    # displacement control: the plate stopped where the solid fills 1 - 0.50 of the volume under it
    solid = np.sum(4.0 / 3.0 * np.pi * r ** 3)
    under_plate = (hi[0] - lo[0]) * (hi[1] - lo[1]) * (press["plate_lowest"] - lo[2])
    assert 1.0 - solid / under_plate == pytest.approx(0.50, abs=1e-6)
    # the plate is gone: the prepared bed's top is below where it pressed from
    assert np.max(p[:, 2] + r) < press["plate_start"]
