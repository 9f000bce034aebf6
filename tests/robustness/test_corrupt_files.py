"""Checkpoints and bed files are validated on load, before anything else (issue 13, items 6 and 7).

Each damaged file ends in one `error:` line and exit 2 for `run --resume` and `export`; the run
folder is left exactly as it was and no output file appears. `export` tells an .npz by its entries,
so a renamed checkpoint or bed file exports as what it holds.
"""

import shutil

import numpy as np
import pytest

from robust_helpers import one_error, run_cli, tiny, write
from taichi_dem.io import checkpoint


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory, taichi_runtime):
    """A tiny run (two spheres and a wall, ~50 steps) with a checkpoint every 10 steps."""
    from taichi_dem import cli

    folder = tmp_path_factory.mktemp("run")
    scene = write(folder / "tiny.toml", tiny(output={"checkpoint_every": 10}))
    assert cli.main(["run", str(scene), "--out", str(folder / "out"), "--quiet"]) == 0
    return folder / "out"


def listing(folder):
    return {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.iterdir()}


def damaged(tmp_path, finished_run, change):
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    change(run / checkpoint.CHECKPOINT_NAME)
    return run


def rewrite(path, arrays=None, meta=None, **changes):
    a, m = checkpoint.load(path)
    a = dict(a if arrays is None else arrays)
    m = dict(m if meta is None else meta)
    for key, value in changes.items():
        a[key.replace("__", ".")] = value
    checkpoint.save(path, a, m)


def truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])


def garbage(path):
    path.write_bytes(b"not a checkpoint\n" * 64)


def missing_meta_key(path):
    a, m = checkpoint.load(path)
    del m["energy_initial"]
    checkpoint.save(path, a, m)


def wrong_format(path):
    a, m = checkpoint.load(path)
    m["format"] = 99
    checkpoint.save(path, a, m)


def short_vector(path):
    a, _ = checkpoint.load(path)
    rewrite(path, state__velocity=a["state.velocity"][:1])


def wrong_dtype(path):
    a, _ = checkpoint.load(path)
    rewrite(path, state__material=a["state.material"].astype(np.float64))


def partner_out_of_range(path):
    a, _ = checkpoint.load(path)
    partner, count = a["neighbours.partner"].copy(), a["neighbours.partner_count"].copy()
    partner[0, 0], count[0] = 10**6, max(count[0], 1)
    rewrite(path, neighbours__partner=partner, neighbours__partner_count=count)


def fewer_particles_than_the_scene(path):
    a, m = checkpoint.load(path)
    cut = {}
    for key, value in a.items():
        cut[key] = value[:1] if value.ndim and value.shape[0] == 2 else value
    cut["neighbours.partner_count"] = np.zeros(1, dtype=np.int32)
    checkpoint.save(path, cut, m)


CASES = [
    (truncate, "not a readable checkpoint"),
    (garbage, "not a readable checkpoint"),
    (missing_meta_key, "has no 'energy_initial'"),
    (wrong_format, "format 99"),
    (short_vector, "'state.velocity' has shape (1, 3), not (2, 3)"),
    (wrong_dtype, "'state.material' has dtype float64"),
    (partner_out_of_range, "'neighbours.partner' names a particle outside"),
]


@pytest.mark.parametrize("change, words", CASES, ids=[c[0].__name__ for c in CASES])
def test_damaged_checkpoint_is_refused_by_resume_and_export(change, words, tmp_path, finished_run, capsys):
    run = damaged(tmp_path, finished_run, change)
    before = listing(run)
    code, err = run_cli(["run", "--resume", run, "--quiet"], capsys)
    assert code == 2 and words in one_error(err), err
    assert listing(run) == before
    target = tmp_path / "state.vtu"
    # export of the folder writes its intact final state (final.npz); the damaged checkpoint itself is refused
    code, err = run_cli(["export", run / checkpoint.CHECKPOINT_NAME, target], capsys)
    assert code == 2 and words in one_error(err), err
    assert not target.exists()


def test_checkpoint_of_another_scene_is_refused_on_resume(tmp_path, finished_run, capsys):
    run = damaged(tmp_path, finished_run, fewer_particles_than_the_scene)
    before = listing(run)
    code, err = run_cli(["run", "--resume", run, "--quiet"], capsys)
    assert code == 2 and "holds 1 particles but its scene builds 2" in one_error(err), err
    assert listing(run) == before


def test_an_intact_checkpoint_still_loads(finished_run):
    arrays, meta = checkpoint.load(finished_run)
    assert len(arrays["state.radius"]) == 2 and meta["format"] == checkpoint.FORMAT


# ----------------------------------------------------------------------------- bed files

