"""Rotation, the tangential spring and rolling resistance against rigid-body closed forms
(docs/physics.md sec. 10); expected values are computed here from the formulas."""

import math

import numpy as np
import pytest

from builders import BRONZE, e_star, floor, scene, sphere, sphere_mass

D = 55e-6
R = D / 2
G = 1000 * 9.81                 # m/s^2: a strong gravity keeps the runs short
TANGENTIAL = ("friction", "tangential_spring", "tangential_spring_rescaled")


def _one_default(keep):
    """The tangential laws, with all but `keep` run only with -m slow (the default run stays short)."""
    return [t if t == keep else pytest.param(t, marks=pytest.mark.slow) for t in TANGENTIAL]


def _ball_on_floor(tangential, v0, end_time, material=None, extra=(), vz=0.0, z=R, gravity=G):
    effects = ("hertz", "gravity", tangential, "rotation", *extra)
    materials = {"bronze": dict(BRONZE, **(material or {}))}
    return scene([sphere((0.0, 0.0, z), (v0, 0.0, vz), D, name="ball")], walls=[floor()], effects=effects,
                 materials=materials, end_time=end_time, gravity=(0.0, 0.0, -gravity), track_every=20)


def _tracks(sim):
    rows = np.array([row[:1] + row[2:8] for row in sim.track_rows], dtype=float)   # t, x, y, z, vx, vy, vz
    return rows


