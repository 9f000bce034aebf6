"""A read-only output folder: every command that writes refuses it before any work (one `error:`
line, exit 2, nothing written), and a folder that turns read-only during a run stops the run with its
last checkpoint kept. Root writes through permission bits, so the folder is a read-only tmpfs
mount; where mounting is not allowed, os.access is patched to say what it says for such a folder."""

import os
import shutil

import pytest

from fault_helpers import STEPS, assert_same_run, hidden, mount_refusal, remount, run_args, tmpfs, write_scene
from robust_helpers import one_error, run_cli
from taichi_dem.io import checkpoint
from taichi_dem.run import recorder


@pytest.fixture
def read_only(tmp_path, reference_run, monkeypatch):
    """A read-only folder holding an unfinished run (`run/`, checkpointed, no summary) and a folder `sub/`."""
    folder = tmp_path / "ro"
    with tmpfs(folder, "1m") if mount_refusal() is None else _patched_access(folder, monkeypatch):
        shutil.copytree(reference_run, folder / "run")
        (folder / "run" / "summary.json").unlink()
        (folder / "sub").mkdir()
        if os.path.ismount(folder):
            remount(folder, "ro")
        yield folder


class _patched_access:
    """os.access answers "not writable" for `folder` and below (what a user sees in a 0555 folder)."""

    def __init__(self, folder, monkeypatch):
        self.folder, self.monkeypatch = folder, monkeypatch

    def __enter__(self):
        self.folder.mkdir()
        real = os.access
        inside = lambda path: os.path.abspath(path) == str(self.folder) or \
            os.path.abspath(path).startswith(str(self.folder) + os.sep)
        self.monkeypatch.setattr(os, "access", lambda path, mode, *a, **k:
                                 False if mode & os.W_OK and inside(path) else real(path, mode, *a, **k))
        return self.folder

    def __exit__(self, *exc):
        return False


def listing(folder):
    return sorted((str(p.relative_to(folder)), p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*"))


COMMANDS = {
    "run": (["run", "{scene}", "--out", "{ro}/new"], "is not writable"),
    "run into a folder": (["run", "{scene}", "--out", "{ro}/sub"], "is not writable"),
    "resume": (["run", "--resume", "{ro}/run"], "is not writable"),
    "sweep": (["sweep", "{sweep}", "--out", "{ro}/sweep"], "is not writable"),
    "pack": (["pack", "lattice", "--nx", "2", "--ny", "2", "--nz", "2", "--out", "{ro}/bed.npz"], "cannot be written"),
    "prepare": (["prepare", "{bed_scene}", "--out", "{ro}/sub/bed.npz"], "cannot be written"),
    "export": (["export", "{reference}", "{ro}/state.vtu"], "cannot be written"),
    "plot": (["plot", "energy", "{reference}", "--out", "{ro}/energy.png"], "cannot be written"),
    "accuracy": (["accuracy", "{scene}", "--dt", "1e-9", "--out", "{ro}/accuracy"], "is not writable"),
}


@pytest.mark.parametrize("name", COMMANDS)
def test_every_writer_refuses_a_read_only_folder_before_any_work(name, read_only, reference_run, tmp_path, capsys):
    argv, words = COMMANDS[name]
    scene = write_scene(tmp_path)
    (tmp_path / "sweep.toml").write_text('scene = "scene.toml"\n[grid]\n"simulation.end_time" = [1e-7, 2e-7]\n')
    (tmp_path / "bed.toml").write_text('[simulation]\neffects = ["hertz", "gravity"]\nend_time = 1e-7\n[bed]\n'
                                       'kind = "cubic_lattice"\nnx = 2\nny = 2\nnz = 1\ndiameter = 5.4e-5\n'
                                       'material = "bronze"\n')
    values = {"scene": scene, "sweep": tmp_path / "sweep.toml", "bed_scene": tmp_path / "bed.toml",
              "ro": read_only, "reference": reference_run}
    before = listing(read_only)
    code, err = run_cli([part.format(**values) for part in argv], capsys)
    line = one_error(err)
    assert code == 2 and words in line and str(read_only) in line, err
    assert err == [line]                # before any work: no progress, no run started
    assert listing(read_only) == before


@pytest.mark.slow
def test_a_folder_turned_read_only_mid_run_stops_it_with_the_checkpoint_kept(tmp_path, reference_run, monkeypatch,
                                                                            capsys):
    after_steps = recorder.Recorder.after_steps
    turned = []

    def turning(self, step):
        if step >= STEPS // 2 and not turned:
            remount(self.out_dir.parent, "ro")
            turned.append(step)
        after_steps(self, step)

    monkeypatch.setattr(recorder.Recorder, "after_steps", turning)
    scene = write_scene(tmp_path)
    with tmpfs(tmp_path / "disk", "4m") as disk:
        run = disk / "run"
        code, err = run_cli(run_args(scene, run), capsys)
        line = one_error(err)
        assert code == 2 and f"at step {turned[0]:,} (Read-only file system), so the run stopped" in line
        last = int(checkpoint.load(run)[0]["step"])
        assert f"the last checkpoint (step {last:,}) is in {run}" in line and last < turned[0]
        assert not (run / "summary.json").exists()
        assert hidden(run) == [".energy.csv.part", ".tracks.csv.part"]
        monkeypatch.setattr(recorder.Recorder, "after_steps", after_steps)
        remount(disk, "rw")
        code, err = run_cli(["run", "--resume", run, "--quiet"], capsys)
        assert code == 0 and err == []
        assert_same_run(run, reference_run)
