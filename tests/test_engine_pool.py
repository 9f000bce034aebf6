"""An engine reused within a process (engine/pool.py) starts exactly as a new one."""

import numpy as np

from builders import lattice_impact
from taichi_dem import scene_from_dict


def _impact(speed):
    # the paper's effects: plastic history, adhesion, friction, gravity, a tracked incident
    return scene_from_dict(lattice_impact(speed=speed, end_time=3e-7))


def test_a_reused_engine_gives_the_bits_of_a_new_one(monkeypatch, taichi_runtime):
    from taichi_dem import Simulation
    from taichi_dem.engine import pool

    monkeypatch.setattr(pool, "_engines", {})          # the first engine below is a new one
    first = Simulation(_impact(0.6))
    first.run()
    reference = first.engine.snapshot()
    other = Simulation(_impact(1.5))                    # first is alive: its engine is not free
    assert other.engine is not first.engine
    other.run()
    used = other.engine
    assert np.max(used.state.max_overlap.to_numpy()) > 0.0       # it did collide and keep history
    del other
    again = Simulation(_impact(0.6))
    assert again.engine is used                         # reused, straight after another impact
    again.run()
    state = again.engine.snapshot()
    assert state.keys() == reference.keys()
    for name, value in reference.items():
        np.testing.assert_array_equal(state[name], value, err_msg=name)
