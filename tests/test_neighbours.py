"""Verlet lists from the cell grid equal a brute-force all-pairs search."""

import numpy as np
import pytest

from builders import scene, sphere
from taichi_dem.engine.grid_layout import capacity_bound


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_neighbour_rows_equal_brute_force(seed, taichi_runtime):
    from taichi_dem import Simulation

    rng = np.random.default_rng(seed)
    n = 300
    diameters = rng.lognormal(np.log(50e-6), 0.3, n)
    box = 12 * 50e-6
    positions = rng.uniform(0, box, (n, 3))
    # keep the configuration legal: drop spheres overlapping beyond the guard bound
    keep = []
    for i in range(n):
        ok = all(np.linalg.norm(positions[i] - positions[j]) > 0.9 * (diameters[i] + diameters[j]) / 2
                 for j in keep)
        if ok:
            keep.append(i)
    parts = [sphere(positions[i], (0, 0, 0), diameters[i]) for i in keep]
    sim = Simulation(scene(parts, end_time=1e-9, gravity=(0, 0, 0)))
    nl = sim.engine.neighbours
    pos = sim.engine.state.position.to_numpy()
    rad = sim.engine.state.radius.to_numpy()
    pairs = nl.brute_force_pairs(pos, rad)
    assert nl.pairs() == pairs
    assert len(nl.pairs()) > 0
    # the rows start as long as the longest brute-force row needs, with a little room, far below
    # the bound for the densest packing of the smallest spheres around the largest
    longest = max(np.bincount([i for i, _ in pairs]))
    capacity = sim.engine.cfg.capacity
    assert longest <= capacity <= 2 * longest < capacity_bound(rad, sim.engine.cfg.skin)
    assert int(nl.needed_capacity[None]) == longest


def test_rebuild_keeps_lists_exact_after_motion(taichi_runtime):
    """After particles have moved (several rebuilds) the rows still equal the brute-force pairs."""
    from taichi_dem import Simulation

    rng = np.random.default_rng(5)
    parts = [sphere(rng.uniform(0, 4e-4, 3), rng.normal(0, 2.0, 3), 40e-6) for _ in range(60)]
    keep = []
    for p in parts:
        if all(np.linalg.norm(np.subtract(p["position"], q["position"])) > 45e-6 for q in keep):
            keep.append(p)
    sim = Simulation(scene(keep, end_time=2e-5, gravity=(0, 0, 0), execution="serial"))
    sim.run()
    nl = sim.engine.neighbours
    assert int(nl.builds[None]) > 2
    # rows are valid for positions within skin/2 of the last build; rebuild now and compare
    sim.engine.rebuild()
    pos = sim.engine.state.position.to_numpy()
    rad = sim.engine.state.radius.to_numpy()
    assert nl.pairs() == nl.brute_force_pairs(pos, rad)


def _three_spheres(capacity, start_gap, execution="auto"):
    """Two spheres flying at a third from both sides, `start_gap` diameters away: its row needs 2
    partners once both are within reach (at once when start_gap is small)."""
    from builders import scene

    d = 50e-6
    x = (1.0 + start_gap) * d
    parts = [sphere((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), d),
             sphere((-x, 0.0, 0.0), (2.0, 0.0, 0.0), d),
             sphere((x, 0.3 * d, 0.0), (-2.0, 0.0, 0.0), d)]
    return scene(parts, effects=("hertz", "plasticity", "friction"), end_time=(start_gap + 0.3) * d / 2.0,
                 gravity=(0, 0, 0), neighbour_capacity=capacity, execution=execution)


@pytest.mark.parametrize("start_gap,when,execution", [
    (1.2, "mid-run", "auto"),
    pytest.param(0.1, "at the first build", "auto", marks=pytest.mark.slow),
    pytest.param(0.1, "at the first build", "parallel", marks=pytest.mark.slow)])
