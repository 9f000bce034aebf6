"""What the host reads of the engine at one stop of its loop, each part copied from the device at
most once: the energy check, the outcome and the thermo row all look at the same step.

A copy from the device costs about 0.1 ms however small the field, and the energy kernel about
0.5 ms. Read separately by each of the three, they took about 3.5 ms a stop, which at the default
stop every 1,000 steps was some 7 % of the stepping time of the 1,001-sphere benchmark scene; read
once, 2.6 ms (most of it the outcome's own work; 2-core AMD EPYC, 2026-12-22).
"""

import functools


class Readout:
    """The engine's state at its present step, read lazily; valid until the engine steps again."""

    def __init__(self, engine):
        self.engine = engine
        self.step = int(engine.step[None])

    def describes(self, engine):
        return engine is self.engine and int(engine.step[None]) == self.step

    @functools.cached_property
    def energy(self):
        """Energy parts (J), each summed in particle order (`Engine.energy`)."""
        return self.engine.energy()

    @functools.cached_property
    def energy_rows(self):
        """Per-particle energy parts of that same evaluation (J; columns `state.ENERGY_PARTS`)."""
        self.energy                         # the energy kernel fills them
        return self.engine.state.energy.to_numpy()

    @functools.cached_property
    def position(self):
        return self.engine.state.position.to_numpy()

    @functools.cached_property
    def velocity(self):
        return self.engine.state.velocity.to_numpy()

    @functools.cached_property
    def n_contacts(self):
        return self.engine.state.n_contacts.to_numpy()
