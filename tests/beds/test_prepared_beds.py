"""Prepared beds: the acceptance report against an independent estimator, the prepared bed file,
the release check, and refusals.

One small bed (250 spheres) is prepared once per session (about 10 s); the acceptance limits of
its scene are relaxed for its size (a 250-sphere bed has a bulk region only ~2 diameters wide,
and more of its spheres touch a wall), the measured numbers are checked exactly."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from bed_estimators import bulk_porosity, coordination, surface_mask
from small_bed import QUIET_LIMIT, SMALL_BED, cli as _cli, file_bed


@pytest.fixture(scope="module")
def prepared(tmp_path_factory, taichi_runtime):
    folder = tmp_path_factory.mktemp("beds")
    (folder / "small.toml").write_text(SMALL_BED)
    (folder / "file.toml").write_text(file_bed("small.npz"))
    assert _cli("prepare", folder / "small.toml", "--out", folder / "small.npz", "--quiet") == 0
    with np.load(folder / "small.npz") as data:
        arrays = {k: data[k] for k in data.files}
    report = json.loads(str(arrays["preparation"]))
    return folder, arrays, report


def test_quiet_limit_is_the_issues_value():
    assert QUIET_LIMIT == pytest.approx(1.53e-14, rel=0.01)


def test_report_has_every_acceptance_key(prepared):
    _, _, report = prepared
    for key in ("coordination_mean", "surface_coordination_mean", "coordination_histogram",
                "surface_coordination_histogram", "contactless_fraction", "contactless_count", "max_force_ratio",
                "check_time", "check_kinetic_max", "check_kinetic_limit", "check_top_move", "bulk_porosity_before",
                "bulk_porosity_after", "wall_time_s", "accepted"):
        assert key in report, key
    assert report["accepted"] and report["failed"] == []
    assert report["check_time"] >= 5e-6
    assert report["check_kinetic_limit"] == pytest.approx(QUIET_LIMIT, rel=1e-9)


def test_coordination_matches_an_independent_count(prepared):
    _, a, report = prepared
    z = coordination(a["positions"], a["radii"], a["box_min"], a["box_max"])
    surface = surface_mask(a["positions"], a["radii"])
    assert report["coordination_mean"] == pytest.approx(z.mean(), abs=1e-12)
    assert report["surface_coordination_mean"] == pytest.approx(z[surface].mean(), abs=1e-12)
    assert report["contactless_count"] == int(np.sum(z == 0))
    assert report["surface_count"] == int(np.sum(surface))
    hist = {str(k): int(c) for k, c in enumerate(np.bincount(z)) if c}
    assert report["coordination_histogram"] == hist
    # what loading achieved on this bed (generated: ~0.1; the limits of the scene are far below)
    assert z.mean() > 2.5 and np.mean(z == 0) <= 0.02


def test_the_loaded_hold_waits_until_every_sphere_has_landed(prepared):
    """This bed has spheres still falling in voids when its load time is up; held loaded at the
    impact Gamma, they land before the release, and none is left without a contact."""
    _, a, report = prepared
    load, switch = report["phases"]["load"], report["phases"]["switch"]
    assert load["contactless"] > 0
    assert switch["contactless"] == 0 and switch["ended"] == "landed" and switch["dropped"]["count"] == 0
    assert switch["time"] > 0.1 * 3e-4 + 10 * report["dt"]      # held past the shortest hold
    assert np.sum(coordination(a["positions"], a["radii"], a["box_min"], a["box_max"]) == 0) == 0


def test_the_load_ends_once_the_bulk_is_down_to_the_target(prepared):
    """Loading stops by porosity, not by time: the bed, generated 0.02 looser, ends no looser than a
    quarter of its tolerance (0.05) above the target, before the longest load (3e-4 s) is up."""
    _, a, report = prepared
    load = report["phases"]["load"]
    assert load["ended"] == "porosity" and load["time"] < 3e-4 - 2 * report["dt"]
    assert load["bulk_porosity"] <= 0.48 + 0.25 * 0.05
    estimate = bulk_porosity(a["positions"], a["radii"], a["box_min"], a["box_max"])
    assert report["bulk_porosity_generated"] > 0.48 + 0.0125
    assert 0.48 - 0.05 <= estimate <= 0.48 + 0.0125 + 1e-3


def test_a_bed_not_at_rest_is_relaxed_again_then_refused(tmp_path, capsys, taichi_runtime):
    """Relaxed for 1 us only, the released bed is still moving in every check: it is relaxed and
    checked bed.settle_relax_tries times, then refused with the key to raise."""
    scene = tmp_path / "restless.toml"
    scene.write_text(SMALL_BED.replace("settle_load_time = 3e-4", "settle_load_time = 1e-5")
                     .replace("settle_max_time = 6e-4", "settle_max_time = 2e-5")
                     .replace("max_force_ratio = 5.0", "max_force_ratio = 0.1")
                     + "settle_relax_time = 1e-6\nsettle_relax_tries = 2\n")
    assert _cli("prepare", scene, "--out", tmp_path / "restless.npz", "--quiet") == 3
    err = capsys.readouterr().err
    assert "not at rest after 2 relaxations of bed.settle_relax_time = 1e-06 s" in err
    assert not (tmp_path / "restless.npz").exists()


def test_a_bed_at_rest_after_its_first_relaxation_is_not_relaxed_again(prepared):
    _, _, report = prepared
    relax = report["phases"]["relax"]
    assert relax["tries"] == 1 and len(relax["each"]) == 1
    assert relax["each"][0]["max_force_ratio"] == report["max_force_ratio"]


@pytest.mark.slow
def test_spheres_still_falling_when_the_hold_is_up_are_dropped_and_land(tmp_path, taichi_runtime):
    """With the hold cut to its shortest, a few spheres are still falling in voids: each is moved
    straight down its free path and lands; none is left without a contact, none overlaps."""
    scene = tmp_path / "short_hold.toml"
    scene.write_text(SMALL_BED.replace("settle_max_time = 6e-4", "settle_max_time = 3e-4"))
    assert _cli("prepare", scene, "--out", tmp_path / "short.npz", "--quiet") == 0
    with np.load(tmp_path / "short.npz") as data:
        a = {k: data[k] for k in data.files}
    dropped = json.loads(str(a["preparation"]))["phases"]["switch"]["dropped"]
    assert dropped["count"] > 0 and dropped["max_fall"] > 1e-6
    assert np.sum(coordination(a["positions"], a["radii"], a["box_min"], a["box_max"]) == 0) == 0
    x, r = a["positions"], a["radii"]
    gap = np.linalg.norm(x[:, None] - x[None], axis=2) - (r[:, None] + r[None])
    np.fill_diagonal(gap, np.inf)
    assert gap.min() > -1e-3 * r.min()


def test_bulk_porosity_matches_an_independent_estimate(prepared):
    _, a, report = prepared
    estimate = bulk_porosity(a["positions"], a["radii"], a["box_min"], a["box_max"])
    assert report["bulk_porosity_after"] == pytest.approx(estimate, abs=0.005)
    assert abs(estimate - 0.48) <= 0.05


def test_file_holds_the_packing_keys_velocities_and_history(prepared):
    _, a, _ = prepared
    n = len(a["radii"])
    for key in ("positions", "radii", "box_min", "box_max"):
        assert a[key].dtype == np.float64
    assert a["positions"].shape == (n, 3) and a["velocities"].shape == (n, 3)
    pairs = a["history_pairs"]
    assert "overlap_max" in json.loads(str(a["history_fields"]))
    # delta* (the largest overlap of a contact) is at least its overlap now, from the positions
    i, j = pairs[:, 0], pairs[:, 1]
    overlap = a["radii"][i] + a["radii"][j] - np.linalg.norm(a["positions"][i] - a["positions"][j], axis=1)
    in_contact = overlap > 0
    assert np.sum(in_contact) > n
    assert np.all(a["history_pair_overlap_max"][in_contact] >= overlap[in_contact] * (1 - 1e-9))


def test_prepared_bed_released_with_no_impact_stays_quiet(prepared):
    folder, a, _ = prepared
    assert _cli("run", folder / "file.toml", "--out", folder / "release", "--quiet") == 0
    summary = json.loads((folder / "release" / "summary.json").read_text())
    assert summary["simulated_time"] == pytest.approx(1e-5, rel=1e-3)
    assert summary["energy"]["parts_final"]["kinetic"] < QUIET_LIMIT
    # loaded as saved, not settled again
    assert summary["settle"]["method"] == "file"
    assert summary["bed"]["top"] == pytest.approx(float(np.max(a["positions"][:, 2] + a["radii"])), rel=1e-12)


def test_a_bed_failing_acceptance_exits_3(tmp_path, capsys, taichi_runtime):
    scene = tmp_path / "fail.toml"
    scene.write_text(SMALL_BED.replace("settle_load_time = 3e-4", "settle_load_time = 1e-5")
                     .replace("settle_max_time = 6e-4", "settle_max_time = 2e-5")
                     .replace("min_coordination = 2.0", "min_coordination = 7.0"))
    assert _cli("prepare", scene, "--out", tmp_path / "fail.npz", "--quiet") == 3
    err = capsys.readouterr().err
    assert "error: the prepared bed failed acceptance" in err and "coordination_mean" in err
    assert not (tmp_path / "fail.npz").exists()


@pytest.mark.parametrize("key, value, words", [
    ("settle_check_time", "1e-6", "bed.settle_check_time"),
    ("compaction", "0.5", "bed.compaction"),
    ("prep_surface_energy", "-1.0", "bed.prep_surface_energy"),
    ("settle_gravity_factor", "0.5", "bed.settle_gravity_factor"),
    ("settle_relax_tries", "0", "bed.settle_relax_tries"),
    ("max_contactless_fraction", "2.0", "bed.max_contactless_fraction"),
    ("settle_max_time", "1e-4", "bed.settle_max_time"),       # below the bed's settle_load_time = 3e-4
])
def test_bad_preparation_keys_exit_2(tmp_path, capsys, key, value, words):
    scene = tmp_path / "bad.toml"
    scene.write_text(SMALL_BED + "")
    assert _cli("prepare", scene, "--out", tmp_path / "x.npz", "--set", f"bed.{key}={value}") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and words in err[0] \
        and f"{float(value):g}".lstrip("-") in err[0]
    assert not (tmp_path / "x.npz").exists()


def test_load_time_defaults_to_4e_4_s_per_0_6_mm_of_bed_above_0_6_mm():
    from taichi_dem.scene.parse import BedSpec

    bed = BedSpec(kind="random", material="bronze")
    assert bed.load_time(0.3e-3) == 4e-4 and bed.load_time(0.6e-3) == 4e-4
    assert math.isclose(bed.load_time(1.5e-3), 1e-3, rel_tol=1e-12)          # 4e-4 s x 1.5 / 0.6
    assert math.isclose(bed.max_settle_time(True, 1.5e-3), 1.5e-3, rel_tol=1e-12)
    assert BedSpec(kind="random", material="bronze", settle_load_time=2e-4).load_time(1.5e-3) == 2e-4


def test_settle_max_time_below_the_default_load_time_exits_2(tmp_path, capsys):
    scene = tmp_path / "bad.toml"
    scene.write_text(SMALL_BED.replace("settle_load_time = 3e-4\n", "").replace("settle_max_time = 6e-4",
                                                                                 "settle_max_time = 1e-4"))
    assert _cli("prepare", scene, "--out", tmp_path / "x.npz") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bed.settle_max_time = 0.0001 s" in err[0] and "0.0004 s (its default" in err[0] \
        and "0.0006 s" in err[0]
    assert not (tmp_path / "x.npz").exists()


def test_prepare_refuses_a_file_bed(prepared, capsys):
    folder, _, _ = prepared
    assert _cli("prepare", folder / "file.toml", "--out", folder / "again.npz") == 2
    assert "bed.kind" in capsys.readouterr().err


SPRING_EFFECTS = '"rotation", "tangential_spring", "rolling_resistance", "twisting_resistance"'


def _with_spring(text):
    text = text.replace('"adhesion", "friction"]', f'"adhesion", {SPRING_EFFECTS}]')
    return text + '\n[materials.bronze]\nrolling_friction = 0.05\n'


@pytest.fixture(scope="module")
def prepared_spring(tmp_path_factory, taichi_runtime):
    """The small bed prepared with rotation and the tangential spring: its history is a vector."""
    folder = tmp_path_factory.mktemp("spring_beds")
    (folder / "small.toml").write_text(_with_spring(SMALL_BED))
    (folder / "file.toml").write_text(_with_spring(file_bed("small.npz")))
    assert _cli("prepare", folder / "small.toml", "--out", folder / "small.npz", "--quiet") == 0
    with np.load(folder / "small.npz") as data:
        return folder, {k: data[k] for k in data.files}


@pytest.mark.slow      # the spring bed's preparation takes ~17 s
def test_spring_bed_file_holds_the_stretch_and_the_spin(prepared_spring):
    _, a = prepared_spring
    n, pairs = len(a["radii"]), a["history_pairs"]
    stretch = a["history_pair_tangential_displacement"]
    assert stretch.shape == (len(pairs), 3) and a["angular_velocities"].shape == (n, 3)
    assert np.count_nonzero(np.linalg.norm(stretch, axis=1)) > n // 2     # the springs hold the bed
    # each pair is stored from both sides: the partner sees the stretch negated
    index = {(int(i), int(j)): m for m, (i, j) in enumerate(pairs)}
    for m, (i, j) in enumerate(pairs[:200]):
        assert np.array_equal(stretch[index[(int(j), int(i))]], -stretch[m])


@pytest.mark.slow      # the spring bed's preparation takes ~17 s
def test_spring_bed_loads_its_stretch_and_spin(prepared_spring):
    import taichi_dem

    folder, a = prepared_spring
    sim = taichi_dem.Simulation(taichi_dem.load_scene(folder / "file.toml"))
    engine, ids = sim.engine, sim.assembly.bed_indices
    assert np.array_equal(engine.state.angular_velocity.to_numpy()[ids], a["angular_velocities"])
    stretch = engine.history.value.tangential_displacement.to_numpy()
    partner = engine.neighbours.partner.to_numpy()
    count = engine.neighbours.partner_count.to_numpy()
    loaded = {(int(ids[i]), int(ids[j])): m for m, (i, j) in enumerate(a["history_pairs"])}
    checked = 0
    for i in ids:
        for k in range(int(count[i])):
            m = loaded.get((int(i), int(partner[i, k])))
            if m is not None:     # as saved, but for the first force evaluation's increment, v_t dt
                saved = a["history_pair_tangential_displacement"][m]
                assert np.linalg.norm(stretch[i, k] - saved) <= 1e-3 * np.linalg.norm(saved) + 1e-18
                checked += 1
    assert checked == len(a["history_pairs"])


@pytest.mark.slow      # the spring bed's preparation takes ~17 s
def test_spring_bed_released_with_no_impact_stays_quiet(prepared_spring):
    folder, _ = prepared_spring
    assert _cli("run", folder / "file.toml", "--out", folder / "release", "--quiet") == 0
    summary = json.loads((folder / "release" / "summary.json").read_text())
    assert summary["settle"]["method"] == "file"
    assert summary["energy"]["parts_final"]["kinetic"] < QUIET_LIMIT
