"""Sweeps: grid expansion and run ids, results table, failures recorded, bad input refused, resume.

The runs are real `taichi-dem run` subprocesses (~3 s each for import and cached kernels) on a
sphere hitting a wall, a ~150-step scene.
"""

import csv
import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
import types

import pytest

from taichi_dem import cli
from taichi_dem.studies import sweep
from taichi_dem.errors import SceneError
from taichi_dem.io.output import atomic_write_text
from builders import BRONZE_FLOOR_TOML

SCENE = """
[simulation]
dt = "auto"
end_time = 4e-7
effects = ["hertz", "plasticity"]

[[particles]]
name = "incident"
position = [0.0, 0.0, 2.76e-5]
velocity = [0.0, 0.0, -0.5]
diameter = 5.5e-5
material = "bronze"

""" + BRONZE_FLOOR_TOML

# Two runs that finish and two that fail (dt above the stability bound) once they start.
FOUR_RUNS = """
scene = "wall.toml"
[set]
"simulation.end_time" = 3e-7
[grid]
"particles.0.velocity" = [[0.0, 0.0, -0.5], [0.0, 0.0, -0.3]]
"simulation.dt" = ["auto", 1e-6]
"""

GRID_KEYS = ["particles.0.velocity", "simulation.dt"]
COMPARED = [*GRID_KEYS, *(c for c in sweep.RESULT_COLUMNS if c != "wall_time_s")]


def write_sweep(folder, text, scene=SCENE):
    (folder / "wall.toml").write_text(scene)
    path = folder / "sweep.toml"
    path.write_text(textwrap.dedent(text))
    return path


def sweep_command(path, out, *options):
    return [sys.executable, "-m", "taichi_dem.cli", "sweep", str(path), "--out", str(out), "--quiet", *options]


def read_rows(out):
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def compared(rows):
    return [{column: row[column] for column in COMPARED} for row in rows]


