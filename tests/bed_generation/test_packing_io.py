import json
import os

import meshio
import numpy as np
import pytest

from packing import Bed, PackingError, cubic_lattice, load_bed, save_bed


def awkward_bed(periodic=False):
    """Coordinates and radii whose float64 bits do not survive a short decimal print."""
    rng = np.random.default_rng(11)
    lattice = cubic_lattice(4, 3, 5, 54e-6)
    return Bed(
        positions=lattice.positions + rng.normal(0.0, 1e-7, lattice.positions.shape),
        radii=lattice.radii * rng.uniform(0.9, 0.99, lattice.n),
        box_min=lattice.box_min,
        box_max=lattice.box_max,
        periodic=periodic,
        seed=123,
        params={"kind": "test", "porosity": 0.48, "nested": {"list": [1, 2.5, None]}},
    )


@pytest.mark.parametrize("suffix", [".npz", ".vtu", ".xdmf"])
@pytest.mark.parametrize("periodic", [False, True])
def test_round_trip_is_exact(tmp_path, suffix, periodic):
    bed = awkward_bed(periodic)
    path = tmp_path / f"bed{suffix}"
    save_bed(bed, path)
    loaded = load_bed(path)
    np.testing.assert_array_equal(loaded.positions, bed.positions)
    np.testing.assert_array_equal(loaded.radii, bed.radii)
    np.testing.assert_array_equal(loaded.box_min, bed.box_min)
    np.testing.assert_array_equal(loaded.box_max, bed.box_max)
    assert loaded.periodic is periodic
    assert loaded.seed == 123
    assert loaded.params == bed.params
    assert sorted(os.listdir(tmp_path)) == [path.name]


def test_npz_holds_the_documented_arrays(tmp_path):
    bed = awkward_bed()
    save_bed(bed, tmp_path / "bed.npz")
    with np.load(tmp_path / "bed.npz") as data:
        assert {"positions", "radii", "box_min", "box_max", "periodic"} <= set(data.files)
        np.testing.assert_array_equal(data["positions"], bed.positions)
        assert json.loads(str(data["params"])) == bed.params


def test_vtu_is_readable_by_meshio(tmp_path):
    bed = awkward_bed()
    save_bed(bed, tmp_path / "bed.vtu")
    mesh = meshio.read(tmp_path / "bed.vtu")
    np.testing.assert_array_equal(mesh.points, bed.positions)
    np.testing.assert_array_equal(mesh.point_data["radius"], bed.radii)
    np.testing.assert_array_equal(mesh.point_data["diameter"], 2.0 * bed.radii)
    assert mesh.cells[0].type == "vertex" and len(mesh.cells[0].data) == bed.n
    np.testing.assert_array_equal(mesh.field_data["box_max"], bed.box_max)


def test_xdmf_is_readable_by_meshio(tmp_path):
    pytest.importorskip("h5py", reason="meshio's XDMF reader imports h5py")
    bed = awkward_bed()
    save_bed(bed, tmp_path / "bed.xdmf")
    mesh = meshio.read(tmp_path / "bed.xdmf")
    np.testing.assert_array_equal(mesh.points, bed.positions)
    np.testing.assert_array_equal(mesh.point_data["radius"], bed.radii)


def test_failed_write_leaves_no_file(tmp_path, monkeypatch):
    def broken_savez(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken_savez)
    with pytest.raises(OSError, match="disk full"):
        save_bed(awkward_bed(), tmp_path / "bed.npz")
    assert os.listdir(tmp_path) == []


def test_failed_write_keeps_the_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "bed.npz"
    save_bed(awkward_bed(), path)
    before = path.read_bytes()
    monkeypatch.setattr(np, "savez", lambda *a, **k: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError):
        save_bed(cubic_lattice(2, 2, 2, 1e-5), path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["bed.npz"]


def test_unknown_suffix_is_refused(tmp_path):
    with pytest.raises(PackingError, match=r"bed\.csv.*\.npz, \.vtu, \.xdmf"):
        save_bed(awkward_bed(), tmp_path / "bed.csv")


def test_missing_file_is_refused(tmp_path):
    with pytest.raises(PackingError, match="does not exist"):
        load_bed(tmp_path / "absent.npz")


def test_bed_is_read_only():
    bed = awkward_bed()
    with pytest.raises(ValueError):
        bed.positions[0, 0] = 1.0
    with pytest.raises(AttributeError):
        bed.seed = 5


@pytest.mark.parametrize(
    "change, fragment",
    [
        ({"positions": np.zeros((3, 2))}, "positions has shape"),
        ({"radii": np.array([1e-5, -1e-5, 1e-5])}, "radii"),
        ({"positions": np.array([[0.0, 0.0, np.nan]] * 3)}, "NaN"),
        ({"box_max": np.array([1.0, 1.0, -1.0])}, "box_max"),
    ],
)
def test_bad_bed_is_refused(change, fragment):
    arguments = {"positions": np.zeros((3, 3)), "radii": np.full(3, 1e-5), "box_min": -np.ones(3), "box_max": np.ones(3)}
    arguments.update(change)
    with pytest.raises(PackingError, match=fragment):
        Bed(**arguments)
