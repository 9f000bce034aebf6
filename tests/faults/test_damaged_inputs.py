"""Damaged files of every kind the tool reads, each read by the commands that read it: one `error:`
line naming the file, exit 2, no traceback, nothing written.

A table of file kinds x damage: truncated, garbage bytes, nested too deeply for the parser, wrong
keys, wrong shapes, dtypes or types, non-finite numbers, values out of range. It extends
tests/robustness/test_corrupt_files.py (damaged checkpoints and bed files read by resume and export;
not repeated here) to scene and sweep files, final states, all three bed formats read by a run,
prepared beds, sweep folders (sweep.json, a run's summary.json, the lock), the tables the plots read
(results.csv, tracks.csv, energy.csv) and the series part files a resume reads. The inputs are
copies of one finished run of the fault scene and of beds packed here.
"""

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fault_helpers import InstantRuns
from robust_helpers import one_error, run_cli, tiny, write
from taichi_dem.io import checkpoint
from taichi_dem.run import settle
from taichi_dem.studies import sweep

RNG_SEED = 13
DEEP = 100_000                         # nesting levels: far beyond Python's recursion limit


# ----------------------------------------------------------------------------- damage

def truncated(path):
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])


def garbage(path):
    size = max(path.stat().st_size, 256)
    path.write_bytes(np.random.default_rng(RNG_SEED).integers(0, 256, size, dtype=np.uint8).tobytes())


def empty(path):
    path.write_bytes(b"")


def named(name):
    """Give a damage function the name its test ids show."""
    def decorate(change):
        change.__name__ = name
        return change
    return decorate


def text(new, name):
    return named(name)(lambda path: path.write_text(new))


def replaced(old, new, name):
    @named(name)
    def change(path):
        content = path.read_text()
        assert old in content, (old, path)
        path.write_text(content.replace(old, new, 1))
    return change


