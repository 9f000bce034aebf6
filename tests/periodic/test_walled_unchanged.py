"""Scenes without periodic sides compile and run exactly as before periodic boundaries existed.

The periodic code is compiled in only for periodic beds (`ti.static` on the frozen engine
configuration), so a walled scene's kernels are the ones they were. This golden test pins that: a
lattice impact with the paper's effects (contact history, gravity, a tracked incident), in both
execution modes, every persistent field of the engine hashed bit for bit. The digests were first
recorded before the periodic code was added (same machine, 2 threads) with this very function, and
re-recorded for the changes listed at RECORDED, each meant to alter walled results; regenerate
them with `python -c "import test_walled_unchanged as t; print(t.digests())"` from tests/periodic
with tests/ on the path, and only for such a change.
"""

import hashlib

import pytest

from builders import lattice_impact
from taichi_dem import scene_from_dict

# Serial mode's digest was 8495e7dc59cfbbdf while its snapshot held the pair-once mirror index; the
# index is now rebuilt from the rows on restore and no longer saved, and the rest of serial mode's
# state hashes to the digest recorded for parallel mode: the two modes' fields are the same bits.
# Both were b3e7054a8988384a until the pair normal took 1/|d| as |d| / |d|^2 and the Hertz force
# one square root (engine/geometry.py, physics/effects/hertz.py), which changes results by rounding
# only (`benchmarks/diff_trees.py` on the paper's lattice cases: README, "Against LIGGGHTS").
RECORDED = {"serial": "2d1d3d1a00928dfb", "parallel": "2d1d3d1a00928dfb"}


def digest(execution):
    from taichi_dem import Simulation

    # rows as long as when the digests were recorded (then the bound, 27 partners here): the digest
    # hashes whole rows, and the rows' default length has since come down to what they use
    raw = lattice_impact(end_time=1e-6, simulation={"execution": execution, "neighbour_capacity": 27},
                         bed={"settle": False})
    sim = Simulation(scene_from_dict(raw))
    sim.run()
    h = hashlib.sha256()
    for name, value in sorted(sim.engine.snapshot().items()):
        h.update(name.encode())
        h.update(value.tobytes())
    return h.hexdigest()[:16]


def digests():
    from taichi_dem.engine import runtime

    runtime.init("f64", threads=2)
    return {execution: digest(execution) for execution in RECORDED}


# parallel mode runs the same functions from other kernels (and equals serial mode bit for bit,
# tests/test_contact_loop.py): slow only, to keep the default run short
@pytest.mark.parametrize("execution", ["serial", pytest.param("parallel", marks=pytest.mark.slow)])
def test_walled_lattice_impact_is_bit_identical_to_before(execution, taichi_runtime):
    assert digest(execution) == RECORDED[execution]