@pytest.fixture
def bed(tmp_path, capsys):
    path = tmp_path / "bed.npz"
    assert run_cli(["pack", "lattice", "--nx", "2", "--ny", "2", "--nz", "2", "--out", path], capsys)[0] == 0
    return path


def _npz(path, **changes):
    data = dict(np.load(path))
    for key, value in changes.items():
        if value is None:
            del data[key]
        else:
            data[key] = value
    np.savez(path, **data)


BED_CASES = [
    ("truncated", lambda p: p.write_bytes(p.read_bytes()[:100]), "not a readable bed file"),
    ("garbage", lambda p: p.write_bytes(b"\x00junk" * 40), "not a readable bed file"),
    ("missing key", lambda p: _npz(p, box_min=None), "box_min"),
    ("short radii", lambda p: _npz(p, radii=np.full(3, 27e-6)), "radii has shape (3,)"),
    ("strings", lambda p: _npz(p, positions=np.array(["a"] * 8)), "not a readable bed file"),
]


@pytest.mark.parametrize("name, change, words", BED_CASES, ids=[c[0] for c in BED_CASES])
def test_damaged_bed_file_is_refused(name, change, words, bed, tmp_path, capsys, taichi_runtime):
    change(bed)
    target = tmp_path / "copy.vtu"
    code, err = run_cli(["export", bed, target], capsys)
    assert code == 2 and words in one_error(err), err
    assert not target.exists()
    scene = write(tmp_path / "scene.toml", {"simulation": {"end_time": 1e-7},
                                            "bed": {"kind": "file", "path": "bed.npz", "material": "bronze"}})
    out = tmp_path / "out"
    code, err = run_cli(["run", scene, "--out", out, "--quiet"], capsys)
    assert code == 2 and words in one_error(err), err
    assert not out.exists()


@pytest.mark.parametrize("suffix, text", [(".vtu", "<VTKFile><broken"), (".xdmf", "<Xdmf><Domain/></Xdmf>")])
def test_foreign_mesh_files_are_refused(suffix, text, tmp_path, capsys):
    path = tmp_path / f"bed{suffix}"
    path.write_text(text)
    code, err = run_cli(["export", path, tmp_path / "copy.npz"], capsys)
    assert code == 2, err
    assert str(path) in one_error(err)


def test_plot_of_a_run_with_a_damaged_summary(tmp_path, finished_run, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    (run / "summary.json").write_text("{damaged")
    out = tmp_path / "fig5.png"
    code, err = run_cli(["plot", "fig5", run, "--out", out], capsys)
    assert code == 2 and "summary.json' is not readable JSON" in one_error(err)
    assert not out.exists()


# ----------------------------------------------------------------------------- export judges an .npz by its entries

def test_a_renamed_checkpoint_exports_as_the_original(tmp_path, finished_run, capsys):
    renamed = tmp_path / "mystate.npz"
    shutil.copyfile(finished_run / checkpoint.CHECKPOINT_NAME, renamed)
    code, _ = run_cli(["export", finished_run / checkpoint.CHECKPOINT_NAME, tmp_path / "original.vtu"], capsys)
    assert code == 0
    code, err = run_cli(["export", renamed, tmp_path / "renamed.vtu"], capsys)
    assert code == 0, err
    assert (tmp_path / "renamed.vtu").read_bytes() == (tmp_path / "original.vtu").read_bytes()


@pytest.mark.parametrize("name", ["mybed.npz", checkpoint.CHECKPOINT_NAME, "final.npz"])
def test_a_renamed_bed_file_exports_as_a_bed(name, bed, tmp_path, capsys):
    renamed = tmp_path / name
    shutil.copyfile(bed, renamed)
    target = tmp_path / "copy.npz"
    code, err = run_cli(["export", renamed, target], capsys)
    assert code == 0, err
    with np.load(bed) as original, np.load(target) as copy:
        assert sorted(copy.files) == sorted(original.files)
        for key in original.files:
            assert np.array_equal(copy[key], original[key])


RENAMED_CASES = [(truncate, "not a readable bed file"), (missing_meta_key, "has no 'energy_initial'"),
                 (wrong_format, "format 99")]


@pytest.mark.parametrize("change, words", RENAMED_CASES, ids=[c[0].__name__ for c in RENAMED_CASES])
def test_a_renamed_damaged_checkpoint_is_refused(change, words, tmp_path, finished_run, capsys):
    """Readable entries say checkpoint: its own checks speak; unreadable ones leave only the name (a bed's)."""
    renamed = tmp_path / "mystate.npz"
    shutil.copyfile(finished_run / checkpoint.CHECKPOINT_NAME, renamed)
    change(renamed)
    target = tmp_path / "state.vtu"
    code, err = run_cli(["export", renamed, target], capsys)
    assert code == 2 and words in one_error(err), err
    assert not target.exists()