def cut_last_row(path):
    """A table whose last row lost its end (what an editor or a copy that stopped leaves)."""
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-1] + [lines[-1][:len(lines[-1]) // 3]]) + "\n")


def npz(how="", **changes):
    """Rewrite an .npz with keys replaced (a value, or a function of the old one) or removed (None);
    `how` names the damage in the test ids."""
    @named("-".join(key.replace("__", ".") + ("-removed" if value is None else "") for key, value in changes.items())
           + (f"-{how}" if how else ""))
    def change(path):
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
        for key, value in changes.items():
            if value is None:
                del arrays[key]
            else:
                arrays[key] = value(arrays[key]) if callable(value) else value
        with open(path, "wb") as f:
            np.savez(f, **arrays)
    return change


def meta(**changes):
    """A checkpoint with metadata keys replaced, written as the run writes it (so only the key is wrong)."""
    @named("meta-" + "-".join(changes))
    def change(path):
        arrays, stored = checkpoint.load(path)
        stored.update(changes)
        checkpoint.save(path, arrays, stored)
    return change


def damaged_member(name):
    """Flip a byte inside one member of a zip archive (.npz): its CRC no longer matches."""
    @named(f"damaged-{name}")
    def change(path):
        with zipfile.ZipFile(path) as archive:
            info = archive.getinfo(name)
        data = bytearray(path.read_bytes())
        start = info.header_offset + 30 + len(info.filename) + len(info.extra)
        data[start + info.compress_size - 1] ^= 0xFF
        path.write_bytes(bytes(data))
    return change


def nested_json(path):
    path.write_text("[" * DEEP + "]" * DEEP)


def a_frame_of_the_run(path):
    """A .vtu of the run's own frames: a mesh, but not a bed."""
    shutil.copy(path.parent / "run" / "frames" / "frame_000000000.vtu", path)


# ----------------------------------------------------------------------------- the inputs

PREPARED_SCENE = {"simulation": {"end_time": 1e-7, "effects": ["hertz", "plasticity"]},
                  "bed": {"kind": "file", "path": "prepared.npz", "material": "bronze"}}
SWEEP = 'scene = "scene.toml"\n[grid]\n"simulation.end_time" = [1e-7, 2e-7]\n'
RESULTS = ("impact.speed,run_id,status,decided,ejected_count,stuck,rebound_speed,wall_time_s,error\n"
           "0.2,0000-aaaaaaaa,ok,true,0,true,,1.5,\n0.6,0001-bbbbbbbb,ok,true,1,false,0.25,1.5,\n")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, reference_run):
    """Intact files of every kind, in one folder: a finished run and an unfinished one (checkpoint and
    series part files, no summary), beds in the three formats with a scene each, a prepared bed, a
    sweep folder and a results table."""
    from taichi_dem import cli

    folder = tmp_path_factory.mktemp("inputs")
    shutil.copytree(reference_run, folder / "run")
    unfinished = folder / "unfinished"
    shutil.copytree(reference_run, unfinished)
    for name in ("summary.json", "final.npz"):
        (unfinished / name).unlink()
    for name in ("tracks.csv", "energy.csv"):
        (unfinished / name).rename(unfinished / f".{name}.part")
    write(folder / "scene.toml", tiny())
    for suffix in (".npz", ".vtu", ".xdmf"):
        assert cli.main(["pack", "lattice", "--nx", "2", "--ny", "2", "--nz", "2", "--out",
                         str(folder / f"bed{suffix}")]) == 0
        write(folder / f"bed{suffix}.toml", {"simulation": {"end_time": 1e-7, "effects": ["hertz"]},
                                              "bed": {"kind": "file", "path": f"bed{suffix}", "material": "bronze"}})
    # a prepared bed as `taichi-dem prepare` writes it (at rest, no contact history yet)
    shutil.copy(folder / "bed.npz", folder / "prepared.npz")
    npz(velocities=np.zeros((8, 3)), prepared_format=np.array(settle.PREPARED_FORMAT), preparation=np.array("{}"),
        key=np.array("0" * 16), history_fields=np.array('["overlap_max"]'),
        history_pairs=np.zeros((0, 2), dtype=np.int64), history_pair_overlap_max=np.zeros(0),
        history_wall_overlap_max=np.zeros((8, 0)))(folder / "prepared.npz")
    write(folder / "prepared.toml", PREPARED_SCENE)
    (folder / "sweep.toml").write_text(SWEEP)
    loaded = sweep.load_sweep(folder / "sweep.toml")
    sweep.run_sweep(loaded, sweep.expand_grid(loaded), {}, folder / "sweep", InstantRuns(), threads=1,
                    progress=False)
    (folder / "results").mkdir()
    (folder / "results" / "results.csv").write_text(RESULTS)
    return folder


def test_the_intact_inputs_are_read(inputs):
    """The control: every file below is refused because of its damage, not because it was never valid."""
    import packing

    for suffix in (".npz", ".vtu", ".xdmf"):
        assert packing.load_bed(inputs / f"bed{suffix}").n == 8
    assert settle.read_prepared(inputs / "prepared.npz", 8)["history_fields"] == ["overlap_max"]
    assert checkpoint.load(inputs / "unfinished")[0]["state.radius"].shape == (2,)
    assert checkpoint.load(inputs / "run" / "final.npz")[0]["state.radius"].shape == (2,)
    assert sweep.finished_result(next((inputs / "sweep" / "runs").iterdir()), "x").status == "ok"
    assert sweep.load_sweep(inputs / "sweep.toml").grid


# ----------------------------------------------------------------------------- the table
#
# (file, damage, command, words the one error line holds). Paths in the command: {in} the copied
# inputs, {out} a path that must not appear.

RUN_SCENE = ["run", "{in}/scene.toml", "--out", "{out}", "--quiet"]
SCENE_CONTENT = ("empty", "short-vector", "number-for-name")
RESUME = ["run", "--resume", "{in}/unfinished", "--quiet"]
EXPORT_CHECKPOINT = ["export", "{in}/unfinished/checkpoint.npz", "{out}.vtu"]


def run_bed(suffix):
    return ["run", f"{{in}}/bed{suffix}.toml", "--out", "{out}", "--quiet"]


def export_bed(suffix):
    return ["export", f"{{in}}/bed{suffix}", "{out}" + (".npz" if suffix != ".npz" else ".vtu")]


CASES = [
    # scene files
    ("scene.toml", truncated, RUN_SCENE, "is not valid TOML"),
    ("scene.toml", garbage, RUN_SCENE, "is not UTF-8 text"),
    ("scene.toml", empty, RUN_SCENE, "the scene has no particles"),
    ("scene.toml", text("a = " + "[" * DEEP + "]" * DEEP, "nested"), RUN_SCENE, "nests arrays or tables too deeply"),
    ("scene.toml", replaced("position = [0.0, 0.0, 0.0001]", "position = [0.0, 0.0001]", "short-vector"), RUN_SCENE,
     "particles[0].position = [0.0, 0.0001] must be a list of 3"),
    ("scene.toml", replaced('material = "bronze"', "material = 5", "number-for-name"), RUN_SCENE, "particles[0].material = 5"),
    # sweep files
    ("sweep.toml", truncated, ["sweep", "{in}/sweep.toml", "--out", "{out}"], "is not valid TOML"),
    ("sweep.toml", garbage, ["sweep", "{in}/sweep.toml", "--out", "{out}"], "is not UTF-8 text"),
    ("sweep.toml", text("grid = " + "[" * DEEP + "]" * DEEP, "nested"), ["sweep", "{in}/sweep.toml", "--out", "{out}"],
     "nests arrays or tables too deeply"),
    ("sweep.toml", replaced("[grid]", "[gird]", "misspelt-key"), ["sweep", "{in}/sweep.toml", "--out", "{out}"],
     'unknown key \'gird\' in sweep file'),
    ("sweep.toml", replaced("[1e-7, 2e-7]", "1e-7", "number-for-list"), ["sweep", "{in}/sweep.toml", "--out", "{out}"],
     "must be a non-empty list"),
    # checkpoints (beyond test_corrupt_files.py), by resume and by export
    *[("unfinished/checkpoint.npz", damage, command, words) for command in (RESUME, EXPORT_CHECKPOINT)
      for damage, words in (
          (empty, "is not a readable checkpoint"),
          (npz("pickled", state__radius=np.array([1, "a"], dtype=object)), "not a readable checkpoint"),
          (npz("not-json", __meta__=np.array("{oops")), "metadata is not valid JSON"),
          (npz("nested", __meta__=np.array("[" * DEEP + "]" * DEEP)), "metadata is not valid JSON"),
          (npz(state__position=None), "'state.position' is missing"),
          (npz("nan", state__position=lambda a: np.full_like(a, np.nan)), "'state.position' holds NaN"),
          (npz("vector", step=np.arange(3, dtype=np.int32)), "'step' has shape (3,)"),
          (meta(threads=100_000), "'threads' = 100000 is not a thread count (1 to 1024)"),
          (meta(series={"tracks": 10, "energy": 10, "frames": [[0.0, "../../elsewhere.vtu"]]}),
           "'series'"))],
    # final states, by export of the run folder
    ("run/final.npz", truncated, ["export", "{in}/run", "{out}.vtu"], "final.npz' is not a readable checkpoint"),
    ("run/final.npz", garbage, ["export", "{in}/run", "{out}.vtu"], "final.npz' is not a readable checkpoint"),
    ("run/final.npz", npz("float32", state__velocity=lambda a: a.astype(np.float32)), ["export", "{in}/run", "{out}.vtu"],
     "'state.velocity' has dtype float32"),
    # bed files in the three formats, by a run (bed.kind = "file") and by export
    *[("bed.npz", damage, command, words) for command in (run_bed(".npz"), export_bed(".npz"))
      for damage, words in (
          (empty, "is not a readable bed file"),
          (npz("nan", positions=lambda a: a * np.nan), "positions contains NaN"),
          (npz("two-columns", positions=lambda a: a[:, :2]), "positions has shape (8, 2)"),
          (npz("nested", params=np.array("[" * DEEP + "]" * DEEP)), "is not a readable bed file"))],
    ("bed.npz", npz("too-large", radii=lambda a: a * 1e6), run_bed(".npz"), "diameter 54 m, outside the sizes"),
    ("bed.npz", npz("too-small", radii=lambda a: a * 1e-5), run_bed(".npz"), "diameter 5.4e-10 m, outside the sizes"),
    ("bed.npz", npz("far", positions=lambda a: a + 1e7, box_min=lambda a: a + 1e7, box_max=lambda a: a + 1e7),
     run_bed(".npz"), "farther than 1e+06 m"),
    *[(f"bed{suffix}", damage, command, "is not a readable bed file") for suffix in (".vtu", ".xdmf")
      for command in (run_bed(suffix), export_bed(suffix)) for damage in (truncated, garbage)],
    ("bed.vtu", a_frame_of_the_run, run_bed(".vtu"),
     "has no bed metadata"),
    ("bed.vtu", replaced('Name="radius"', 'Name="size"', "no-radius"), run_bed(".vtu"), "is not a readable bed file"),
    ("bed.xdmf", replaced("Value=\"{", "Value=\"{{", "bad-metadata"), run_bed(".xdmf"), "is not a readable bed file"),
    ("bed.xdmf", replaced('Dimensions="8 3"', 'Dimensions="9 3"', "wrong-count"), run_bed(".xdmf"), "cannot reshape"),
    ("bed.xdmf", replaced('Name="radius"', 'Name="size"', "no-radius"), run_bed(".xdmf"), "is not a readable bed file"),
    ("bed.xdmf", replaced("-2.6999999999999999e-05", "many", "word-for-number"), run_bed(".xdmf"), "could not convert string"),
    # prepared beds, by a run
    *[("prepared.npz", damage, ["run", "{in}/prepared.toml", "--out", "{out}", "--quiet"], words)
      for damage, words in (
          (npz("list", preparation=np.array("[1, 2]")), "preparation is list, not a JSON table"),
          (npz("number", history_fields=np.array("5")), "history_fields is not a JSON list of names"),
          (npz("nan", velocities=lambda a: a * np.nan), "velocities of shape (8, 3), expected (8, 3), finite"),
          (npz(velocities=None), "velocities is not a file in the archive"),
          (npz("too-long", history_pair_overlap_max=np.zeros(1)), "history_overlap_max does not match the bed"),
          (npz("infinite", history_wall_overlap_max=np.full((8, 1), np.inf)), "history_overlap_max holds NaN or infinite"),
          (npz("99", prepared_format=np.array(99)), "format 99, this version reads"),
          (damaged_member("velocities.npy"), "Bad CRC-32"))],
    # sweep folders
    *[("sweep/sweep.json", damage, ["sweep", "{in}/sweep.toml", "--out", "{in}/sweep", "--quiet"],
       "sweep.json is damaged") for damage in (truncated, garbage, text("[1, 2]", "list"), nested_json)],
    # run summaries, by plot fig5
    *[("run/summary.json", damage, ["plot", "fig5", "{in}/run", "--out", "{out}.png"], words)
      for damage, words in ((truncated, "is not readable JSON"), (garbage, "is not readable JSON"),
                            (nested_json, "is not readable JSON"),
                            (text('{"status": "ok", "outcome": "stuck"}', "outcome-text"), "is not a run summary"),
                            (text('{"status": "tripped", "trip": "NaN"}', "trip-text"), "is not a run summary"))],
    # the tables the plots read
    *[("results/results.csv", damage, command, words)
      for command in (["plot", "fig10", "{in}/results", "--out", "{out}.png"],
                      ["plot", "sweep", "{in}/results", "--x", "impact.speed", "--out", "{out}.png"])
      for damage, words in ((cut_last_row, "line 3 has"), (garbage, "is not a readable results table"),
                            (empty, "it is empty"), (replaced(",status,", ",state,", "column-missing"), "no column status"),
                            (replaced(",1,false", ",nan,false", "nan-count"), "holds 'nan' in run 0001-bbbbbbbb"))],
    *[("run/tracks.csv", damage, ["plot", "fig5", "{in}/run", "--out", "{out}.png"], words)
      for damage, words in ((cut_last_row, "truncated or damaged"), (garbage, "is not a readable tracks table"),
                            (replaced("time,name,x,y,z", "time,name,x,y,q", "column-missing"), "no column z"))],
    *[("run/energy.csv", damage, ["plot", "energy", "{in}/run", "--out", "{out}.png"], words)
      for damage, words in ((cut_last_row, "truncated or damaged"), (garbage, "is not a readable thermo table"),
                            (replaced(",drift,", ",dirt,", "column-missing"), "no column drift"))],
    # the series a resume continues
    ("unfinished/.tracks.csv.part", truncated, RESUME, "is shorter than its checkpoint records"),
    ("unfinished/.energy.csv.part", garbage, RESUME, "not this run's series"),
]


def case_id(case):
    name, damage, command, _ = case
    return f"{name}-{damage.__name__}-{command[0]}" + (f"-{command[1]}" if command[0] == "plot" else "")


def listing(folder):
    return sorted((str(p.relative_to(folder)), p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")
                  if p.is_file())


@pytest.mark.parametrize("name, damage, command, words", CASES, ids=[case_id(case) for case in CASES])
def test_a_damaged_input_is_refused_in_one_line(name, damage, command, words, inputs, tmp_path, capsys):
    folder = tmp_path / "in"
    shutil.copytree(inputs, folder)
    damage(folder / name)
    before = listing(folder)
    out = tmp_path / "written"
    code, err = run_cli([part.format(**{"in": folder, "out": out}) for part in command], capsys)
    line = one_error(err)
    assert code == 2 and words in line, err
    # the line names the damaged file; a scene file that reads as TOML but is wrong names what is wrong
    assert Path(name).name in line or damage.__name__ in SCENE_CONTENT, line
    assert listing(folder) == before                       # nothing written where the input lies
    assert not list(tmp_path.glob("written*"))              # nor where the output would have gone


# ----------------------------------------------------------------------------- read, but not refused

@pytest.mark.parametrize("damage", [truncated, garbage, nested_json,
                                    text('{"status": "ok", "outcome": "stuck"}', "outcome-text"),
                                    text('{"status": "ok", "outcome": {"ejected_count": "lots"}}', "count-text")],
                         ids=lambda damage: damage.__name__)
def test_a_damaged_run_summary_in_a_sweep_makes_that_run_run_again(damage, inputs, tmp_path):
    """A sweep takes a run whose summary.json is damaged for unfinished (the README's rule): it runs it
    again, and the table gets that run's fresh result, not the damaged values."""
    folder = tmp_path / "in"
    shutil.copytree(inputs, folder)
    runs = sorted((folder / "sweep" / "runs").iterdir())
    damage(runs[1] / sweep.SUMMARY)
    loaded = sweep.load_sweep(folder / "sweep.toml")
    pool = InstantRuns()
    sweep.run_sweep(loaded, sweep.expand_grid(loaded), {}, folder / "sweep", pool, threads=1, progress=False)
    assert pool.ran == [runs[1].name]
    assert "lots" not in (folder / "sweep" / sweep.RESULTS).read_text()


def test_a_lock_file_holding_garbage_names_no_pid(inputs, tmp_path, capsys):
    """The lock file is anyone's to write: a second sweep quotes its holder's pid only when it is one."""
    out = tmp_path / "sweep"
    with sweep.locked(out):
        (out / sweep.LOCK).write_bytes(b"12\nerror: forged\x1b[31m" + bytes(range(256)))
        code, err = run_cli(["sweep", inputs / "sweep.toml", "--out", out, "--quiet"], capsys)
    assert code == 2 and "in use by another sweep (pid unknown" in one_error(err)
    assert len(err) == 1 and "forged" not in err[0]
