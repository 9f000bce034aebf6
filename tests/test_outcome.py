"""Ejection counting on constructed states with known answers, and the paper's two lattice cases."""

import numpy as np
import pytest

from taichi_dem.run.outcome import EjectionCounter

R = 27e-6
M = 7.4e-10
TOP = 5.4e-4
G = (0.0, 0.0, -9.81)


def _counter(n, gravity=G):
    return EjectionCounter(TOP, incident=n - 1, impact_speed=0.6, gravity=gravity, names={"incident": n - 1},
                           mass=np.full(n, M))


def _update(counter, position, velocity, n_contacts, touched=True):
    n = len(position)
    return counter.update(1e-6, np.asarray(position, float), np.asarray(velocity, float), np.full(n, R),
                          np.full(n, M), np.asarray(n_contacts), touched)


def test_free_particle_flying_away_counts():
    c = _counter(2)
    decided = _update(c, [[0, 0, TOP - R], [0, 0, TOP + 2 * R]], [[0, 0, 0], [0, 0, 0.5]], [1, 0])
    assert decided and c.summary()["ejected_count"] == 1
    assert c.summary()["incident"]["stuck"] is False
    assert c.summary()["incident"]["rebound_speed"] == pytest.approx(0.5)


def test_resting_particle_does_not_count():
    c = _counter(2)
    decided = _update(c, [[0, 0, TOP - R], [0, 0, TOP + R]], [[0, 0, 0], [0, 0, 1e-4]], [1, 1])
    assert decided and c.summary()["ejected_count"] == 0 and c.summary()["incident"]["stuck"]


def test_particle_stuck_by_adhesion_does_not_count():
    """In contact and moving up slowly (vibrating on its adhesive contact): not ejected."""
    c = _counter(2)
    _update(c, [[0, 0, TOP - R], [0, 0, TOP + R]], [[0, 0, 0], [0, 0, 0.03]], [1, 1])
    assert c.summary()["ejected_count"] == 0


def test_too_slow_to_rise_a_diameter_does_not_count():
    c = _counter(2)
    v = 0.9 * np.sqrt(2 * 9.81 * 2 * R)                 # rise below one diameter
    _update(c, [[0, 0, TOP - R], [0, 0, TOP + 1.5 * R]], [[0, 0, 0], [0, 0, v]], [1, 0])
    assert c.summary()["ejected_count"] == 0


def test_without_gravity_any_upward_speed_counts():
    c = _counter(2, gravity=(0.0, 0.0, 0.0))
    _update(c, [[0, 0, TOP - R], [0, 0, TOP + 1.5 * R]], [[0, 0, 0], [0, 0, 1e-3]], [1, 0])
    assert c.summary()["ejected_count"] == 1


def test_rising_out_of_a_hollow_is_followed_to_the_surface():
    """Below the surface, free, rising fast enough and nothing in the way: counted, with the
    speed it will have at the surface (v^2 = v0^2 - 2 g climb)."""
    c = _counter(2)
    z = TOP - 0.5 * R                                  # lowest point 1.5 R below the surface
    v0 = 0.1
    decided = _update(c, [[5 * R, 0, TOP - R], [0, 0, z]], [[0, 0, 0], [0, 0, v0]], [1, 0])
    assert decided
    record = c.summary()["ejected"][0]
    assert record["predicted"]
    assert record["speed"] == pytest.approx(np.sqrt(v0 ** 2 - 2 * 9.81 * 1.5 * R), rel=1e-9)


def test_blocked_path_is_not_predicted():
    c = _counter(2)
    decided = _update(c, [[0, 0, TOP + 1.5 * R], [0, 0, TOP - 0.5 * R]], [[0, 0, 0], [0, 0, 0.1]], [0, 0])
    assert not decided and c.summary()["ejected_count"] == 0


@pytest.mark.parametrize("speed,stuck", [(0.2, True), (0.6, False)])
def test_paper_lattice_cases(speed, stuck, taichi_runtime):
    """The paper's numerical cases (10x10x10 bronze lattice, landing in the hollow, at the
    case files' dt): sticks at 0.2 m/s, rebounds at 0.6 m/s. The incident starts 1e-8 m above
    its first touch instead of the files' 1e-6 m, which skips most of 40,000 (0.2 m/s) and
    13,000 (0.6 m/s) steps of free flight; gravity over the 1e-6 m adds g t = 5e-5 m/s to the
    landing speed at 0.2 m/s (2.5e-4 of it), far from either threshold."""
    from pathlib import Path

    from taichi_dem import Simulation, load_scene

    case = Path(__file__).resolve().parent.parent / "cases" / f"paper_lattice_v{speed}.toml"
    s = Simulation(load_scene(case, ["impact.height=1e-8"])).run()
    assert s["outcome"]["decided"]
    assert s["outcome"]["incident"]["stuck"] is stuck
    assert s["outcome"]["ejected_count"] == (0 if stuck else 1)