def summaries(out):
    return sorted((out / "runs").glob("*/summary.json"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The four-run sweep, uninterrupted, two runs at a time."""
    folder = tmp_path_factory.mktemp("reference")
    path = write_sweep(folder, FOUR_RUNS)
    out = folder / "out"
    done = subprocess.run(sweep_command(path, out, "--workers", "2"), capture_output=True, text=True, timeout=120)
    # the two unstable-dt points fail by design: exit 1, after the complete table, saying how many
    assert done.returncode == 1, done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith("error: 2 of 4 runs failed")
    return out


# ----------------------------------------------------------------------------- the sweep file

@pytest.mark.parametrize("value", [0.2, 1.3e-05, -7e-06, 3, True, "bronze", 'say "hi"', [0.0, 1.3e-5],
                                   [[1, 2], ["a"]], {"density": 8800.0, "name": "x"}, float("inf")])
def test_toml_text_reads_back_equal(value):
    assert tomllib.loads(f"v = {sweep.toml_text(value)}")["v"] == value


def test_grid_is_the_product_in_file_order_last_key_fastest(tmp_path):
    path = write_sweep(tmp_path, """
        scene = "wall.toml"
        [set]
        "simulation.end_time" = 2e-7
        [grid]
        "impact.speed" = [0.2, 0.6, 1.2]
        "impact.offset" = [[0.0, 0.0], [1.3e-5, -7e-6]]
        "bed.seed" = [1, 2]
        """)
    points = sweep.expand_grid(sweep.load_sweep(path))
    assert len(points) == 12
    assert [dict(p.values)["bed.seed"] for p in points[:4]] == [1, 2, 1, 2]
    assert [dict(p.values)["impact.offset"] for p in points[:4]] == [[0.0, 0.0]] * 2 + [[1.3e-5, -7e-6]] * 2
    assert [dict(p.values)["impact.speed"] for p in points[::4]] == [0.2, 0.6, 1.2]
    assert points[5].overrides == ("simulation.end_time=2e-07", "impact.speed=0.6",
                                   "impact.offset=[0.0, 0.0]", "bed.seed=2")


def test_run_ids_are_stable_unique_and_ordered(tmp_path):
    path = write_sweep(tmp_path, FOUR_RUNS)
    ids = [p.run_id for p in sweep.expand_grid(sweep.load_sweep(path))]
    assert ids == [p.run_id for p in sweep.expand_grid(sweep.load_sweep(path))]
    assert len(set(ids)) == 4 and ids == sorted(ids)
    assert [i.split("-")[0] for i in ids] == ["0000", "0001", "0002", "0003"]
    edited = write_sweep(tmp_path, FOUR_RUNS.replace("-0.3", "-0.4"))
    assert [p.run_id for p in sweep.expand_grid(sweep.load_sweep(edited))][:2] == ids[:2]
    assert [p.run_id for p in sweep.expand_grid(sweep.load_sweep(edited))][2:] != ids[2:]


def test_bare_dotted_keys_read_like_quoted_ones(tmp_path):
    quoted = sweep.load_sweep(write_sweep(tmp_path, FOUR_RUNS))
    bare = sweep.load_sweep(write_sweep(tmp_path, """
        scene = "wall.toml"
        set.simulation.end_time = 3e-7
        [grid]
        particles.0.velocity = [[0.0, 0.0, -0.5], [0.0, 0.0, -0.3]]
        simulation.dt = ["auto", 1e-6]
        """))
    assert bare.grid == quoted.grid and bare.fixed == quoted.fixed


@pytest.mark.parametrize("text, words", [
    ('scene = "wall.toml"\n', ["no [grid]"]),
    ('scene = "wall.toml"\n[grid]\n"impact.speed" = 0.2\n', ["'impact.speed'", "0.2", "[0.2]"]),
    ('scene = "wall.toml"\n[grid]\n"impact.speed" = []\n', ["'impact.speed'", "non-empty list"]),
    ('scene = "wall.toml"\nscenes = 1\n[grid]\n"a.b" = [1]\n', ["'scenes'", "valid: scene, set, grid"]),
    ('[grid]\n"a.b" = [1]\n', ["scene = None", "scene file's path"]),
    ('scene = "nowhere.toml"\n[grid]\n"a.b" = [1]\n', ["'nowhere.toml'", "cannot read"]),
    ('scene = "wall.toml"\n[set]\n"a.b" = 1\n[grid]\n"a.b" = [1]\n', ["'a.b'", "[set] and [grid]"]),
    ('scene = "wall.toml"\n[grid\n', ["not valid TOML"]),
])
def test_bad_sweep_files_name_the_key(tmp_path, text, words):
    with pytest.raises(SceneError) as error:
        sweep.load_sweep(write_sweep(tmp_path, text))
    for word in words:
        assert word in str(error.value)


def test_bad_grid_key_is_refused_before_any_run(tmp_path, capsys):
    path = write_sweep(tmp_path, FOUR_RUNS.replace("simulation.dt", "simulation.dtt"))
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("error: ") and "\n" not in message
    assert "'simulation.dtt'" in message and "valid:" in message
    assert not out.exists()


def test_a_different_sweep_is_not_resumed_into_the_same_folder(tmp_path, capsys):
    out = tmp_path / "out"
    other = sweep.definition(sweep.load_sweep(write_sweep(tmp_path, FOUR_RUNS.replace("-0.3", "-0.4"))), 1)
    atomic_write_text(out / sweep.DEFINITION, json.dumps(other))
    path = write_sweep(tmp_path, FOUR_RUNS)
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    assert "holds a different sweep (grid changed)" in capsys.readouterr().err
    assert not (out / "runs").exists()


def test_cluster_without_distributed_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` fail
    path = write_sweep(tmp_path, FOUR_RUNS)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--scheduler", "tcp://127.0.0.1:8786"]) == 2
    assert "pip install -e '.[cluster]' in the clone" in capsys.readouterr().err
    assert not out.exists()


# ----------------------------------------------------------------------------- reading a run

def test_results_of_ok_tripped_and_crashed_runs(tmp_path):
    ok = {"status": "ok", "wall_time_s": 2.5,
          "outcome": {"ejected_count": 1, "incident": {"stuck": False, "rebound_speed": 0.12, "restitution": 0.2}}}
    assert sweep.result_from_summary(ok) == sweep.RunResult("ok", 1, False, 0.12, 2.5, "")
    assert sweep.result_from_summary({"status": "ok", "wall_time_s": 1.0}) == sweep.RunResult("ok", wall_time_s=1.0)
    tripped = {"status": "tripped", "wall_time_s": 1.0, "outcome": ok["outcome"],
               "trip": {"message": "guard tripped at step 40: particle 0 moved 0.3 R in one step"}}
    assert sweep.result_from_summary(tripped) == sweep.RunResult(
        "failed", wall_time_s=1.0, error="guard tripped at step 40: particle 0 moved 0.3 R in one step")
    log = "[Taichi] version 1.7.4\nerror: first\nerror: simulation.dt = 1e-06 s is too large\n"
    assert sweep.error_from_log(log, 2, "0001-ab") == "simulation.dt = 1e-06 s is too large"
    assert sweep.error_from_log("Traceback ...\n", 1, "0001-ab") == \
        "exit status 1 and no summary.json; see runs/0001-ab/run.log"
    assert "SIGKILL" in sweep.error_from_log("", -9, "0001-ab")


# ----------------------------------------------------------------------------- real sweeps

def test_four_runs_give_four_rows(reference):
    rows = read_rows(reference)
    assert list(rows[0]) == [*GRID_KEYS, *sweep.RESULT_COLUMNS]
    assert [row["particles.0.velocity"] for row in rows] == ["[0.0, 0.0, -0.5]"] * 2 + ["[0.0, 0.0, -0.3]"] * 2
    assert [row["simulation.dt"] for row in rows] == ["auto", "1e-06"] * 2
    assert [row["status"] for row in rows] == ["ok", "failed"] * 2
    assert [row["run_id"] for row in rows[::2]] == [path.parent.name for path in summaries(reference)]
    assert all(float(row["wall_time_s"]) > 0 and row["error"] == "" for row in rows[::2])
    # The failed runs' own one-line message; the sweep went on past them.
    assert all(row["error"].startswith("simulation.dt = 1e-06 s is above the stability bound") for row in rows[1::2])
    speeds = [json.loads(path.read_text())["tracked"]["incident"]["final_velocity"][2] for path in summaries(reference)]
    assert speeds[0] != speeds[1]


def test_points_the_scene_refuses_are_failed_without_running(tmp_path):
    path = write_sweep(tmp_path, """
        scene = "wall.toml"
        [grid]
        "particles.0.diameter" = [5.5e-5, -5.5e-5]
        "simulation.dt" = ["auto", 1e-6]
        """)
    loaded = sweep.load_sweep(path)
    points = sweep.expand_grid(loaded)
    refused = sweep.refused_points(loaded, points)
    assert sorted(refused) == [p.run_id for p in points[2:]]
    assert set(refused.values()) == {"particles[0].diameter = -5.5e-05 must be positive: give a value above 0 (SI units)"}
    # The unstable dt is the run's to refuse (it needs the contact time), so that point still runs.
    assert points[1].run_id not in refused


@pytest.mark.slow      # 15-20 s; a killed run's resume is in the default run (tests/faults/test_kill_resume.py)
def test_killed_sweep_resumes_to_the_same_table(tmp_path, reference):
    path = write_sweep(tmp_path, FOUR_RUNS)
    out = tmp_path / "out"
    command = sweep_command(path, out, "--workers", "1")
    process = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not summaries(out) and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    finished = {p: p.stat().st_mtime_ns for p in summaries(out)}
    assert len(finished) == 1
    # What a run killed mid-way leaves behind: a folder with partial output and no summary.
    unfinished = out / "runs" / read_rows(reference)[2]["run_id"]
    unfinished.mkdir(parents=True, exist_ok=True)
    (unfinished / "tracks.csv").write_text("time,name\n0.0,incid")

    done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stderr            # the unstable-dt points fail by design
    assert compared(read_rows(out)) == compared(read_rows(reference))
    assert {p: p.stat().st_mtime_ns for p in finished} == finished
    assert (unfinished / "summary.json").exists() and "incid\n" not in (unfinished / "tracks.csv").read_text()
    # Each run's own result, not just the table, is independent of how the runs were scheduled.
    for ours, theirs in zip(summaries(out), summaries(reference)):
        assert json.loads(ours.read_text())["tracked"] == json.loads(theirs.read_text())["tracked"]


def test_dask_engine_runs_the_same_subprocess(tmp_path, reference, monkeypatch):
    """A stand-in for distributed that runs each task in place: the sweep's side of the protocol."""
    submitted = []

    class Future:
        def __init__(self, value):
            self.value = value

        def result(self):
            return self.value

    class Client:
        def __init__(self, address):
            assert address == "tcp://scheduler:8786"

        def submit(self, function, *args, pure=True):
            assert pure is False
            submitted.append(args[0])
            return Future(function(*args))

        def cancel(self, futures):
            pass

        def close(self):
            pass

    fake = types.SimpleNamespace(Client=Client, as_completed=iter)
    monkeypatch.setitem(sys.modules, "distributed", fake)
    path = write_sweep(tmp_path, FOUR_RUNS.replace("[[0.0, 0.0, -0.5], [0.0, 0.0, -0.3]]", "[[0.0, 0.0, -0.5]]")
                       .replace('["auto", 1e-6]', '["auto"]'))
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet", "--scheduler", "tcp://scheduler:8786"]) == 0
    assert [task.threads for task in submitted] == [1]
    assert compared(read_rows(out)) == compared(read_rows(reference)[:1])


# ----------------------------------------------------------------------------- linked grid keys

LINKED = """
    scene = "wall.toml"
    [set]
    "simulation.end_time" = 3e-7
    [grid]
    "particles.0.velocity, particles.0.diameter" = [[[0.0, 0.0, -0.5], 5.5e-5], [[0.0, 0.0, -0.3], 4e-5]]
    "simulation.dt" = ["auto", 1e-6]
    """


def test_linked_keys_are_one_axis_of_the_product(tmp_path):
    loaded = sweep.load_sweep(write_sweep(tmp_path, LINKED))
    points = sweep.expand_grid(loaded)
    assert loaded.keys == ["particles.0.velocity", "particles.0.diameter", "simulation.dt"]
    assert [dict(p.values)["particles.0.diameter"] for p in points] == [5.5e-5, 5.5e-5, 4e-5, 4e-5]
    assert [dict(p.values)["particles.0.velocity"][2] for p in points] == [-0.5, -0.5, -0.3, -0.3]
    assert [dict(p.values)["simulation.dt"] for p in points] == ["auto", 1e-6] * 2
    overrides = ("simulation.end_time=3e-07", "particles.0.velocity=[0.0, 0.0, -0.3]",
                 "particles.0.diameter=4e-05", 'simulation.dt="auto"')
    assert points[2].overrides == overrides
    # the id: the grid position and the first 8 hex digits of the SHA-256 of the overrides, one a line
    digest = hashlib.sha256("\n".join(overrides).encode()).hexdigest()[:8]
    assert points[2].run_id == f"0002-{digest}"
    # the spaces around the comma are not part of the key: the same sweep
    tight = sweep.load_sweep(write_sweep(tmp_path, LINKED.replace("velocity, particles", "velocity,particles")))
    assert sweep.definition(tight, 1) == sweep.definition(loaded, 1)
    assert [p.run_id for p in sweep.expand_grid(tight)] == [p.run_id for p in points]


def test_linked_keys_resume_and_refuse_like_single_ones(tmp_path):
    out = tmp_path / "out"
    stored = sweep.definition(sweep.load_sweep(write_sweep(tmp_path, LINKED)), 1)
    atomic_write_text(out / sweep.DEFINITION, json.dumps(stored))
    sweep.check_out_dir(out, stored)
    grown = LINKED.replace("4e-5]]", "4e-5], [[0.0, 0.0, -0.2], 3e-5]]")
    sweep.check_out_dir(out, sweep.definition(sweep.load_sweep(write_sweep(tmp_path, grown)), 1))
    changed = LINKED.replace("4e-5]]", "3e-5]]")
    with pytest.raises(SceneError, match=r"holds a different sweep \(grid changed\)"):
        sweep.check_out_dir(out, sweep.definition(sweep.load_sweep(write_sweep(tmp_path, changed)), 1))


def test_linked_keys_give_one_results_column_each(tmp_path):
    class FinishedRuns:
        def results(self, tasks):
            for task in tasks:
                os.makedirs(task.run_dir)
                atomic_write_text(os.path.join(task.run_dir, sweep.SUMMARY), '{"status": "ok", "wall_time_s": 1.0}')
                yield task, sweep.read_result(sweep.Path(task.run_dir), task.run_id)

    loaded = sweep.load_sweep(write_sweep(tmp_path, LINKED))
    points = sweep.expand_grid(loaded)
    sweep.run_sweep(loaded, points, {}, tmp_path / "out", FinishedRuns(), threads=1, progress=False)
    rows = read_rows(tmp_path / "out")
    assert list(rows[0]) == ["particles.0.velocity", "particles.0.diameter", "simulation.dt", *sweep.RESULT_COLUMNS]
    assert [(r["particles.0.velocity"], r["particles.0.diameter"]) for r in rows[1:3]] == [
        ("[0.0, 0.0, -0.5]", "5.5e-05"), ("[0.0, 0.0, -0.3]", "4e-05")]
    assert [r["run_id"] for r in rows] == [p.run_id for p in points]


@pytest.mark.parametrize("value, quoted", [("0.5", "0.5"), ("[[0.0, 0.0, -0.5]]", "[[0.0, 0.0, -0.5]]"),
                                           ('"fast"', '"fast"')])
def test_a_malformed_linked_value_is_a_one_line_error(tmp_path, capsys, value, quoted):
    path = write_sweep(tmp_path, LINKED.replace("[[[0.0, 0.0, -0.5], 5.5e-5],", f"[{value},"))
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("error: ") and "\n" not in message
    assert "'particles.0.velocity,particles.0.diameter'" in message and f"value {quoted} " in message
    assert "list of 2 values, one per key" in message
    assert not out.exists()


@pytest.mark.parametrize("grid, words", [
    ('"a.b,,c.d" = [[1, 2]]', ["'a.b,,c.d'", "empty key"]),
    ('"a.b,a.b" = [[1, 2]]', ["'a.b,a.b'", "'a.b' twice"]),
    ('"a.b,c.d" = [[1, 2]]\n"c.d" = [3]', ["'c.d'", "two [grid] keys"]),
])
def test_linked_keys_that_overlap_are_refused(tmp_path, grid, words):
    with pytest.raises(SceneError) as error:
        sweep.load_sweep(write_sweep(tmp_path, f'scene = "wall.toml"\n[grid]\n{grid}\n'))
    for word in words:
        assert word in str(error.value)
