"""What the host reads of the engine at one stop of its loop, each part copied from the device at
most once: the energy check, the outcome and the thermo row all look at the same step.

A copy from the device costs about 0.1 ms however small the field, and the energy kernel about
0.5 ms. Read separately by each of the three, they took about 3.5 ms a stop, which at the default
stop every 1,000 steps was some 7 % of the stepping time of the 1,001-sphere benchmark scene. All
of it now comes from one launch (`Engine.host_view`: the energy kernel and one copy), and the
three take about 1.9 ms a stop, most of it their own work on the host (`python
benchmarks/bench_host_loop.py`, 2-core AMD EPYC, 2026-12-22).
"""

import functools

import numpy as np

from ..engine.runtime import host_real


class Readout:
    """The engine's state at its present step, read lazily; valid until the engine steps again."""

    def __init__(self, engine):
        self.engine = engine
        self.step = int(engine.step[None])

    def describes(self, engine):
        return engine is self.engine and int(engine.step[None]) == self.step

    @functools.cached_property
    def _view(self):
        return self.engine.host_view()

    @functools.cached_property
    def energy(self):
        """Energy parts (J), each summed in particle order (`Engine.energy`)."""
        return self.engine.energy(self._view)

    @functools.cached_property
    def energy_rows(self):
        """Per-particle energy parts of that same evaluation (J; columns `state.ENERGY_PARTS`)."""
        from ..engine.engine import energy_rows   # here: the engine module starts Taichi

        return energy_rows(self._view)

    @functools.cached_property
    def position(self):
        """m, in the run's precision, as the field's own copy (f32 values pass f64 exactly)."""
        return self._view[:, 0:3].astype(host_real(self.engine.cfg.precision))

    @functools.cached_property
    def velocity(self):
        """m/s, in the run's precision."""
        return self._view[:, 3:6].astype(host_real(self.engine.cfg.precision))

    @functools.cached_property
    def n_contacts(self):
        return self._view[:, 6].astype(np.int32)
