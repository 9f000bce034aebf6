"""The summary's energy closes: initial = final + dissipated (plastic + friction)."""

import textwrap

import pytest

SCENE = """
[simulation]
dt = "auto"
end_time = 1.5e-6
effects = ["hertz", "gravity", "plasticity", "adhesion", "friction"]

[bed]
kind = "cubic_lattice"
nx = 10
ny = 10
nz = 10
diameter = 54e-6
material = "bronze"

[impact]
speed = 1.0
diameter = 54e-6
material = "bronze"
offset = [27e-6, 27e-6]
height = 1e-7
"""


def test_lattice_impact_all_effects_energy_closes(tmp_path, taichi_runtime):
    from taichi_dem import Simulation, load_scene

    path = tmp_path / "scene.toml"
    path.write_text(textwrap.dedent(SCENE))
    s = Simulation(load_scene(path, ["bed.settle=false"])).run()
    assert s["n_particles"] == 1001
    e = s["energy"]
    assert e["parts_final"]["dissipated_plastic"] > 0.3 * e["initial"]    # the impact was plastic
    assert e["parts_final"]["dissipated_friction"] > 0.0
    assert abs(e["initial"] - e["final"] - e["dissipated"]) < 5e-3 * e["initial"]
