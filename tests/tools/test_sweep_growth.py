"""A sweep whose grid gained values reuses the runs it already has (issue 12, item 6); a grid that
lost or changed values is still refused. The runs are stood in for by a pool that writes each run's
summary.json, so no simulation runs here."""

import json

import pytest

from taichi_dem.errors import SceneError
from taichi_dem.studies import sweep
from builders import BRONZE_FLOOR_TOML

SCENE = """
[simulation]
end_time = 4e-7
effects = ["hertz"]

[[particles]]
name = "incident"
position = [0.0, 0.0, 2.76e-5]
velocity = [0.0, 0.0, -0.5]
diameter = 5.5e-5
material = "bronze"

""" + BRONZE_FLOOR_TOML


class RecordingPool:
    """Writes a finished summary.json for each task, and remembers which tasks it was given."""

    def __init__(self):
        self.ran = []

    def results(self, tasks):
        for task in tasks:
            self.ran.append(task.overrides)
            folder = sweep.Path(task.run_dir)
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "summary.json").write_text(json.dumps({"status": "ok", "wall_time_s": 1.0}))
            yield task, sweep.read_result(folder, task.run_id)

    def close(self):
        pass


def _sweep(tmp_path, speeds):
    (tmp_path / "wall.toml").write_text(SCENE)
    path = tmp_path / "sweep.toml"
    path.write_text(f'scene = "wall.toml"\n[grid]\n"particles.0.velocity" = '
                    f'[{", ".join(f"[0.0, 0.0, {-v}]" for v in speeds)}]\n')
    return sweep.load_sweep(path)


def _run(tmp_path, speeds, out):
    loaded = _sweep(tmp_path, speeds)
    points = sweep.expand_grid(loaded)
    sweep.check_out_dir(out, sweep.definition(loaded, 1))
    pool = RecordingPool()
    results = sweep.run_sweep(loaded, points, {}, out, pool, threads=1, progress=False)
    return pool.ran, results, points


def test_gained_values_reuse_the_runs_made(tmp_path):
    out = tmp_path / "out"
    ran, _, first = _run(tmp_path, [0.5, 0.3], out)
    assert len(ran) == 2
    kept = {p.label: (out / "runs" / p.run_id / "summary.json").stat().st_mtime_ns for p in first}
    # a value in front shifts every grid position: the old runs are found by their overrides
    ran, results, points = _run(tmp_path, [0.7, 0.5, 0.3], out)
    assert ran == [points[0].overrides]
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(p.run_id for p in points)
    for p in points[1:]:
        assert (out / "runs" / p.run_id / "summary.json").stat().st_mtime_ns == kept[p.label]
    assert all(r.status == "ok" for r in results.values())
    import csv

    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["run_id"] for r in rows] == [p.run_id for p in points]


def test_lost_values_are_still_a_different_sweep(tmp_path):
    out = tmp_path / "out"
    _run(tmp_path, [0.5, 0.3], out)
    with pytest.raises(SceneError, match="holds a different sweep \\(grid changed\\)"):
        _run(tmp_path, [0.5, 0.2], out)
