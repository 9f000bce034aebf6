"""pack, export and plot from the command line."""

import json

import meshio
import numpy as np

from builders import lattice_impact, write_scene
from taichi_dem import cli


def test_pack_lattice_and_export(tmp_path, capsys):
    bed = tmp_path / "bed.npz"
    assert cli.main(["pack", "lattice", "--nx", "3", "--ny", "3", "--nz", "2", "--diameter", "54e-6",
                     "--out", str(bed), "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["n"] == 18
    assert cli.main(["export", str(bed), str(tmp_path / "bed.vtu")]) == 0
    mesh = meshio.read(tmp_path / "bed.vtu")
    np.testing.assert_array_equal(mesh.point_data["radius"], np.full(18, 27e-6))


def test_pack_random_refuses_impossible_porosity(tmp_path, capsys):
    assert cli.main(["pack", "random", "--porosity", "0.2", "--n", "500", "--out", str(tmp_path / "b.npz")]) == 2
    err = capsys.readouterr().err
    assert "porosity" in err and "0.2" in err
    assert not (tmp_path / "b.npz").exists()


def _scene(tmp_path, capacity):
    return write_scene(tmp_path / "scene.toml", lattice_impact(
        end_time=3e-6, effects=("hertz", "plasticity"), simulation={"neighbour_capacity": capacity},
        bed={"settle": False}))


def test_run_export_and_plots(tmp_path, capsys, taichi_runtime):
    path = _scene(tmp_path, 16)
    out = tmp_path / "run"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet", "--checkpoint-every", "100"]) == 0
    assert cli.main(["export", str(out), str(tmp_path / "state.vtu")]) == 0
    mesh = meshio.read(tmp_path / "state.vtu")
    assert mesh.points.shape == (28, 3) and "ejected" in mesh.point_data
    assert cli.main(["plot", "fig5", str(out), "--out", str(tmp_path / "fig5.png")]) == 0
    assert (tmp_path / "fig5.png").stat().st_size > 1000


def test_fig10_plot_from_results_table(tmp_path):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "results.csv").write_text(
        "impact.speed,impact.offset,run_id,status,ejected_count,stuck,rebound_speed,wall_time_s,error\n"
        "0.2,\"[0.0, 0.0]\",0000-a,ok,0,true,,1.0,\n0.2,\"[1e-5, 0.0]\",0001-b,ok,1,false,0.05,1.0,\n"
        "1.2,\"[0.0, 0.0]\",0002-c,ok,2,false,0.2,1.0,\n")
    from taichi_dem.studies.plot import read_results, speed_table

    table = speed_table(read_results(sweep))
    assert table[0][:2] == (0.2, 0.5) and table[1][:2] == (1.2, 2.0)
    assert cli.main(["plot", "fig10", str(sweep), "--out", str(tmp_path / "fig10.png")]) == 0
    assert (tmp_path / "fig10.png").exists()


def test_fig10_prints_its_table(tmp_path, capsys):
    """Per speed: runs, mean (SD) and range of the ejected count, incident stayed, undecided."""
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "results.csv").write_text(
        "impact.speed,run_id,status,decided,ejected_count,stuck,rebound_speed,wall_time_s,error\n"
        "0.2,0000-a,ok,false,0,true,,1.0,\n0.2,0001-b,ok,true,0,true,,1.0,\n0.2,0002-c,ok,true,3,false,0.1,1.0,\n"
        "1.2,0003-d,ok,true,2,false,0.2,1.0,\n1.2,0004-e,failed,,,,,,boom\n")
    assert cli.main(["plot", "fig10", str(sweep), "--out", str(tmp_path / "fig10.png")]) == 0
    lines = capsys.readouterr().out.splitlines()
    sd = (((0 - 1) ** 2 * 2 + (3 - 1) ** 2) / 3) ** 0.5
    assert f"| 0.2 | 3 | 1.00 ({sd:.2f}) | 0-3 | 2/3 | 1/3 |" in lines
    assert "| 1.2 | 1 | 2.00 (0.00) | 2-2 | 0/1 | 0/1 |" in lines
