"""`taichi-dem run` as a user meets it: the last line's story, provenance in summary.json, the thermo
series, file modes, used and unwritable folders, export of the final state, resume of a finished run,
Ctrl-C and a failing disk."""

import contextlib
import csv
import dataclasses
import io
import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from builders import lattice_impact, write_scene
from taichi_dem import cli

THERMO_COLUMNS = ["step", "time", "kinetic", "rotational", "elastic", "adhesion", "gravity", "dissipated_plastic",
                  "dissipated_friction", "total", "dissipated", "drift", "contacts", "coordination",
                  "max_overlap_ratio", "kinetic_bed", "kinetic_incident"]
UMASK = 0o027


def _run(argv):
    """cli.main in this process: (exit status, stderr text)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        status = cli.main(argv)
    return status, err.getvalue()


def _scene(folder, **output):
    return write_scene(folder / "scene.toml", lattice_impact(
        end_time=3e-6, effects=("hertz", "plasticity"), simulation={"neighbour_capacity": 16},
        bed={"settle": False}, output={"track_every": 10, **output}))


def _tiny(folder, end_time=4e-7):
    return write_scene(folder / "tiny.toml", lattice_impact(
        n=2, end_time=end_time, effects=("hertz",), simulation={"neighbour_capacity": 8, "stop_when_decided": False},
        bed={"settle": False}, guards={"check_every": 50}))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, taichi_runtime):
    folder = tmp_path_factory.mktemp("run")
    scene = _scene(folder, frames_every=1000)
    out = folder / "out"
    old = os.umask(UMASK)
    try:
        status, err = _run(["run", str(scene), "--out", str(out), "--checkpoint-every", "400"])
    finally:
        os.umask(old)
    assert status == 0, err
    return out, err, json.loads((out / "summary.json").read_text())


def test_last_line_tells_outcome_and_times(run_dir):
    out, err, summary = run_dir
    last = err.strip().splitlines()[-1]
    outcome = summary["outcome"]
    if not outcome["decided"]:
        assert "undecided" in last
    elif outcome["incident"]["stuck"]:
        assert "stuck" in last
    else:
        assert "rebound at" in last and f"{outcome['incident']['rebound_speed']:.4g} m/s" in last
    if outcome["decided"]:
        assert f"ejected {outcome['ejected_count']}" in last
    for words in ("set-up and compilation", "bed preparation", "stepping", "total"):
        assert words in last
    assert "\r" not in err                      # stderr is no terminal: plain lines, no redrawing
    assert "up to t = " in err                  # the header announces the end time


def test_summary_provenance(run_dir, capsys):
    from taichi_dem.scene import scene_from_dict

    out, _, summary = run_dir
    with pytest.raises(SystemExit):
        cli.main(["--version"])
    version = capsys.readouterr().out.strip()
    prov = summary["provenance"]
    assert prov["taichi_dem"] == version
    for key in ("git_commit", "taichi", "numpy", "python", "date", "host", "command_line"):
        assert key in prov
    assert prov["taichi"] and prov["numpy"] and prov["python"] and prov["date"] and prov["host"]
    assert isinstance(summary["threads"], int) and summary["threads"] >= 1      # what Taichi uses, not null
    assert prov["threads"] == summary["threads"] and prov["threads_requested"] is None
    resolved = summary["scene_resolved"]
    assert resolved["output"]["thermo_every"] is None and resolved["guards"]["check_every"] == 1000
    assert resolved["simulation"]["integrator"] == "velocity_verlet"            # a default, filled in
    assert resolved["materials"]["bronze"]["density"] > 0
    assert resolved["bed"]["nx"] == 3
    # the run repeats from its summary alone: the scene it stores is the scene that ran
    again = scene_from_dict(prov["scene_raw"], source=prov["scene_source"], base_dir=prov["scene_base_dir"])
    from taichi_dem.io.provenance import resolved_scene

    assert json.loads(json.dumps(resolved_scene(again))) == resolved


def test_files_follow_the_umask(run_dir):
    out, _, _ = run_dir
    names = ("summary.json", "tracks.csv", "energy.csv", "ejected_tracks.csv", "checkpoint.npz", "final.npz",
             "frames.pvd",
             "frames/walls.vtu", "frames/contacts_000000000.vtu", "frames/frame_000000000.vtu")
    for name in names:
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o666 & ~UMASK, name
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]     # no leftover temporary or part files


def test_energy_csv_columns_and_balance(run_dir):
    out, _, summary = run_dir
    with open(out / "energy.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == THERMO_COLUMNS
    table = np.array(rows[1:], dtype=float)
    col = {name: table[:, k] for k, name in enumerate(THERMO_COLUMNS)}
    assert col["step"][0] == 0 and col["step"][-1] == summary["steps"]
    assert list(col["step"][1:-1] % 1000) == [0] * (len(table) - 2)        # every guards.check_every steps
    last = {name: col[name][-1] for name in THERMO_COLUMNS}
    energy = summary["energy"]
    for part, value in energy["parts_final"].items():
        assert last[part] == value, part
    assert last["total"] == energy["final"] and last["drift"] == energy["drift"]
    assert last["max_overlap_ratio"] == summary["max_overlap_ratio"]
    # the balance, recomputed from the rows themselves
    stored = ("kinetic", "rotational", "elastic", "adhesion", "gravity")
    lost = ("dissipated_plastic", "dissipated_friction")
    total = sum(col[p] for p in stored)
    np.testing.assert_allclose(col["total"], total, rtol=1e-12, atol=0)
    scale = col["kinetic"][0] + col["rotational"][0] + abs(col["elastic"][0]) + abs(col["adhesion"][0])
    drift = (total + sum(col[p] for p in lost) - total[0] - sum(col[p][0] for p in lost)) / scale
    np.testing.assert_allclose(col["drift"], drift, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(last["dissipated"], energy["dissipated"], rtol=1e-12)
    # kinetic energy of the bed and the incident from the tracked incident's final velocity
    incident = summary["tracked"]["incident"]
    density = summary["scene_resolved"]["materials"]["bronze"]["density"]
    mass = np.pi / 6 * 54e-6 ** 3 * density
    np.testing.assert_allclose(last["kinetic_incident"], 0.5 * mass * np.sum(np.square(incident["final_velocity"])),
                               rtol=1e-9)
    np.testing.assert_allclose(last["kinetic_bed"] + last["kinetic_incident"], last["kinetic"], rtol=1e-9)
    assert col["coordination"][0] > 0 and col["contacts"][0] >= 1


def test_checkpoint_holds_state_not_history(run_dir):
    from taichi_dem.io import checkpoint

    out, _, summary = run_dir
    arrays, meta = checkpoint.load(out)
    assert "track_rows" not in meta
    tracks = (out / "tracks.csv").read_bytes()
    assert 0 < meta["series"]["tracks"] < len(tracks)
    assert tracks[:meta["series"]["tracks"]].endswith(b"\n")
    assert int(arrays["step"]) == summary["steps"] // 400 * 400


def test_used_folder_is_refused(run_dir, tmp_path):
    out, _, _ = run_dir
    before = (out / "summary.json").read_bytes()
    status, err = _run(["run", str(_scene(tmp_path)), "--out", str(out)])
    assert status == 2
    line = err.strip().splitlines()[-1]
    assert line.startswith("error: --out") and "another run's files" in line and "--overwrite" in line
    assert (out / "summary.json").read_bytes() == before


def test_export_writes_the_final_state_and_says_its_step(run_dir, tmp_path, capsys):
    import meshio

    out, _, summary = run_dir
    assert cli.main(["export", str(out), str(tmp_path / "state.vtu")]) == 0
    said = capsys.readouterr().out
    assert f"the final state, step {summary['steps']:,}" in said
    mesh = meshio.read(tmp_path / "state.vtu")
    index = summary["tracked"]["incident"]["index"]
    np.testing.assert_array_equal(mesh.points[index], summary["tracked"]["incident"]["final_position"])


def test_resume_of_a_finished_run_says_so(run_dir):
    out, _, _ = run_dir
    status, err = _run(["run", "--resume", str(out)])
    assert status == 2
    assert "is finished" in err and "nothing to resume" in err


def test_unwritable_output_is_refused_before_running(tmp_path):
    scene = _tiny(tmp_path)
    target = tmp_path / "file"
    target.write_text("x")
    status, err = _run(["run", str(scene), "--out", str(target)])
    assert status == 2 and "is a file" in err and "'" + str(target) + "'" in err
    status, err = _run(["run", str(scene), "--out", str(target / "below")])
    assert status == 2 and "is a file" in err
    if os.geteuid() != 0:           # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        status, err = _run(["run", str(scene), "--out", str(locked / "run")])
        assert status == 2 and "not writable" in err


def test_overwrite_clears_without_following_links(tmp_path, taichi_runtime):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.vtu").write_text("precious")
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    (out / "notes.txt").write_text("mine")
    (out / "frames").symlink_to(outside, target_is_directory=True)
    status, err = _run(["run", str(_tiny(tmp_path)), "--out", str(out), "--overwrite", "--quiet",
                        "--set", "output.thermo_every=0"])
    assert status == 0, err
    assert err == ""                                       # --quiet: nothing but errors
    assert (outside / "keep.vtu").read_text() == "precious"
    assert not (out / "frames").exists() and (out / "notes.txt").read_text() == "mine"
    assert not (out / "energy.csv").exists()              # output.thermo_every = 0: no thermo series
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


def test_thermo_every_is_checked(tmp_path):
    status, err = _run(["run", str(_tiny(tmp_path)), "--out", str(tmp_path / "r"), "--set",
                        "output.thermo_every=-5"])
    assert status == 2 and "output.thermo_every = -5" in err and not (tmp_path / "r").exists()


def test_ctrl_c_says_how_to_resume(tmp_path, monkeypatch, taichi_runtime):
    from taichi_dem.run import recorder

    original = recorder.Recorder.write_checkpoint

    def interrupted(self, path=None):
        original(self, path)
        raise KeyboardInterrupt

    monkeypatch.setattr(recorder.Recorder, "write_checkpoint", interrupted)
    out = tmp_path / "run"
    status, err = _run(["run", str(_tiny(tmp_path, end_time=1e-6)), "--out", str(out), "--checkpoint-every", "100",
                        "--quiet"])
    assert status == 130
    line = err.strip().splitlines()[-1]
    assert "interrupted" in line and f"taichi-dem run --resume {out}" in line and "step 100" in line


def test_failed_write_at_the_end_keeps_the_results(tmp_path, monkeypatch, taichi_runtime):
    from taichi_dem.run import recorder

    def full_disk(out_dir, summary):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(recorder, "write_summary", full_disk)
    status, err = _run(["run", str(_tiny(tmp_path)), "--out", str(tmp_path / "run"), "--quiet"])
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: cannot write the results") and "No space left" in lines[0]
    fallback = Path(lines[0].split("written to '")[1].split("'")[0])
    summary = json.loads((fallback / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert (fallback / "tracks.csv").read_text().startswith("time,name,")
    assert (fallback / "final.npz").is_file()


def test_resolved_scene_lists_every_output_key():
    from taichi_dem.io.provenance import resolved_scene
    from taichi_dem.scene import scene_from_dict
    from taichi_dem.scene.parse import OutputSpec

    resolved = resolved_scene(scene_from_dict(lattice_impact()))
    assert set(resolved["output"]) == {f.name for f in dataclasses.fields(OutputSpec)}


def test_frames_hold_the_contact_network_and_the_walls(run_dir):
    import meshio

    out, _, summary = run_dir
    # a touching 3 x 3 x 3 lattice: 3 directions x 9 rows x 2 neighbours = 54 pairs, 9 spheres on the floor
    contacts = meshio.read(out / "frames" / "contacts_000000000.vtu")
    assert contacts.cells[0].type == "line" and len(contacts.cells[0].data) == 54
    for key in ("overlap", "overlap_ratio", "hertz_force"):
        assert key in contacts.cell_data
    with open(out / "energy.csv") as f:
        first = dict(zip(THERMO_COLUMNS, list(csv.reader(f))[1]))
    assert int(first["contacts"]) == 54 + 9
    walls = meshio.read(out / "frames" / "walls.vtu")
    assert walls.cells[0].type == "quad" and len(walls.cells[0].data) == 1
    np.testing.assert_allclose(walls.cell_data["normal"][0][0], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(walls.points[:, 2], 0.0, atol=1e-12)
    index = (out / "frames.pvd").read_text()
    assert 'part="1" file="frames/contacts_000000000.vtu"' in index and 'part="2" file="frames/walls.vtu"' in index


def test_ejected_tracks_follow_every_particle_that_left_the_bed(tmp_path, taichi_runtime):
    import types

    from taichi_dem.run.recorder import ejected_rows

    # a sphere on the floor, hit head-on without gravity: the incident rebounds and the sphere follows it out
    scene = write_scene(tmp_path / "one.toml", lattice_impact(
        n=1, end_time=5e-4, speed=1.0, offset=(0.0, 0.0), effects=("hertz",), bed={"settle": False},
        guards={"check_every": 2000}))
    out = tmp_path / "run"
    status, err = _run(["run", str(scene), "--out", str(out), "--quiet"])
    assert status == 0, err
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "ejected_tracks.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time", "name", "x", "y", "z", "vx", "vy", "vz", "n_contacts", "max_overlap"]
    ejected = [e for e in summary["outcome"]["ejected"] if e["name"] != "incident"]
    assert [e["index"] for e in ejected] == [0] and {r[1] for r in rows[1:]} == {"particle 0"}
    last = rows[-1]
    assert float(last[0]) == pytest.approx(summary["simulated_time"], rel=1e-12) and float(last[7]) > 0.0

    class Field:
        def __init__(self, value):
            self.value = np.asarray(value)

        def to_numpy(self):
            return self.value

    # bed particle 1 was counted as ejected, the tracked incident (0) too: only 1 gets rows
    state = types.SimpleNamespace(position=Field([[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0]]),
                                  velocity=Field([[0, 0, 1.0], [0, 0, 0.5], [0, 0, 0.0]]),
                                  n_contacts=Field([0, 0, 2]), max_overlap=Field([1e-7, 2e-7, 0.0]))
    sim = types.SimpleNamespace(counter=types.SimpleNamespace(ejected={0: {}, 1: {}}), tracked_names=["incident"],
                                assembly=types.SimpleNamespace(names={"incident": 0}), engine=types.SimpleNamespace(
                                    state=state), steps_done=400, dt=1e-9, path_positions=state.position.to_numpy)
    assert ejected_rows(sim) == [(400 * 1e-9, "particle 1", 0.0, 0.0, 2.0, 0.0, 0.0, 0.5, 0, 2e-7)]
