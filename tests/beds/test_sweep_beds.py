"""A sweep prepares each distinct bed once and runs on it: two impact speeds, one bed; two seeds,
two beds prepared side by side; a bed that fails its acceptance fails its runs without running them."""

import csv
import json
import subprocess
import sys
import threading

import pytest

from taichi_dem import cli
from taichi_dem.run.settle import bed_key
from taichi_dem.scene import load_scene
from taichi_dem.studies import sweep

SCENE = """
[simulation]
dt = "auto"
end_time = 2e-7
integrator = "velocity_verlet"
effects = ["hertz", "gravity", "plasticity", "adhesion", "friction"]

[bed]
kind = "random"
porosity = 0.48
n = 250
seed = 3
material = "bronze"
prep_surface_energy = 0.1
settle_load_time = 2e-4
settle_relax_time = 1e-4
min_coordination = 0.0
min_surface_coordination = 0.0
max_contactless_fraction = 1.0
max_force_ratio = 1e6
porosity_tolerance = 0.5

[impact]
speed = 0.2
diameter = 55e-6
material = "bronze"
"""

SWEEP = """
scene = "scene.toml"
[grid]
"impact.speed" = [0.2, 0.4]
"""


@pytest.mark.slow      # 25 s; the failed-bed test below also counts one preparation per bed
def test_sweep_prepares_one_bed_once_and_reuses_it(tmp_path):
    (tmp_path / "scene.toml").write_text(SCENE)
    (tmp_path / "sweep.toml").write_text(SWEEP)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "taichi_dem.cli", "sweep", str(tmp_path / "sweep.toml"), "--out", str(out),
               "--workers", "2", "--quiet"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    beds = sorted((out / "beds").glob("*.npz"))
    assert len(beds) == 1
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [r["status"] for r in rows] == ["ok", "ok"], rows
    tops = set()
    for row in rows:
        summary = json.loads((out / "runs" / row["run_id"] / "summary.json").read_text())
        assert summary["settle"]["method"] == "file"
        assert summary["settle"]["loaded_from"] == str(beds[0])
        tops.add(summary["bed"]["top"])
    assert len(tops) == 1                       # the same bed under both impacts
    stamp = beds[0].stat().st_mtime_ns
    # resuming after a lost run: the bed is not prepared again
    lost = out / "runs" / rows[1]["run_id"] / "summary.json"
    lost.unlink()
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert beds[0].stat().st_mtime_ns == stamp and lost.is_file()


def _sweep(tmp_path, grid, scene=SCENE):
    (tmp_path / "scene.toml").write_text(scene)
    (tmp_path / "sweep.toml").write_text(f'scene = "scene.toml"\n[grid]\n{grid}\n')
    return tmp_path / "sweep.toml"


def _rows(out):
    return list(csv.DictReader((out / "results.csv").open()))


