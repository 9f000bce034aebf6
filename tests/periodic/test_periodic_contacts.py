"""Contacts across periodic sides: a pair across the boundary is the same pair as inside the box, and
a gas of spheres crossing the boundary conserves its momentum.

One scene holds both experiments, far apart in z so that they cannot meet: two identical pairs of
spheres colliding obliquely (the tangential spring and rotation on), one in the middle of the box
and one straddling its corner (x and y both across), and above them a dense gas of 120 spheres with
random velocities (10,000 steps). The expected values come from the test's own geometry: the minimum image of
`periodic_scenes`, the Hertz force 4/3 E* sqrt(R*) delta^1.5, the momentum at t = 0.
"""

import math

import numpy as np
import pytest

import packing
from periodic_scenes import BRONZE, bed_file, minimum_image, raw_scene, scene

DIAMETER = 55e-6
APPROACH = np.array([-0.8, -0.5, 0.3])     # m/s: B towards A, with sliding and a tangential swing
SAMPLE_EVERY = 5
SAMPLES = 60                               # 300 steps: approach, contact (about 100 steps) and a little after
GAS_STEPS = 10000
GAS_SAMPLE_EVERY = 250
GAS_SPEED = 2.0                            # m/s, spread of the gas's velocities
EFFECTS = ("hertz", "tangential_spring", "rotation")


def _pair(centre, name):
    """A at rest and B approaching it along the box diagonal, 0.05 um apart, centred on `centre`."""
    axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    half = 0.5 * (DIAMETER + 5e-8) * axis
    return [{"name": f"{name}_a", "position": list(centre - half), "diameter": DIAMETER, "material": "bronze"},
            {"name": f"{name}_b", "position": list(centre + half), "velocity": list(APPROACH), "diameter": DIAMETER,
             "material": "bronze"}]


def _state(sim):
    st = sim.engine.state
    return {name: getattr(st, name).to_numpy() for name in ("position", "velocity", "force", "torque", "mass",
                                                            "radius", "n_contacts")}


def _spring(sim, i, j):
    """The tangential displacement (m) i keeps for its contact with j (0 when they are not partners)."""
    partner = sim.engine.neighbours.partner.to_numpy()[i, :sim.engine.neighbours.partner_count[i]]
    row = np.nonzero(partner == j)[0]
    if not len(row):
        return np.zeros(3)
    return sim.engine.history.value.tangential_displacement.to_numpy()[i, row[0]]


