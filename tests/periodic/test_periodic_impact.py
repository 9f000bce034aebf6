"""An impact across the periodic boundary is the same impact as in the middle of the box.

The bed is a 4 x 4 x 2 simple-cubic lattice of touching spheres that fills its periodic box
exactly, so shifting it by two spacings in x and y gives the same bed: the hollow at the box's
corner, where four spheres meet across both boundaries, is the hollow in its middle. An oblique
incident (30 degrees, 1 m/s, the paper's effects) aimed next to the corner hollow crosses the
boundary on its way in; the same shot aimed next to the middle hollow never meets it (with a
skin of 2 um the wrapping grid has 3 cells a period, the fewest allowed). Outcome and
trajectory must agree (to rounding: the spheres' ids and so the order of the sums differ). The run
at the corner also writes frames and checkpoints: frames show the spheres in the box, tracks.csv
follows the incident across the boundary without a jump, its checkpoints carry the images, and
(`-m slow`) a resume from its last checkpoint ends bit-identical.
"""

import json
import math
import shutil

import meshio
import numpy as np
import pytest

from periodic_scenes import bed_file, raw_scene, scene

DIAMETER = 54e-6
CELLS = 4                                  # spheres per row: the period is 4 spacings
PERIOD = CELLS * DIAMETER
AIM = (0.175 * DIAMETER, -0.15 * DIAMETER)  # m, from a hollow: the corner shot starts just before x = L
EFFECTS = ("hertz", "gravity", "plasticity", "adhesion", "friction")
EVERY = 500                                # steps between frames and checkpoints
END_TIME = 5e-6                            # s: the outcome is decided before, the last checkpoint is not the end