@pytest.mark.slow
def test_two_beds_are_prepared_and_each_run_loads_its_own(tmp_path):
    """Real preparations and runs (~35 s on two shared cores)."""
    path = _sweep(tmp_path, '"bed.seed,impact.speed" = [[3, 0.2], [4, 0.4]]')
    out = tmp_path / "out"
    command = [sys.executable, "-m", "taichi_dem.cli", "sweep", str(path), "--out", str(out), "--workers", "2",
               "--quiet"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = _rows(out)
    assert list(rows[0])[:2] == ["bed.seed", "impact.speed"]
    assert [(r["bed.seed"], r["impact.speed"], r["status"]) for r in rows] == [("3", "0.2", "ok"), ("4", "0.4", "ok")]
    for seed, row in zip((3, 4), rows):
        key = bed_key(load_scene(tmp_path / "scene.toml", [f"bed.seed={seed}"]))
        bed = out.resolve() / "beds" / f"{key}.npz"
        assert bed.is_file() and (out / "beds" / f"{key}.log").is_file()
        summary = json.loads((out / "runs" / row["run_id"] / "summary.json").read_text())
        assert summary["settle"]["method"] == "file" and summary["settle"]["loaded_from"] == str(bed)
    assert len(list((out / "beds").glob("*.npz"))) == 2


def test_distinct_beds_are_prepared_side_by_side_and_each_run_gets_its_own(tmp_path, monkeypatch):
    """Each stand-in preparation waits until the other has started (one after the other, they would
    time out), then writes a placeholder bed file; the runs are recorded, not run."""
    both_started = threading.Barrier(2, timeout=30)
    prepared = []

    def prepare(bed, live=None):
        both_started.wait()
        sweep.Path(bed.path).write_text("placeholder")
        prepared.append(bed.key)
        return ""

    class RecordedRuns:
        overrides = {}

        def results(self, tasks):
            for task in tasks:
                self.overrides[task.run_id] = task.overrides
                yield task, sweep.RunResult("ok")

    monkeypatch.setattr(sweep, "execute_prepare", prepare)
    loaded = sweep.load_sweep(_sweep(tmp_path, '"bed.seed" = [3, 4]\n"impact.speed" = [0.2, 0.4]'))
    points = sweep.expand_grid(loaded)
    runs = RecordedRuns()
    sweep.run_sweep(loaded, points, {}, tmp_path / "out", runs, threads=1, progress=False, bed_workers=2)
    beds = (tmp_path / "out").resolve() / "beds"
    keys = {seed: bed_key(load_scene(tmp_path / "scene.toml", [f"bed.seed={seed}"])) for seed in (3, 4)}
    assert sorted(prepared) == sorted(keys.values())
    for point in points:
        seed = dict(point.values)["bed.seed"]
        assert runs.overrides[point.run_id][-1] == f'bed.prepared="{beds / (keys[seed] + ".npz")}"'


def test_runs_of_a_bed_that_fails_are_failed_without_running(tmp_path, monkeypatch, capsys):
    preparations = []
    real_prepare = sweep.execute_prepare

    def counted(bed, live=None):
        preparations.append(bed.key)
        return real_prepare(bed, live)

    monkeypatch.setattr(sweep, "execute_prepare", counted)
    # a bed meant to fail need not be prepared well: the shortest preparation
    scene = (SCENE.replace("min_coordination = 0.0", "min_coordination = 20.0")
             .replace("settle_load_time = 2e-4", "settle_load_time = 1e-5")
             .replace("settle_relax_time = 1e-4", "settle_relax_time = 1e-5"))
    path = _sweep(tmp_path, '"impact.speed" = [0.2, 0.4, 0.6]', scene)
    out = tmp_path / "out"
    key = bed_key(load_scene(tmp_path / "scene.toml", []))
    for attempt in (1, 2):                      # the same command again tries the bed once more
        assert cli.main(["sweep", str(path), "--out", str(out), "--quiet"]) == 1
        assert capsys.readouterr().err.strip().splitlines()[-1].startswith("error: 3 of 3 runs failed")
        assert preparations == [key] * attempt
        log_errors = [line for line in (out / "beds" / f"{key}.log").read_text().splitlines()
                      if line.startswith("error: ")]
        assert len(log_errors) == 1 and "bed.min_coordination = 20" in log_errors[0]
        rows = _rows(out)
        assert [r["status"] for r in rows] == ["failed"] * 3
        assert {r["error"] for r in rows} == {
            f"bed not prepared: {log_errors[0][len('error: '):]}; see beds/{key}.log"}
        assert not (out / "runs").exists() or not any((out / "runs").iterdir())
        assert not (out / "beds" / f"{key}.npz").exists()


def test_bed_key_follows_the_preparation_dt(tmp_path, monkeypatch):
    """A bed prepared at another preparation dt is another bed: a sweep must not reuse it."""
    from taichi_dem.run import settle

    (tmp_path / "scene.toml").write_text(SCENE)
    scene = load_scene(tmp_path / "scene.toml", [])
    key = bed_key(scene)
    assert bed_key(scene) == key
    monkeypatch.setattr(settle, "PREP_DT_FRACTION", settle.PREP_DT_FRACTION / 2)
    assert bed_key(scene) != key
