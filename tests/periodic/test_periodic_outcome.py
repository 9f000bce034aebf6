"""Ejection flights meet what lies across the periodic boundary (constructed states, no Taichi).

A sphere rises out of a hollow next to the boundary x = 0; the only sphere above it sits at the far
side of the box, x = L - 1.2 R, which through the boundary is 1.4 R beside its path (less than the
2 R of a contact). Walled, the path is clear and the flight is counted as an ejection; with periodic
sides it is blocked and the outcome stays open."""

import numpy as np

from taichi_dem.run.outcome import EjectionCounter
from taichi_dem.scene.periodic import LateralPeriod

R = 27e-6
M = 7.4e-10
TOP = 5.4e-4
L = 10 * R
RISING = [0.2 * R, 5 * R, TOP - 0.5 * R]      # its lowest point 1.5 R below the surface
ABOVE = [L - 1.2 * R, 5 * R, TOP + 0.5 * R]   # at rest, 1.4 R beside that path through x = 0


def _decided(period):
    counter = EjectionCounter(TOP, incident=1, impact_speed=0.6, gravity=(0.0, 0.0, -9.81),
                              names={"incident": 1}, mass=np.full(2, M), period=period)
    decided = counter.update(1e-6, np.array([ABOVE, RISING]), np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]]),
                             np.full(2, R), np.full(2, M), np.array([1, 0]), True)
    return decided, counter.summary()


def test_walled_the_flight_is_clear():
    decided, summary = _decided(None)
    assert decided and summary["ejected_count"] == 1 and summary["ejected"][0]["predicted"]


def test_across_the_boundary_the_flight_is_blocked():
    decided, summary = _decided(LateralPeriod(origin=(0.0, 0.0), period=(L, L)))
    assert not decided and summary["ejected_count"] == 0
    assert "not on a clear path" in summary["undecided_reason"]