@pytest.fixture(scope="module")
def world(tmp_path_factory, taichi_runtime):
    """The scene, run: the pairs sampled every few steps through their collision, then the gas."""
    from taichi_dem import Simulation

    folder = tmp_path_factory.mktemp("periodic_contacts")
    gas = packing.random_bed(porosity=0.5, n=120, seed=4, periodic=True,
                             distribution=packing.Monodisperse(DIAMETER), tolerance=0.02)
    origin = np.array([gas.box_min[0], gas.box_min[1]])
    period = np.array(gas.footprint)
    z_pairs = gas.box_min[2] - 4.0 * DIAMETER              # below the gas, out of its reach
    inside = _pair(np.array([*(origin + 0.5 * period), z_pairs]), "inside")
    across = _pair(np.array([*origin, z_pairs]), "across")  # A wraps to the far corner, B stays near the origin
    rng = np.random.default_rng(7)
    velocity = rng.normal(0.0, GAS_SPEED, (gas.n, 3)) + np.array([0.3, -0.2, 0.1])
    spheres = [{"position": list(p), "velocity": list(v), "diameter": float(2 * r), "material": "bronze"}
               for p, v, r in zip(gas.positions[1:], velocity[1:], gas.radii[1:])]
    # the bed file holds one sphere of the gas (it starts at rest); the others are explicit particles
    path = bed_file(folder / "one.npz", gas.positions[:1], gas.radii[:1], gas.box_min, gas.box_max)
    raw = raw_scene(path.name, effects=EFFECTS, floor=False, particles=inside + across + spheres)
    sim = Simulation(scene(raw, folder))
    names = sim.assembly.names
    start = _state(sim)
    pairs = []
    for _ in range(SAMPLES):
        sim.advance(SAMPLE_EVERY)
        s = _state(sim)
        s["spring_inside"] = _spring(sim, names["inside_a"], names["inside_b"])
        s["spring_across"] = _spring(sim, names["across_a"], names["across_b"])
        pairs.append(s)
    images = sim.engine.box.image.to_numpy().copy()
    gas_states = []
    for _ in range(GAS_STEPS // GAS_SAMPLE_EVERY):
        sim.advance(GAS_SAMPLE_EVERY)
        gas_states.append(_state(sim))
    crossed = np.any(sim.engine.box.image.to_numpy() != images, axis=1)
    return {"sim": sim, "period": period, "start": start, "pairs": pairs, "gas": gas_states, "crossed": crossed}


def test_the_scene_is_periodic_without_side_walls(world):
    sim, period, start = world["sim"], world["period"], world["start"]
    assert sim.period is not None and tuple(sim.period.period) == tuple(period)
    assert sim.assembly.walls == []                                   # floor off, and no side walls
    names = sim.assembly.names
    low, _ = sim.period.box()
    a, b = start["position"][names["across_a"]], start["position"][names["across_b"]]
    assert np.all(a[:2] > low + 0.5 * period) and np.all(b[:2] < low + 0.5 * period)   # far apart in the box...
    assert np.linalg.norm(minimum_image(b - a, period)) < DIAMETER + 1e-7               # ...neighbours through it


def test_pair_across_the_boundary_is_the_pair_inside(world):
    sim, period = world["sim"], world["period"]
    names = sim.assembly.names
    ia, ib, ja, jb = (names[k] for k in ("inside_a", "inside_b", "across_a", "across_b"))
    e_star = 1.0 / (2.0 * (1.0 - BRONZE["poisson_ratio"] ** 2) / BRONZE["youngs_modulus"])
    r_star = 0.25 * DIAMETER
    largest = max(float(np.linalg.norm(s["force"][ia])) for s in world["pairs"])
    stretch = max(float(np.linalg.norm(s["spring_inside"])) for s in world["pairs"])
    touched = 0
    for s in world["pairs"]:
        d_inside = s["position"][ib] - s["position"][ia]
        d_across = minimum_image(s["position"][jb] - s["position"][ja], period)
        assert np.all(np.abs(s["position"][jb] - s["position"][ja])[:2] > 0.5 * period)    # still across
        np.testing.assert_allclose(d_across, d_inside, rtol=0, atol=1e-15)
        for a, b in ((ia, ja), (ib, jb)):
            np.testing.assert_allclose(s["force"][b], s["force"][a], rtol=0, atol=1e-9 * largest)
            np.testing.assert_allclose(s["torque"][b], s["torque"][a], rtol=0, atol=1e-9 * largest * DIAMETER)
            np.testing.assert_allclose(s["velocity"][b], s["velocity"][a], rtol=0, atol=1e-11)
        np.testing.assert_allclose(s["spring_across"], s["spring_inside"], rtol=0, atol=1e-9 * stretch)
        overlap = DIAMETER - np.linalg.norm(d_across)
        if overlap > 0.0:
            touched += 1
            # the normal part of the force on A is Hertz's, from the test's own minimum image
            normal = d_across / np.linalg.norm(d_across)
            hertz = 4.0 / 3.0 * e_star * math.sqrt(r_star) * overlap ** 1.5
            assert -s["force"][ja] @ normal == pytest.approx(hertz, rel=1e-9)
            np.testing.assert_allclose(s["force"][jb], -s["force"][ja], rtol=0, atol=1e-12 * hertz)
    assert touched >= 10 and largest > 0.0 and stretch > 0.0


def test_momentum_is_conserved_across_the_boundary(world):
    period, start = world["period"], world["start"]
    momentum = start["mass"] @ start["velocity"]
    scale = start["mass"] @ np.linalg.norm(start["velocity"], axis=1)
    across_contacts = 0
    for s in world["gas"]:
        i, j = np.triu_indices(len(s["radius"]), 1)
        raw = s["position"][j] - s["position"][i]
        r_i, r_j = s["radius"][i], s["radius"][j]
        # the engine's rule: a contact when the overlap is above -1e-9 R*
        touching = r_i + r_j - np.linalg.norm(minimum_image(raw, period), axis=1) > -1e-9 * r_i * r_j / (r_i + r_j)
        across_contacts += int(np.sum(touching & np.any(np.abs(raw[:, :2]) > 0.5 * period, axis=1)))
        n = len(s["radius"])
        counted = np.bincount(i[touching], minlength=n) + np.bincount(j[touching], minlength=n)
        np.testing.assert_array_equal(s["n_contacts"], counted)
        np.testing.assert_allclose(s["mass"] @ s["velocity"], momentum, rtol=0, atol=1e-13 * scale)
    assert across_contacts >= 20          # contacts through the boundary, counted by the engine
    assert np.sum(world["crossed"]) >= 5  # and spheres crossed it
