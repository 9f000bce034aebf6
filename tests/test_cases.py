"""Every scene and sweep file in cases/ loads, and every grid point of every sweep is a scene the
loader accepts (no Taichi: this is the host-side check a sweep runs before anything starts)."""

import tomllib
from pathlib import Path

import pytest

from taichi_dem.scene.parse import load_scene
from taichi_dem.studies.sweep import expand_grid, load_sweep, refused_points

CASES = Path(__file__).resolve().parent.parent / "cases"
SWEEPS = sorted(p for p in CASES.glob("*.toml") if "scene" in tomllib.loads(p.read_text()))
SCENES = sorted(set(CASES.glob("*.toml")) - set(SWEEPS))


def test_the_cases_are_found():
    assert {"fig10_sweep.toml", "porosity_size_sweep.toml"} <= {p.name for p in SWEEPS}
    assert "random_bed_impact.toml" in {p.name for p in SCENES}


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_scene_loads(path):
    load_scene(path, [])


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.name)
def test_every_grid_point_loads(path):
    sweep = load_sweep(path)
    points = expand_grid(sweep)
    assert points and refused_points(sweep, points) == {}


def test_fig10_landings_spread_over_three_diameters():
    """The issue's rule for the Fig. 10 study: >= 2 bed seeds, >= 8 landings per speed sampling a
    square 3 mean diameters wide (a point in each of its quarters, none outside, spanning more than
    two diameters: not all on one bed sphere), speeds from 0.1 to 2.0 m/s."""
    grid = dict(load_sweep(CASES / "fig10_sweep.toml").grid)
    offsets = grid["impact.offset"]
    mean = load_scene(CASES / "random_bed_impact.toml", []).bed.mean
    assert len(offsets) >= 8 and all(max(abs(x), abs(y)) <= 1.5 * mean for x, y in offsets)
    assert {(x > 0, y > 0) for x, y in offsets} == {(a, b) for a in (False, True) for b in (False, True)}
    assert all(max(o[k] for o in offsets) - min(o[k] for o in offsets) > 2.0 * mean for k in (0, 1))
    assert len(grid["bed.seed"]) >= 2
    assert min(grid["impact.speed"]) <= 0.1 and max(grid["impact.speed"]) >= 2.0
