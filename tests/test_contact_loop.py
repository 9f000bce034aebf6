"""The one contact loop: pair-once evaluation equals both-sides evaluation bit for bit, on one slice
(serial mode) or many (parallel mode: pairs across slices are evaluated by both particles),
because the owner's force, negated, is exactly what the partner computes."""

import numpy as np
import pytest

from builders import lattice_impact
from taichi_dem import scene_from_dict

PAPER = ("hertz", "gravity", "plasticity", "adhesion", "friction")
ROTATING = ("hertz", "gravity", "plasticity", "adhesion", "tangential_spring", "rotation", "rolling_resistance",
            "twisting_resistance")


def _run(execution, effects=PAPER, end_time=1e-6, slices=None, ring=None, monkeypatch=None):
    from taichi_dem import Simulation
    from taichi_dem.engine import team

    if slices is not None:      # parallel mode's slicing; 0: both sides evaluate each pair
        monkeypatch.setattr(team, "parallel_slices", lambda n: slices)
    if ring is not None:        # records kept per slice
        monkeypatch.setattr(team, "PAIR_RING", ring)

    # a skin of 100 nm: a rebuild every 50 nm of travel, so the history is carried over several
    # times (pair-once mode writes only the owner's row while stepping, and fills the partner's
    # before each rebuild)
    raw = lattice_impact(end_time=end_time, effects=effects, simulation={"execution": execution, "skin": 1e-7},
                         bed={"settle": False}, materials={"bronze": {"rolling_friction": 0.05}})
    sim = Simulation(scene_from_dict(raw))
    return sim, sim.run()


@pytest.mark.parametrize("effects", [PAPER, pytest.param(ROTATING, marks=pytest.mark.slow)], ids=["paper", "rotating"])
def test_pair_once_equals_both_sides_bitwise(effects, taichi_runtime, monkeypatch):
    both, s_both = _run("parallel", effects, slices=0, monkeypatch=monkeypatch)
    assert not both.engine.interactions.pair_once
    # 3 slices of the 28 spheres: boundaries inside layers of the lattice, pairs across each; a
    # ring of 8 records: partners up to 24 records after their owner, the farther ones evaluated
    # by both particles. Serial mode runs the same code on one slice (here with -m slow; its
    # team equals parallel mode in tests/test_team.py, and its digest in test_walled_unchanged).
    runs = [("parallel", 3, 8)] + ([("serial", None, None)] if "rotation" in effects else [])
    for execution, slices, ring in runs:
        once, s_once = _run(execution, effects, slices=slices, ring=ring, monkeypatch=monkeypatch)
        assert s_once["execution"] == execution and once.engine.interactions.pair_once
        assert np.max(once.engine.state.max_overlap.to_numpy()) > 0.0          # contacts happened
        assert int(once.engine.neighbours.builds[None]) >= 3                  # rebuilds happened
        names = ("position", "velocity", "force", "max_overlap", "max_overlap_ratio", "n_contacts")
        names += ("angular_velocity", "torque") if "rotation" in effects else ()
        for name in names:
            np.testing.assert_array_equal(getattr(once.engine.state, name).to_numpy(),
                                          getattr(both.engine.state, name).to_numpy(), err_msg=name)
        for f in once.engine.history.fields:
            np.testing.assert_array_equal(getattr(once.engine.history.value, f.name).to_numpy(),
                                          getattr(both.engine.history.value, f.name).to_numpy(), err_msg=f.name)
        assert s_once["energy"]["parts_final"] == s_both["energy"]["parts_final"]
        _check_rows_and_history(once.engine)


def _check_rows_and_history(engine):
    """Rows list owned partners first; each pair's two rows hold its history seen from their own
    particle: the same scalars, negated vectors."""
    nl = engine.neighbours
    partner, count = nl.partner.to_numpy(), nl.partner_count.to_numpy()
    owned, mirror = nl.owned_count.to_numpy(), nl.mirror.to_numpy()
    history = {f: getattr(engine.history.value, f.name).to_numpy() for f in engine.history.fields}
    assert any(np.count_nonzero(h) for h in history.values())
    for i in range(engine.n):
        row = partner[i, :count[i]]
        assert np.all(row[:owned[i]] > i) and np.all(row[owned[i]:] < i)
        for k, j in enumerate(row):
            m = mirror[i, k]
            assert partner[j, m] == i
            for f, h in history.items():       # byte for byte: a zero keeps its sign too
                assert h[i, k].tobytes() == (-h[j, m] if f.vector else h[j, m]).tobytes()


def test_rotating_lattice_impact_closes_its_energy_balance(taichi_runtime):
    """Every effect on, rotation and rolling included: what the bodies hold plus what was
    dissipated stays what they started with."""
    sim, summary = _run("serial", ROTATING, end_time=3e-6)
    parts = summary["energy"]["parts_final"]
    assert parts["rotational"] > 0.0 and parts["dissipated_friction"] > 0.0
    assert abs(summary["energy"]["drift"]) < 5e-3
