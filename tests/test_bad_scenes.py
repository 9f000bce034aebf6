"""Bad input: exit 2, a one-line message naming the key, and nothing written."""

import textwrap

import pytest

from taichi_dem import cli

BASE = """
[simulation]
dt = "auto"
end_time = 1e-7
effects = ["hertz"]

[[particles]]
name = "a"
position = [0.0, 0.0, 1e-4]
velocity = [0.0, 0.0, -0.2]
diameter = 5.5e-5
material = "bronze"
"""

CASES = [
    # (description, scene text or extra text, --set overrides, words the message must contain)
    ("unknown effect", BASE.replace('["hertz"]', '["hertz", "magnetism"]'), [],
     ["'magnetism'", "simulation.effects", "valid:", "gravity"]),
    ("unknown key", BASE + "\n[output]\ntrack_evry = 3\n", [], ["output.track_evry", "valid:"]),
    ("unknown section", BASE + "\n[physics]\nx = 1\n", [], ["'physics'", "valid:"]),
    ("wrong type", BASE.replace('end_time = 1e-7', 'end_time = "long"'), [], ["simulation.end_time", "'long'"]),
    ("negative size", BASE.replace("diameter = 5.5e-5", "diameter = -5.5e-5"), [],
     ["particles[0].diameter", "-5.5e-05", "positive"]),
    ("unknown material", BASE.replace('material = "bronze"', 'material = "unobtainium"'), [],
     ["'unobtainium'", "particles[0].material", "bronze"]),
    ("bad integrator", BASE, ["simulation.integrator=rk4"], ["simulation.integrator", "'rk4'", "velocity_verlet"]),
    ("effect needs property", BASE + "\n[materials.soft]\ndensity = 1000.0\nyoungs_modulus = 1e9\n"
     "poisson_ratio = 0.3\n", ["simulation.effects=['hertz','plasticity']", "particles.0.material=soft"],
     ["materials.soft.yield_stress", "plasticity"]),
    ("effect needs effect", BASE, ["simulation.effects=['plasticity']"], ["'plasticity'", "'hertz'"]),
    ("unstable dt", BASE, ["simulation.dt=1e-6"], ["simulation.dt", "1e-06", "stability bound"]),
    ("not toml", "[simulation\n", [], ["not valid TOML"]),
]

OVERLAP = BASE + """
[[particles]]
name = "b"
position = [0.0, 0.0, 1e-4]
diameter = 5.5e-5
material = "bronze"
"""

WALL = BASE.replace("position = [0.0, 0.0, 1e-4]", "position = [0.0, 0.0, 1e-5]") + """
[[walls]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
material = "bronze"
"""

CASES += [
    ("coincident centres", OVERLAP, [], ["particle 0 ('a')", "particle 1 ('b')", "max_overlap_ratio"]),
    ("overlapping wall", WALL, [], ["walls[0]", "particle 0 ('a')"]),
]


@pytest.mark.parametrize("description,text,overrides,words", CASES, ids=[c[0] for c in CASES])
def test_bad_scene_exit_2(description, text, overrides, words, tmp_path, capsys, taichi_runtime):
    path = tmp_path / "scene.toml"
    path.write_text(textwrap.dedent(text))
    out = tmp_path / "out"
    argv = ["run", str(path), "--out", str(out), "--quiet"]
    for o in overrides:
        argv += ["--set", o]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    message = [line for line in err if line.startswith("error:")]
    assert len(message) == 1, err
    for word in words:
        assert word in message[0], (word, message[0])
    assert "Traceback" not in "\n".join(err)
    assert not out.exists()


def test_good_scene_exit_0(tmp_path, capsys, taichi_runtime):
    path = tmp_path / "scene.toml"
    path.write_text(BASE)
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert (tmp_path / "out" / "summary.json").exists()
    assert (tmp_path / "out" / "tracks.csv").read_text().startswith("time,name,x,y,z,vx,vy,vz,n_contacts,max_overlap")