def test_rows_that_overflow_grow_and_change_nothing(start_gap, when, execution, taichi_runtime, monkeypatch):
    """An overflow grows the rows and the run goes on, with the same result as long rows
    (plastic history carried across the growth included); the grown engine's rows are the ones
    from before the cut build, with owned counts that match them."""
    from taichi_dem import Simulation
    from taichi_dem.engine.engine import Engine

    handed_over = []
    grown = Engine.grown

    def spy(engine):
        new = grown(engine)
        nl = new.neighbours
        handed_over.append((nl.partner.to_numpy(), nl.partner_count.to_numpy(), nl.owned_count.to_numpy()))
        return new

    monkeypatch.setattr(Engine, "grown", spy)
    # rows cut short are never used for forces: parallel mode's first force pass sees rows as long
    # as they need (each engine's bound kernel watched on the instance)
    from taichi_dem.engine import pool
    acquire = pool.acquire
    cut_rows_used = []

    def watched(*args, **kwargs):
        engine = acquire(*args, **kwargs)
        forces = engine._forces_parallel

        def forces_seen():
            if int(engine.neighbours.needed_capacity[None]) > engine.cfg.capacity:
                cut_rows_used.append(engine.cfg.capacity)
            forces()

        monkeypatch.setattr(engine, "_forces_parallel", forces_seen)    # (undone: pooled engines are reused)
        return engine

    monkeypatch.setattr(pool, "acquire", watched)

    # long rows: the 2 partners the row needs, from the start; that engine is free again when the
    # short run grows its rows to 2, so the grown engine is the same one, reset (one compile less)
    long_ = Simulation(_three_spheres(2, start_gap, execution))
    s_long = long_.run()
    position, velocity = long_.engine.state.position.to_numpy(), long_.engine.state.velocity.to_numpy()
    max_overlap, n_contacts = long_.engine.state.max_overlap.to_numpy(), long_.engine.state.n_contacts.to_numpy()
    del long_
    short = Simulation(_three_spheres(1, start_gap, execution))
    s_short = short.run()
    assert s_short["status"] == "ok"
    assert s_short["neighbours"]["grown_from"] == [1] and s_long["neighbours"]["grown_from"] == []
    assert short.engine.cfg.capacity == 2
    (partner, count, owned), = handed_over
    for i in range(len(count)):
        row = partner[i, :count[i]]
        assert owned[i] == np.sum(row > i) and np.all(row[:owned[i]] > i)   # higher ids first, all owned
    np.testing.assert_array_equal(short.engine.state.max_overlap.to_numpy(), max_overlap)   # cut rows unused
    np.testing.assert_array_equal(short.engine.state.n_contacts.to_numpy(), n_contacts)
    assert np.max(short.engine.state.max_overlap.to_numpy()) > 0.0        # the spheres did collide
    np.testing.assert_array_equal(short.engine.state.position.to_numpy(), position)
    np.testing.assert_array_equal(short.engine.state.velocity.to_numpy(), velocity)
    assert s_short["energy"]["dissipated"] == s_long["energy"]["dissipated"] > 0.0
    assert cut_rows_used == []


