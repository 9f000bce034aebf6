"""Sub-commands a user types: help with units and defaults, typo'd and misplaced options, the plot
figures (energy, sweep, fig5 labels, --dpi), --arch without the device. No simulation runs here."""

import contextlib
import io

import pytest

from taichi_dem import cli

THERMO = ("step,time,kinetic,rotational,elastic,adhesion,gravity,dissipated_plastic,dissipated_friction,total,"
          "dissipated,drift,contacts,coordination,max_overlap_ratio,kinetic_bed,kinetic_incident\n"
          "0,0,1e-10,0,0,0,-5e-12,0,0,9.5e-11,0,0,4,1.0,0,0,1e-10\n"
          "1000,2e-06,4e-11,0,1e-11,-1e-12,-5.1e-12,4e-11,0,4.39e-11,4e-11,-1e-6,6,1.5,0.01,2e-11,2e-11\n")
RESULTS = ("impact.speed,bed.seed,run_id,status,ejected_count,stuck,rebound_speed,wall_time_s,error\n"
           "0.2,0,0000-a,ok,0,true,,1.0,\n0.6,0,0001-b,ok,1,false,0.05,1.0,\n1.2,0,0002-c,ok,2,false,,1.0,\n")


def _cli(argv):
    """(exit status, stdout, stderr) of the CLI in this process; argparse's exits included."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = cli.main([str(a) for a in argv])
        except SystemExit as exc:
            status = exc.code
    return status, out.getvalue(), err.getvalue()


def test_plot_energy_draws_the_thermo_series(tmp_path):
    (tmp_path / "energy.csv").write_text(THERMO)
    status, out, err = _cli(["plot", "energy", tmp_path])
    assert status == 0, err
    assert (tmp_path / "energy.png").stat().st_size > 1000 and "energy.png" in out
    status, _, err = _cli(["plot", "energy", tmp_path, "--out", tmp_path / "e.svg"])
    assert status == 0 and (tmp_path / "e.svg").read_text().lstrip().startswith("<?xml")
    empty = tmp_path / "none"
    empty.mkdir()
    status, _, err = _cli(["plot", "energy", empty])
    assert status == 2 and "has no energy.csv" in err and "thermo_every" in err


def test_plot_sweep_refuses_unknown_and_empty_columns(tmp_path):
    (tmp_path / "results.csv").write_text(RESULTS)
    status, _, err = _cli(["plot", "sweep", tmp_path, "--x", "impact.speed", "--y", "ejected", "--out",
                           tmp_path / "s.png"])
    assert status == 2 and "--y 'ejected' is not a column" in err and "ejected_count" in err
    (tmp_path / "results.csv").write_text(RESULTS.replace(",0.05,", ",,"))
    status, _, err = _cli(["plot", "sweep", tmp_path, "--x", "impact.speed", "--y", "rebound_speed", "--out",
                           tmp_path / "s.png"])
    assert status == 2 and "--y 'rebound_speed' is empty" in err and "ejected_count" in err
    status, _, err = _cli(["plot", "sweep", tmp_path, "--x", "impact.speed", "--out", tmp_path / "s.png",
                           "--dpi", "300"])
    assert status == 0, err
    assert (tmp_path / "s.png").exists()
    status, _, err = _cli(["plot", "sweep", tmp_path, "--x", "impact.speed", "--out", tmp_path / "s.png",
                           "--dpi", "0"])
    assert status == 2 and "--dpi 0" in err


def _grouped_results():
    """bed.porosity x bed.mean x impact.speed x bed.seed; ejected = 10 porosity + 1e5 mean + speed + seed."""
    lines = ["bed.porosity,bed.mean,impact.speed,bed.seed,run_id,status,ejected_count,stuck,rebound_speed,"
             "wall_time_s,error"]
    expected = {}
    for porosity in (0.4, 0.5):
        for mean in (4e-05, 5.5e-05):
            for speed in (0.2, 0.6):
                for seed in (1, 2, 3):
                    count = round(10 * porosity + 1e5 * mean + speed + seed * (1 + speed))
                    lines.append(f"{porosity},{mean},{speed},{seed},{len(lines):04d}-x,ok,{count},false,0.1,1.0,")
                    expected.setdefault((mean, speed), {}).setdefault(porosity, []).append(count)
    return "\n".join(lines) + "\n", expected


def test_plot_sweep_one_curve_per_combination_of_groups(tmp_path, monkeypatch):
    import statistics

    from matplotlib.axes import Axes

    text, expected = _grouped_results()
    (tmp_path / "results.csv").write_text(text)
    drawn, ylabels = [], []
    errorbar, set_ylabel = Axes.errorbar, Axes.set_ylabel
    monkeypatch.setattr(Axes, "errorbar", lambda ax, x, y, **kw: drawn.append((list(x), list(y), kw))
                        or errorbar(ax, x, y, **kw))
    monkeypatch.setattr(Axes, "set_ylabel", lambda ax, label, **kw: ylabels.append(label)
                        or set_ylabel(ax, label, **kw))
    status, out, err = _cli(["plot", "sweep", tmp_path, "--x", "bed.porosity", "--group", "bed.mean", "--group",
                             "impact.speed", "--out", tmp_path / "groups.png"])
    assert status == 0, err
    assert (tmp_path / "groups.png").stat().st_size > 1000
    # the printed table: a row per curve and x, with the same means and SDs
    rows = [line for line in out.splitlines() if line.startswith("| 4e-05") or line.startswith("| 5.5e-05")]
    assert len(rows) == 8
    counts = expected[(4e-05, 0.2)][0.4]
    assert rows[0] == (f"| 4e-05 | 0.2 | 0.4 | 3 | {statistics.fmean(counts):.3g} "
                       f"({statistics.pstdev(counts):.3g}) |")
    assert [kw["label"] for _, _, kw in drawn] == [
        "bed.mean = 4e-05, impact.speed = 0.2", "bed.mean = 4e-05, impact.speed = 0.6",
        "bed.mean = 5.5e-05, impact.speed = 0.2", "bed.mean = 5.5e-05, impact.speed = 0.6"]
    for (xs, means, kw), (mean, speed) in zip(drawn, sorted(expected)):
        counts = expected[(mean, speed)]
        assert xs == [0.4, 0.5]
        assert means == pytest.approx([statistics.fmean(counts[p]) for p in xs])
        assert list(kw["yerr"]) == pytest.approx([statistics.pstdev(counts[p]) for p in xs])
    assert "mean ± SD" in ylabels[-1]
    # one --group as before: one curve per value, over the other keys
    drawn.clear()
    status, _, err = _cli(["plot", "sweep", tmp_path, "--x", "bed.porosity", "--group", "impact.speed", "--out",
                           tmp_path / "one.png"])
    assert status == 0, err
    assert [kw["label"] for _, _, kw in drawn] == ["impact.speed = 0.2", "impact.speed = 0.6"]
    status, _, err = _cli(["plot", "sweep", tmp_path, "--x", "bed.porosity", "--group", "bed.std", "--out",
                           tmp_path / "bad.png"])
    assert status == 2 and "--group 'bed.std' is not a column" in err


def test_axis_labels_carry_units():
    from taichi_dem.studies.plot import axis_label

    assert axis_label("impact.speed") == "impact.speed (m/s)"
    assert axis_label("materials.bronze.surface_energy") == "materials.bronze.surface_energy (J/m²)"
    assert axis_label("bed.porosity") == "bed.porosity"


def test_fig5_needs_one_label_per_run(tmp_path):
    status, _, err = _cli(["plot", "fig5", tmp_path / "a", tmp_path / "b", "--label", "only one", "--out",
                           tmp_path / "f.png"])
    assert status == 2 and "--label is given 1 times for 2 run folders" in err


@pytest.mark.parametrize("argv, usage, words", [
    (["pack", "random", "--diameter", "5e-5"], "taichi-dem pack random",
     "--diameter applies to taichi-dem pack lattice"),
    (["run", "scene.toml", "--chekpoint-every", "5"], "taichi-dem run", 'did you mean "--checkpoint-every"?'),
    (["plot", "fig10", "dir", "--out", "f.png", "--speedkey", "x"], "taichi-dem plot fig10",
     'did you mean "--speed-key"?'),
])
def test_a_typo_shows_that_sub_commands_usage(argv, usage, words):
    status, _, err = _cli(argv)
    assert status == 2
    lines = err.strip().splitlines()
    assert lines[0].startswith(f"usage: {usage}") and lines[-1].startswith("error: unrecognized arguments")
    assert words in lines[-1]


@pytest.mark.parametrize("argv, words", [
    (["pack", "lattice", "--help"], ("--diameter", "in m (default 54e-6)", "--nx")),
    (["pack", "random", "--help"], ("--porosity", "(default 0.48)", "--mean", "in m (default 55e-6)")),
    (["plot", "fig5", "--help"], ("µm", "µs", "--label", "--dpi")),
    (["plot", "energy", "--help"], ("energy.csv", "RUN_DIR/energy.png")),
    (["plot", "sweep", "--help"], ("--x", "--y", "rebound_speed (m/s)")),
])
def test_help_of_every_kind_gives_units_and_defaults(argv, words):
    status, out, _ = _cli(argv)
    assert status == 0
    text = " ".join(out.split())
    for word in words:
        assert word in text


def test_arch_without_its_device_is_refused(tmp_path):
    """In its own process: Taichi can be initialised once per process. Only a started Taichi knows the
    device is missing; what it printed on the way (its banner, its fallback warning) is not shown."""
    import os
    import subprocess
    import sys

    from builders import lattice_impact, write_scene

    scene = write_scene(tmp_path / "s.toml", lattice_impact(n=2, end_time=1e-7, effects=("hertz",),
                                                             bed={"settle": False}))
    done = subprocess.run([sys.executable, "-m", "taichi_dem.cli", "run", str(scene), "--out", str(tmp_path / "r"),
                           "--arch", "cuda"], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"))
    if done.returncode == 0:
        pytest.skip("this machine has CUDA")
    assert done.returncode == 2 and done.stdout == ""
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "[Taichi]" not in done.stderr, done.stderr
    assert lines[0].startswith("error: --arch cuda") and "--arch cpu" in lines[0]
    assert not (tmp_path / "r").exists()


def test_pack_hints_name_the_commands_options(tmp_path):
    status, _, err = _cli(["pack", "random", "--n", "10"])
    assert status == 2
    assert err.startswith("error: --n 10 gives a bed") and "--bulk-margin 0" in err and "bulk_margin=" not in err


def test_pack_out_is_checked_first_and_its_folders_made(tmp_path):
    status, _, err = _cli(["pack", "lattice", "--nx", "2", "--ny", "2", "--nz", "2", "--out", tmp_path / "bed.txt"])
    assert status == 2 and "--out" in err and ".npz" in err and not (tmp_path / "bed.txt").exists()
    deep = tmp_path / "new" / "folder" / "bed.npz"
    status, out, err = _cli(["pack", "lattice", "--nx", "2", "--ny", "2", "--nz", "2", "--out", deep])
    assert status == 0, err
    assert deep.is_file() and f"saved {deep}" in out


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_redraws_on_a_terminal_and_tells_an_early_stop():
    from taichi_dem.run.progress import Progress

    stream = _Terminal()
    bar = Progress("run", 10_000, 1e-9, stream=stream)
    bar.update(2_000, force=True)
    bar.close(2_600, "decided at t = 2.6e-06 s (step 2,600)")
    text = stream.getvalue()
    assert text.startswith("run: up to t = 1e-05 s (10,000 steps of 1e-09 s)\n")
    assert "\r" in text and "20.0%" in text
    assert text.rstrip("\n").split("\r")[-1].startswith("run: decided at t = 2.6e-06 s (step 2,600) after ")

    log = io.StringIO()                      # not a terminal: whole lines, no redrawing
    bar = Progress("run", 10_000, 1e-9, stream=log)
    bar.update(5_000, force=True)
    bar.close(10_000)
    assert "\r" not in log.getvalue()
    assert log.getvalue().splitlines()[-1].startswith("run: reached t = 1e-05 s (step 10,000)")
