"""A full disk: during a run (a real tmpfs that fills up), at the end of a run and in a sweep (a
patched writer). Each ends in one `error:` line with exit 2, leaves no half-written file, and keeps
what was computed where the README says: mid-run in the last checkpoint (resumed bit-identically
once there is room), at the end in a fresh folder under the system's temporary directory."""

import csv
import errno
import json
import re
from pathlib import Path

import numpy as np
import pytest

from fault_helpers import (STEPS, VARYING_KEYS, InstantRuns, assert_same_run, hidden, remount, run_args, tmpfs,
                           write_scene)
from robust_helpers import one_error, run_cli
from taichi_dem.io import checkpoint, frames, output
from taichi_dem.run import recorder
from taichi_dem.studies import sweep

# A tmpfs this small (pages of 4 KiB, one or more per file) fills while the run writes its frames,
# after its first checkpoints and long before its end.
FILLS_MID_RUN = "96k"
STOPPED = re.compile(r"cannot write into '(.+)' at step ([\d,]+) \(No space left on device\), so the run stopped; "
                     r"the last checkpoint \(step ([\d,]+)\) is in (.+): continue with taichi-dem run --resume (.+) "
                     r"once the folder can be written again$")


def number(text):
    return int(text.replace(",", ""))


def test_a_disk_that_fills_mid_run_stops_it_and_the_checkpoint_resumes_it(tmp_path, reference_run, capsys):
    scene = write_scene(tmp_path)
    with tmpfs(tmp_path / "disk", FILLS_MID_RUN) as disk:
        run = disk / "run"
        code, err = run_cli(run_args(scene, run), capsys)
        match = STOPPED.search(one_error(err))
        assert code == 2 and match, err
        folder, stopped_at, last = Path(match[1]), number(match[2]), number(match[3])
        assert folder == run and match[4] == match[5] == str(run)
        assert 0 < last < stopped_at < STEPS
        assert int(checkpoint.load(run)[0]["step"]) == last            # whole, and the one named
        assert not (run / "summary.json").exists() and not (run / "final.npz").exists()
        assert hidden(run) == [".energy.csv.part", ".tracks.csv.part"]  # the series so far, no temporary file
        remount(disk, "size=4m")                                        # room made
        code, err = run_cli(["run", "--resume", run, "--quiet"], capsys)
        assert code == 0 and err == []
        assert_same_run(run, reference_run)


def failing_writer(monkeypatch, fails):
    """atomic_write_with raises ENOSPC for every path `fails(path)` names, as a full disk would; patched
    in every module that holds its own name for it (the frames' writer), so nothing keeps the patch."""
    original = output.atomic_write_with

    def write(path, callback):
        if fails(Path(path)):
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return original(path, callback)

    for module in (output, frames):
        monkeypatch.setattr(module, "atomic_write_with", write)


def full_at_the_end(monkeypatch, out, fallback_too=False):
    """The disk of `out` fills once the run has stepped to its end (and the fallback's with it)."""
    ended = []
    finish = recorder.Recorder._finish

    def finishing(self, *args):
        ended.append(True)
        return finish(self, *args)

    monkeypatch.setattr(recorder.Recorder, "_finish", finishing)
    failing_writer(monkeypatch, lambda path: bool(ended) and (fallback_too or out in path.parents))


def test_a_disk_full_at_the_end_keeps_every_result_elsewhere(tmp_path, reference_run, own_tempdir, monkeypatch,
                                                            capsys):
    run = tmp_path / "run"
    full_at_the_end(monkeypatch, run)
    code, err = run_cli(run_args(write_scene(tmp_path), run), capsys)
    line = one_error(err)
    assert code == 2 and line.startswith(f"error: cannot write the results into '{run}' (No space left on device)")
    fallback = Path(line.split(" written to '")[1].split("' instead")[0])
    assert fallback.parent == own_tempdir
    # nothing lost: what the folder would have held, bit for bit (but the last frame)
    ours = json.loads((fallback / "summary.json").read_text())
    theirs = json.loads((reference_run / "summary.json").read_text())
    assert {k: v for k, v in ours.items() if k not in VARYING_KEYS} == {k: v for k, v in theirs.items()
                                                                         if k not in VARYING_KEYS}
    for name in ("tracks.csv", "energy.csv"):
        assert (fallback / name).read_bytes() == (reference_run / name).read_bytes(), name
    arrays, _ = checkpoint.load(fallback / "final.npz")
    for key, value in checkpoint.load(reference_run / "final.npz")[0].items():
        assert np.array_equal(arrays[key], value), key
    # and nothing half-written: the run's folder holds its last whole checkpoint, no summary, no temporary
    assert not (run / "summary.json").exists() and int(checkpoint.load(run)[0]["step"]) < STEPS
    assert not [name for name in hidden(run) if not name.endswith(".part")]
    assert hidden(fallback) == []


@pytest.mark.slow
def test_no_room_anywhere_says_the_results_are_lost(tmp_path, own_tempdir, monkeypatch, capsys):
    run = tmp_path / "run"
    full_at_the_end(monkeypatch, run, fallback_too=True)
    code, err = run_cli(run_args(write_scene(tmp_path), run), capsys)
    line = one_error(err)
    assert code == 2 and "No space left on device" in line and "they are lost" in line
    assert list(own_tempdir.iterdir()) == []                  # no empty fallback folder left behind
    assert not (run / "summary.json").exists()
    assert not [name for name in hidden(run) if not name.endswith(".part")]


def run_ids(out):
    with open(out / sweep.RESULTS, newline="") as f:
        return [row["run_id"] for row in csv.DictReader(f)]


def test_a_disk_full_during_a_sweep_stops_it_resumably(tmp_path, monkeypatch):
    write_scene(tmp_path)
    (tmp_path / "sweep.toml").write_text('scene = "scene.toml"\n[grid]\n"particles.0.velocity" = '
                                         '[[0.0, 0.0, -0.5], [0.0, 0.0, -0.4], [0.0, 0.0, -0.3]]\n')
    loaded = sweep.load_sweep(tmp_path / "sweep.toml")
    points = sweep.expand_grid(loaded)
    out = tmp_path / "out"
    writes = []
    original = sweep.atomic_write_text

    def write(path, text):
        writes.append(Path(path).name)
        if writes.count(sweep.RESULTS) == 3:             # the table after the second run: the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        original(path, text)

    monkeypatch.setattr(sweep, "atomic_write_text", write)
    with pytest.raises(sweep.SceneError) as refused:
        sweep.run_sweep(loaded, points, {}, out, InstantRuns(), threads=1, progress=False)
    message = str(refused.value)
    assert "\n" not in message and "No space left on device" in message
    assert "run the same command again to resume" in message
    assert run_ids(out) == [points[0].run_id]          # the table as it was before: whole
    monkeypatch.setattr(sweep, "atomic_write_text", original)
    pool = InstantRuns()
    sweep.run_sweep(loaded, points, {}, out, pool, threads=1, progress=False)
    assert pool.ran == [points[2].run_id]               # both runs that had finished are kept
    assert run_ids(out) == [point.run_id for point in points]