def test_wall_lists_equal_brute_force(taichi_runtime):
    """Each sphere lists exactly the walls whose plane lies within r (1 + tol) + skin of its centre,
    in wall order (six walls of a box, spheres anywhere inside it)."""
    from taichi_dem import Simulation
    from taichi_dem.engine.engine import CONTACT_TOLERANCE

    rng = np.random.default_rng(3)
    side = 8 * 50e-6
    walls = [{"point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "material": "bronze"},
             {"point": [0.0, 0.0, side], "normal": [0.0, 0.0, -1.0], "material": "bronze"},
             {"point": [0.0, 0.0, 0.0], "normal": [1.0, 0.0, 0.0], "material": "bronze"},
             {"point": [side, 0.0, 0.0], "normal": [-1.0, 0.0, 0.0], "material": "bronze"},
             {"point": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0], "material": "bronze"},
             {"point": [0.0, side, 0.0], "normal": [0.0, -1.0, 0.0], "material": "bronze"}]
    keep = []
    for _ in range(400):
        d = rng.uniform(30e-6, 60e-6)
        x = rng.uniform(d / 2, side - d / 2, 3)
        if all(np.linalg.norm(x - y) > 0.5 * (d + e) for y, e in keep):
            keep.append((x, d))
    sim = Simulation(scene([sphere(x, (0, 0, 0), d) for x, d in keep], walls=walls, end_time=1e-9,
                           gravity=(0, 0, 0)))
    nl = sim.engine.neighbours
    pos = sim.engine.state.position.to_numpy()
    rad = sim.engine.state.radius.to_numpy()
    skin = sim.engine.cfg.skin
    points = np.array([w["point"] for w in walls])
    normals = np.array([w["normal"] for w in walls])
    distance = np.einsum("wk,iwk->iw", normals, pos[:, None, :] - points[None, :, :])
    expected = distance < (rad * (1 + CONTACT_TOLERANCE["f64"]) + skin)[:, None]
    count = nl.wall_count.to_numpy()
    listed = nl.near_wall.to_numpy()
    assert 0 < expected.sum() < expected.size                  # some walls listed, most not
    for i in range(len(keep)):
        assert list(listed[i, :count[i]]) == list(np.flatnonzero(expected[i]))


def test_wall_listed_before_a_far_sphere_reaches_it(taichi_runtime):
    """A sphere that starts two diameters from the floor, well beyond the skin, has no wall listed;
    a rebuild on the way lists it in time: the elastic impact has Hertz's peak overlap, contact
    time and rebound speed (Johnson 1987)."""
    from taichi_dem import Simulation
    from builders import BRONZE, e_star, floor, hertz_contact_time, hertz_max_overlap, sphere_mass

    d, v = 55e-6, 2.0
    m_star, r_star, es = sphere_mass(d, BRONZE), d / 2, e_star(BRONZE)
    t_c = hertz_contact_time(m_star, r_star, es, v)
    gap = 2 * d
    sim = Simulation(scene([sphere((0, 0, d / 2 + gap), (0, 0, -v), d, name="a")], walls=[floor()],
                           dt=t_c / 300, end_time=gap / v + 1.5 * t_c, gravity=(0, 0, 0), execution="serial"))
    sim.engine.rebuild()
    assert sim.engine.cfg.skin < gap and int(sim.engine.neighbours.wall_count[0]) == 0
    a = sim.run()["tracked"]["a"]
    assert a["max_overlap"] == pytest.approx(hertz_max_overlap(m_star, r_star, es, v), rel=1e-2)
    assert a["contact_duration"] == pytest.approx(t_c, rel=1e-2)
    assert a["final_velocity"][2] == pytest.approx(v, rel=1e-2)


def test_a_moved_wall_is_listed_at_once(taichi_runtime):
    """A plate parked far above a sphere and moved down onto it between steps (as a bed's press
    plate is) pushes at the next force evaluation with Hertz's force for its overlap, before any
    rebuild (Johnson 1987: F = 4/3 E* sqrt(R delta) delta, R* = R for a wall)."""
    from taichi_dem import Simulation
    from builders import BRONZE, e_star

    d, overlap = 55e-6, 2e-8
    plate = {"point": [0.0, 0.0, 20 * d], "normal": [0.0, 0.0, -1.0], "material": "bronze"}
    sim = Simulation(scene([sphere((0, 0, 0), (0, 0, 0), d)], walls=[plate], end_time=1e-8,
                           gravity=(0, 0, 0), execution="serial"))
    engine = sim.engine
    builds = int(engine.neighbours.builds[None])
    assert int(engine.neighbours.wall_count[0]) == 0
    engine.move_wall(0, (0.0, 0.0, d / 2 - overlap))
    engine.evaluate_forces()
    assert int(engine.neighbours.builds[None]) == builds            # no rebuild in between
    force = engine.state.force.to_numpy()[0]
    expected = 4.0 / 3.0 * e_star(BRONZE) * np.sqrt(d / 2 * overlap) * overlap
    assert force[2] == pytest.approx(-expected, rel=1e-9)
    assert force[0] == force[1] == 0.0


