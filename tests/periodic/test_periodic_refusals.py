"""Periodic sides refuse what they cannot repeat: a period too small for the minimum image, side
walls, and walls that are not horizontal (exit 2, one line naming the key)."""

import numpy as np
import pytest

from periodic_scenes import bed_file, raw_scene, scene, write_toml
from taichi_dem import cli

DIAMETER = 50e-6


def _run(raw, folder, capsys):
    path = write_toml(folder / "scene.toml", raw)
    out = folder / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    message = [line for line in err if line.startswith("error:")]
    assert len(message) == 1 and "Traceback" not in "\n".join(err), err
    assert not out.exists()
    return message[0]


def _two_spheres(folder, width):
    positions = [[0.25 * width, 0.5 * width, 0.5 * DIAMETER], [0.75 * width, 0.5 * width, 0.5 * DIAMETER]]
    return bed_file(folder / "bed.npz", positions, np.full(2, 0.5 * DIAMETER), [0.0, 0.0, 0.0],
                    [width, width, DIAMETER])


def test_a_period_below_three_cells_is_refused_with_the_minimum(tmp_path, capsys):
    # 3 x (largest diameter + skin), the skin half the smallest radius: 3 x (50 + 12.5) um
    needed = 3.0 * (DIAMETER + 0.25 * DIAMETER)
    bed = _two_spheres(tmp_path, 0.99 * needed)
    message = _run(raw_scene(bed.name, effects=("hertz",)), tmp_path, capsys)
    assert "bed.path = 'bed.npz'" in message and f"{needed:.4g} m" in message and "periodic" in message


def test_a_period_of_three_cells_is_accepted(tmp_path):
    from taichi_dem.scene.assembly import assemble

    needed = 3.0 * (DIAMETER + 0.25 * DIAMETER)
    assembly = assemble(scene(raw_scene(_two_spheres(tmp_path, 1.001 * needed).name, effects=("hertz",)), tmp_path))
    assert assembly.bed_info["periodic"] and len(assembly.walls) == 1        # the floor alone


def test_a_random_bed_too_narrow_names_its_footprint(tmp_path, capsys):
    raw = {"simulation": {"dt": "auto", "end_time": 1e-7, "effects": ["hertz"]},
           "bed": {"kind": "random", "periodic": True, "footprint": [2e-4, 2e-4], "n": 90, "material": "bronze",
                   "settle": False}}
    message = _run(raw, tmp_path, capsys)
    assert "bed.footprint = [0.0002, 0.0002]" in message and "periodic sides need" in message


def test_side_walls_are_refused(tmp_path, capsys):
    raw = raw_scene(_two_spheres(tmp_path, 4e-4).name, effects=("hertz",))
    raw["bed"]["side_walls"] = True
    message = _run(raw, tmp_path, capsys)
    assert "bed.side_walls = true" in message and "periodic" in message


@pytest.mark.parametrize("normal", [[1.0, 0.0, 0.0], [0.0, 0.6, 0.8]])
def test_walls_that_are_not_horizontal_are_refused(normal, tmp_path, capsys):
    raw = raw_scene(_two_spheres(tmp_path, 4e-4).name, effects=("hertz",))
    raw["walls"] = [{"point": [0.0, 0.0, 0.0], "normal": normal, "material": "bronze"}]
    message = _run(raw, tmp_path, capsys)
    assert "walls[0].normal" in message and "[0, 0, 1]" in message
