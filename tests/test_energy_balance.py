"""The summary's energy closes: initial = final + dissipated (plastic + friction)."""

from builders import lattice_impact, write_scene

SCENE = lattice_impact(n=10, speed=1.0, end_time=1.5e-6)


def test_lattice_impact_all_effects_energy_closes(tmp_path, taichi_runtime):
    from taichi_dem import Simulation, load_scene

    path = write_scene(tmp_path / "scene.toml", SCENE)
    s = Simulation(load_scene(path, ["bed.settle=false"])).run()
    assert s["n_particles"] == 1001
    e = s["energy"]
    assert e["parts_final"]["dissipated_plastic"] > 0.3 * e["initial"]    # the impact was plastic
    assert e["parts_final"]["dissipated_friction"] > 0.0
    assert abs(e["initial"] - e["final"] - e["dissipated"]) < 5e-3 * e["initial"]