@pytest.mark.parametrize("tangential", _one_default("friction"))
def test_sliding_sphere_ends_rolling_at_five_sevenths(tangential, taichi_runtime):
    from taichi_dem import Simulation

    v0, mu = 0.1, BRONZE["friction"]
    sliding_time = 2 * v0 / (7 * mu * G)
    sim = Simulation(_ball_on_floor(tangential, v0, 4 * sliding_time))
    mass = BRONZE["density"] * math.pi * D ** 3 / 6
    inertia = 0.4 * mass * R ** 2
    start_momentum = mass * v0 * R
    momenta, spins, speeds = [], [], []

    def sample():
        x = sim.engine.state.position.to_numpy()[0]
        v = sim.engine.state.velocity.to_numpy()[0]
        w = sim.engine.state.angular_velocity.to_numpy()[0]
        momenta.append(x[2] * mass * v[0] + inertia * w[1])      # about the contact point on the floor
        speeds.append(v[0])
        spins.append(w[1])

    sample()
    steps = sim.n_steps // 40
    for _ in range(40):
        sim.advance(steps)
        sample()
    speeds, spins = np.array(speeds), np.array(spins)
    rolling = slice(len(speeds) // 2, None)                    # well after the sliding has stopped
    assert np.mean(speeds[rolling]) == pytest.approx(5 / 7 * v0, rel=1e-2)
    assert np.mean(spins[rolling]) * R == pytest.approx(np.mean(speeds[rolling]), rel=1e-2)
    assert np.max(np.abs(np.array(momenta) - start_momentum)) < 2e-3 * start_momentum


def test_rolling_resistance_decelerates_at_five_sevenths_mu_r_g(taichi_runtime):
    """Started rolling without slip (angular_velocity = v0 / R), it slows at 5/7 mu_r g."""
    from taichi_dem import Simulation

    v0, mu_r = 0.1, 0.02
    deceleration = 5 / 7 * mu_r * G
    end = 0.6 * v0 / deceleration
    ball = dict(sphere((0.0, 0.0, R), (v0, 0.0, 0.0), D, name="ball"), angular_velocity=[0.0, v0 / R, 0.0])
    effects = ("hertz", "gravity", "tangential_spring", "rotation", "rolling_resistance")
    sim = Simulation(scene([ball], walls=[floor()], effects=effects,
                           materials={"bronze": dict(BRONZE, rolling_friction=mu_r)}, end_time=end,
                           gravity=(0.0, 0.0, -G), track_every=20))
    summary = sim.run()
    t, vx = _tracks(sim)[:, 0], _tracks(sim)[:, 4]
    window = t > 0.1 * end                   # past the first settling of the contact
    slope = np.polyfit(t[window], vx[window], 1)[0]
    assert -slope == pytest.approx(deceleration, rel=2e-2)
    w = summary["tracked"]["ball"]["final_angular_velocity"][1]
    assert w * R == pytest.approx(summary["tracked"]["ball"]["final_velocity"][0], rel=1e-2)   # still rolling


def test_twisting_resistance_spins_down_at_its_sliding_torque(taichi_runtime):
    """Spun about the vertical on a floor, resting at Hertz's overlap under m g, a sphere slows at
    (3 pi / 16) mu a m g / I, a = sqrt(R delta): full slip over the Hertz contact disc."""
    from taichi_dem import Simulation

    mu, w0 = 0.2, 2000.0
    mass = sphere_mass(D, BRONZE)
    overlap = (3.0 * mass * G / (4.0 * e_star(BRONZE) * math.sqrt(R))) ** (2.0 / 3.0)
    torque = 3.0 * math.pi / 16.0 * mu * math.sqrt(R * overlap) * mass * G
    deceleration = torque / (0.4 * mass * R * R)
    end = 0.2 * w0 / deceleration
    ball = dict(sphere((0.0, 0.0, R - overlap), (0.0, 0.0, 0.0), D, name="ball"), angular_velocity=[0.0, 0.0, w0])
    effects = ("hertz", "gravity", "tangential_spring", "rotation", "twisting_resistance")
    sim = Simulation(scene([ball], walls=[floor()], effects=effects, materials={"bronze": dict(BRONZE, friction=mu)},
                           end_time=end, gravity=(0.0, 0.0, -G), track_every=20))
    summary = sim.run()
    w = summary["tracked"]["ball"]["final_angular_velocity"]
    assert w[2] == pytest.approx(w0 - deceleration * end, rel=1e-3)
    assert abs(w[0]) + abs(w[1]) < 1e-9 * w0                   # a twist, no rolling
    assert summary["tracked"]["ball"]["final_velocity"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)


def test_twisting_resistance_holds_a_spin_it_can_stop(taichi_runtime):
    """Below its limit the couple stops the spin in one step and keeps it stopped."""
    from taichi_dem import Simulation

    mass = sphere_mass(D, BRONZE)
    overlap = (3.0 * mass * G / (4.0 * e_star(BRONZE) * math.sqrt(R))) ** (2.0 / 3.0)
    ball = dict(sphere((0.0, 0.0, R - overlap), (0.0, 0.0, 0.0), D, name="ball"), angular_velocity=[0.0, 0.0, 1e-3])
    effects = ("hertz", "gravity", "tangential_spring", "rotation", "twisting_resistance")
    sim = Simulation(scene([ball], walls=[floor()], effects=effects, end_time=2e-7, gravity=(0.0, 0.0, -G)))
    summary = sim.run()
    assert summary["tracked"]["ball"]["final_angular_velocity"][2] == 0.0


@pytest.mark.parametrize("tangential", _one_default("tangential_spring"))
def test_oblique_impact_in_gross_sliding(tangential, taichi_runtime):
    """v_t' = v_t - mu (1 + e) v_n and omega' = 5/2 mu (1 + e) v_n / R while sliding throughout."""
    from taichi_dem import Simulation

    vn, vt, mu = 0.2, 1.0, 0.1
    assert vt / vn > 3.5 * mu * 2                               # gross sliding for any e <= 1
    sim = Simulation(_ball_on_floor(tangential, vt, 2e-6, {"friction": mu}, vz=-vn, z=R + 1e-8, gravity=0.0))
    sim.run()
    v = sim.engine.state.velocity.to_numpy()[0]
    w = sim.engine.state.angular_velocity.to_numpy()[0]
    assert sim.engine.state.n_contacts.to_numpy()[0] == 0 and v[2] > 0.0     # it has bounced off
    e = v[2] / vn
    assert v[0] == pytest.approx(vt - mu * (1 + e) * vn, rel=2e-2)
    assert w[1] == pytest.approx(2.5 * mu * (1 + e) * vn / R, rel=2e-2)


def test_rotation_off_allocates_nothing_and_changes_nothing(taichi_runtime):
    from taichi_dem import Simulation

    sim = Simulation(scene([sphere((0.0, 0.0, R), (0.1, 0.0, 0.0), D)], walls=[floor()],
                           effects=("hertz", "gravity", "friction"), end_time=1e-6, gravity=(0, 0, -G)))
    assert not hasattr(sim.engine.state, "angular_velocity")
    assert sim.run()["energy"]["parts_final"]["rotational"] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("speed,rebounds", [(0.2, False), (0.6, True), (1.3, True), (2.0, True)])
def test_paper_lattice_with_rotation_and_spring(speed, rebounds, taichi_runtime):
    """The paper's lattice case (its dt) with rotation and the tangential spring instead of the
    paper's friction: it still sticks at 0.2 m/s and rebounds from 0.6 m/s on, decided within 20 us.
    (Measured: rebound 0.116 / 0.151 / 0.150 m/s at 0.6 / 1.3 / 2.0 m/s.)"""
    from pathlib import Path

    from taichi_dem import Simulation, load_scene

    case = Path(__file__).resolve().parent.parent / "cases" / "paper_lattice_v0.6.toml"
    scene = load_scene(case, ['simulation.effects=["hertz","gravity","plasticity","adhesion","tangential_spring",'
                              '"rotation"]', f"impact.speed={speed}"])
    outcome = Simulation(scene).run()["outcome"]
    assert outcome["decided"] and outcome["decided_time"] < 2e-5
    assert outcome["incident"]["stuck"] is (not rebounds)


def test_a_rotating_run_writes_its_spin(tmp_path, taichi_runtime):
    """tracks.csv gains wx, wy, wz and the frames an angular_velocity with rotation on."""
    import csv

    import meshio

    from taichi_dem import Simulation

    from taichi_dem import scene_from_dict

    raw = dict(_ball_on_floor("friction", 0.1, 2e-6).raw, output={"track_every": 20, "frames_every": 500})
    sim = Simulation(scene_from_dict(raw))
    summary = sim.run(tmp_path / "out")
    with open(tmp_path / "out" / "tracks.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[-3:] == ["wx", "wy", "wz"]
    spins = [float(row["wy"]) for row in rows]
    assert spins[0] == 0.0 and 0.0 < spins[-1] <= summary["tracked"]["ball"]["final_angular_velocity"][1]
    frame = sorted((tmp_path / "out" / "frames").glob("frame_*.vtu"))[-1]
    spin = meshio.read(frame).point_data["angular_velocity"]
    assert spin.shape == (1, 3) and spin[0, 1] > 0.0