def _lattice():
    centres = (np.arange(CELLS) + 0.5) * DIAMETER
    x, y, z = np.meshgrid(centres, centres, (np.arange(2) + 0.5) * DIAMETER, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def _raw(path, offset):
    impact = {"speed": 1.0, "diameter": DIAMETER, "material": "bronze", "offset": list(offset), "height": 2e-6,
              "angle": 30.0}
    # a thin skin: the lists are rebuilt (and the positions wrapped) while the incident flies
    return raw_scene(path.name, effects=EFFECTS, end_time=END_TIME, impact=impact,
                     simulation={"stop_when_decided": False, "skin": 2e-6},
                     output={"track_every": 10, "frames_every": EVERY, "checkpoint_every": EVERY})


@pytest.fixture(scope="module")
def runs(tmp_path_factory, taichi_runtime):
    from taichi_dem import Simulation

    folder = tmp_path_factory.mktemp("periodic_impact")
    path = bed_file(folder / "lattice.npz", _lattice(), np.full(2 * CELLS * CELLS, 0.5 * DIAMETER),
                    [0.0, 0.0, 0.0], [PERIOD, PERIOD, 2.0 * DIAMETER])
    half = 0.5 * PERIOD                     # the offsets are from the box's middle
    out = {}
    for name, offset in (("middle", AIM), ("corner", (AIM[0] - half, AIM[1] - half))):
        sim = Simulation(scene(_raw(path, offset), folder))
        assert sim.n_steps % EVERY, "the last checkpoint must come before the end, to resume from it"
        summary = sim.run(out_dir=folder / name)
        out[name] = (folder / name, summary, sim)
    return out


def _tracks(folder, name="incident"):
    rows = [line.split(",") for line in (folder / "tracks.csv").read_text().splitlines()]
    header, rows = rows[0], [r for r in rows[1:] if r[1] == name]
    return {key: np.array([float(r[k]) for r in rows]) for k, key in enumerate(header) if key != "name"}


def test_the_corner_shot_crosses_the_boundary(runs):
    folder, summary, sim = runs["corner"]
    assert sim.engine.cfg.grid_dims[:2] == (3, 3)       # the fewest cells a period may have
    x = _tracks(folder)["x"]
    assert x.min() < 0.0 < x.max() or x.min() < PERIOD < x.max()   # its path goes on beyond the box...
    assert np.max(np.abs(np.diff(x))) < 1e-7  # ...without a jump of a period
    assert summary["outcome"]["decided"]


def test_an_impact_across_the_boundary_equals_the_impact_inside(runs):
    _, middle, _ = runs["middle"]
    _, corner, _ = runs["corner"]
    a, b = middle["outcome"], corner["outcome"]
    assert a["decided"] and b["decided"] and b["decided_time"] == a["decided_time"]
    assert a["ejected_count"] == b["ejected_count"] >= 1
    assert not a["incident"]["stuck"] and not b["incident"]["stuck"]          # it rebounds
    assert b["incident"]["rebound_speed"] == pytest.approx(a["incident"]["rebound_speed"], rel=1e-9)
    ta, tb = _tracks(runs["middle"][0]), _tracks(runs["corner"][0])
    np.testing.assert_array_equal(ta["time"], tb["time"])
    for axis in ("x", "y", "z"):
        # the corner shot's path is the middle one's moved by half a period (or one and a half)
        start = tb[axis][0] - ta[axis][0]
        expected = 0.0 if axis == "z" else 0.5 * PERIOD
        assert abs(start) % PERIOD == pytest.approx(expected, abs=1e-12 * DIAMETER)
        np.testing.assert_allclose(tb[axis] - ta[axis], start, rtol=0, atol=1e-12 * DIAMETER)
        np.testing.assert_allclose(tb["v" + axis], ta["v" + axis], rtol=0, atol=1e-9)
    assert middle["energy"]["parts_final"] == pytest.approx(corner["energy"]["parts_final"], rel=1e-9, abs=1e-22)


def test_frames_show_the_spheres_in_the_box(runs):
    folder, summary, _ = runs["corner"]
    frames = sorted((folder / "frames").glob("frame_*.vtu"))
    assert len(frames) >= 3
    for frame in frames:
        points = meshio.read(frame).points
        assert np.all((points[:, :2] >= 0.0) & (points[:, :2] < PERIOD))
        contacts = meshio.read(str(frame).replace("frame_", "contacts_"))
        ends = contacts.points[contacts.cells[0].data]
        length = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
        # every line joins touching spheres, those across the boundary through the nearest image
        assert len(length) >= 2 * CELLS * CELLS and np.all(length < DIAMETER * (1 + 1e-6))
    final = summary["tracked"]["incident"]["final_position"]          # the path, as tracks.csv gives it
    assert final[0] == pytest.approx(_tracks(folder)["x"][-1], abs=1e-7)


def test_a_periodic_checkpoint_carries_the_images_and_the_box(runs, tmp_path):
    from taichi_dem.errors import SceneError
    from taichi_dem.io import checkpoint

    folder, summary, sim = runs["corner"]
    arrays, meta = checkpoint.load(folder / "final.npz")
    np.testing.assert_array_equal(arrays["periodic.image"], sim.engine.box.image.to_numpy())
    assert np.any(arrays["periodic.image"] != 0) and meta["period"] == {"origin": [0.0, 0.0],
                                                                        "period": [PERIOD, PERIOD]}
    checkpoint.check_matches(folder, arrays, sim.scene, sim.assembly, 1, meta)
    for damage, words in ((lambda a, m: a.pop("periodic.image"), "lacks 'periodic.image'"),
                          (lambda a, m: m.update(period={"origin": [0.0, 0.0], "period": [PERIOD, -1.0]}),
                           "metadata 'period'")):
        a, m = dict(arrays), json.loads(json.dumps(meta))
        damage(a, m)
        checkpoint.save(tmp_path / "damaged.npz", a, m)
        with pytest.raises(SceneError, match=words):
            checkpoint.load(tmp_path / "damaged.npz")
    walled = {k: v for k, v in arrays.items() if k != "periodic.image"}
    with pytest.raises(SceneError, match="lacks the periodic images"):
        checkpoint.check_matches(folder, walled, sim.scene, sim.assembly, 1, None)


@pytest.mark.slow
def test_a_resumed_periodic_run_ends_bit_identical(runs, tmp_path):
    from taichi_dem.io import checkpoint
    from taichi_dem.run.simulation import resume_run

    folder, summary, sim = runs["corner"]
    part = tmp_path / "part"
    shutil.copytree(folder, part)
    (part / "summary.json").unlink()
    arrays, meta = checkpoint.load(part)
    assert 0 < int(arrays["step"]) < summary["steps"]
    assert np.any(arrays["periodic.image"] != 0) and meta["period"]["period"] == [PERIOD, PERIOD]
    _, resumed = resume_run(part)
    for key in ("steps", "tracked", "outcome"):
        assert resumed[key] == summary[key]
    assert (part / "tracks.csv").read_text() == (folder / "tracks.csv").read_text()
    end_a, _ = checkpoint.load(folder / "final.npz")
    end_b, _ = checkpoint.load(part / "final.npz")
    for name in ("state.position", "state.velocity", "periodic.image"):
        np.testing.assert_array_equal(end_a[name], end_b[name])