def test_a_wall_left_in_one_step_books_its_contact_end(taichi_runtime):
    """With a skin far shorter than a step's travel, a sphere rebounding from the floor leaves the
    floor's reach in one step; the floor stays listed until one evaluation apart from it has booked
    the plastic work and cleared the contact's history, so the energy books close (the run's
    energy guard) and no history is left."""
    from taichi_dem import Simulation
    from builders import floor

    d = 55e-6
    sim = Simulation(scene([sphere((0, 0, d / 2 + 1e-8), (0, 0, -2.0), d, name="a")], walls=[floor()],
                           effects=("hertz", "plasticity"), end_time=3e-6, gravity=(0, 0, 0), skin=1e-10,
                           execution="serial"))
    s = sim.run()
    assert s["status"] == "ok" and s["energy"]["dissipated"] > 0.0
    assert abs(s["energy"]["drift"]) < 1e-4            # (unbooked, the plastic work is 95 % of the energy)
    assert s["tracked"]["a"]["final_velocity"][2] > 0.0
    history = sim.engine.history
    wall_column = history.value.overlap_max.to_numpy()[0, sim.engine.cfg.capacity]
    assert wall_column == 0.0


def test_restored_rows_list_their_walls_again(taichi_runtime):
    """A snapshot keeps the rows but not the wall lists: an engine restored from one lists the
    walls again, the same as the engine it came from (a sphere resting on the floor, another far
    above it)."""
    from taichi_dem import Simulation
    from builders import floor

    d = 55e-6
    parts = [sphere((0, 0, d / 2 - 1e-9), (0, 0, 0), d), sphere((0, 0, 10 * d), (0, 0, 0), d)]
    first = Simulation(scene(parts, walls=[floor()], end_time=1e-8, gravity=(0, 0, 0), execution="serial"))
    first.run()
    listed = first.engine.neighbours.wall_count.to_numpy()
    assert list(listed) == [1, 0]
    snapshot = first.engine.snapshot()
    second = Simulation(scene(parts, walls=[floor()], end_time=1e-8, gravity=(0, 0, 0), execution="serial"))
    second.engine.neighbours.wall_count.fill(0)                      # as a fresh engine's zeroed fields
    second.engine.restore(snapshot)
    np.testing.assert_array_equal(second.engine.neighbours.wall_count.to_numpy(), listed)
    second.engine.evaluate_forces()
    np.testing.assert_array_equal(second.engine.state.force.to_numpy(), first.engine.state.force.to_numpy())


def test_grown_rows_keep_a_moved_wall_where_it_is(taichi_runtime):
    """An engine grown for longer rows takes the walls where they are, not where the scene put
    them: a plate moved onto a sphere still pushes it with the same force."""
    from taichi_dem import Simulation

    d = 55e-6
    plate = {"point": [0.0, 0.0, 20 * d], "normal": [0.0, 0.0, -1.0], "material": "bronze"}
    sim = Simulation(scene([sphere((0, 0, 0), (0, 0, 0), d)], walls=[plate], end_time=1e-8,
                           gravity=(0, 0, 0), execution="serial"))
    engine = sim.engine
    engine.move_wall(0, (0.0, 0.0, d / 2 - 2e-8))
    engine.evaluate_forces()
    grown = engine.grown()
    assert grown.walls.point.to_numpy()[0, 2] == pytest.approx(d / 2 - 2e-8, rel=1e-15)
    grown.evaluate_forces()
    np.testing.assert_array_equal(grown.state.force.to_numpy(), engine.state.force.to_numpy())