def test_turning_point_of_a_rebound_is_not_quiet():
    """At full compression the incident is at rest, but its contacts hold more elastic energy than
    adhesion binds: it will spring back, so nothing is decided yet."""
    c = _counter(2)
    impact_energy = 0.5 * M * 0.6 ** 2
    position = [[0, 0, TOP - R], [0, 0, TOP + R]]
    still = [[0, 0, 0], [0, 0, 0]]
    assert not _update_energy(c, position, still, [1, 1], [0.0, 0.3 * impact_energy])
    assert _update_energy(c, position, still, [1, 1], [0.0, -0.3 * impact_energy])   # bound: stuck
    assert c.summary()["incident"]["stuck"]


def _update_energy(counter, position, velocity, n_contacts, free_energy):
    n = len(position)
    return counter.update(1e-6, np.asarray(position, float), np.asarray(velocity, float), np.full(n, R),
                          np.full(n, M), np.asarray(n_contacts), True, np.asarray(free_energy, float))


def test_slow_rebound_below_the_quiet_threshold_still_counts():
    """e = 0.08: the rebounding incident carries under 1 % of the impact energy, but it flies out."""
    c = _counter(2)
    v = 0.08 * 0.6
    assert _update(c, [[5 * R, 0, TOP - R], [0, 0, TOP - 0.9 * R]], [[0, 0, 0], [0, 0, v]], [1, 0])
    assert not c.summary()["incident"]["stuck"]


def test_ejections_after_the_decision_are_still_counted():
    """A run that goes on past its decision (stop_when_decided = false) keeps counting."""
    c = _counter(3)
    assert _update(c, [[0, 0, TOP - R], [3 * R, 0, TOP - R], [0, 0, TOP + R]],
                   [[0, 0, 0], [0, 0, 0], [0, 0, 1e-4]], [1, 1, 1])
    decided_at = c.summary()["decided_time"]
    late = c.update(2e-6, np.array([[0, 0, TOP - R], [3 * R, 0, TOP + 2 * R], [0, 0, TOP + R]], float),
                    np.array([[0, 0, 0], [0, 0, 0.5], [0, 0, 0]], float), np.full(3, R), np.full(3, M),
                    np.array([1, 0, 1]), True)
    assert late and c.summary()["ejected_count"] == 1 and c.summary()["ejected"][0]["index"] == 1
    assert c.summary()["decided_time"] == decided_at


def test_an_undecided_outcome_says_why():
    c = _counter(2)
    speed = 0.3                      # in contact and far above the quiet energy
    assert not _update(c, [[0, 0, TOP - R], [0, 0, TOP + R]], [[0, 0, 0], [0, 0, speed]], [1, 1])
    summary = c.summary()
    assert summary["decided"] is False and summary["incident"]["stuck"] is True
    assert summary["undecided_reason"].startswith("particle 1 (in contact)")


def test_a_bed_sphere_loaded_at_rest_is_quiet_until_the_impact_adds_to_it():
    """A sphere under the load of its neighbours stores elastic energy above the threshold at t = 0
    without being able to leave; what counts is what it gains from the impact."""
    c = _counter(2)
    threshold = 0.01 * 0.5 * M * 0.6 ** 2
    resting = [3.0 * threshold, 0.0]
    c.set_resting([resting[0], 0.5 * M * 0.6 ** 2])     # the incident's own t = 0 energy is its impact energy
    position = [[0, 0, TOP - R], [0, 0, TOP + R]]
    still = [[0, 0, 0], [0, 0, 0]]
    assert not _update_energy(c, position, still, [1, 1], [resting[0] + 1.5 * threshold, 0.0])
    assert "above its resting energy" in c.summary()["undecided_reason"]
    assert _update_energy(c, position, still, [1, 1], [resting[0] + 0.5 * threshold, -threshold])
    restored = _counter(2)
    restored.restore(c.state())
    assert np.array_equal(restored.resting, c.resting) and restored.resting[1] == 0.0
