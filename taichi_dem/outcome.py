"""Ejection counting and the decision rule for impact scenes (host side, NumPy).

A particle is ejected when it has no contacts, its lowest point is above the bed's top surface
at t = 0, it moves upward, and its ballistic rise v_z^2 / (2 g) is at least its own diameter
(with gravity off: any upward speed). The incident counts when it rebounds this way, as in the
paper ("one particle evolves" = the incident rebounds); `stuck` = the incident is not ejected.
Once ejected, a particle stays counted; its speed and direction are those at detection.

Decision rule: the outcome is decided once the incident has touched the bed (or is ejected) and
the kinetic energy of every particle not counted as ejected has fallen below
DECIDE_ENERGY_FRACTION of the incident's impact energy: what is left cannot lift another
particle out of the bed. A run stops there when `simulation.stop_when_decided` is true.
"""

import numpy as np

DECIDE_ENERGY_FRACTION = 0.01

RULE = (f"decided when the incident has touched the bed and the kinetic energy of all non-ejected "
        f"particles is below {DECIDE_ENERGY_FRACTION} x the incident's impact energy")


class EjectionCounter:
    def __init__(self, bed_top, incident, impact_speed, gravity, names, mass):
        self.bed_top = bed_top
        self.incident = incident
        self.impact_speed = impact_speed
        self.gravity_down = max(-float(gravity[2]), 0.0)
        self.names = {i: name for name, i in names.items()}
        self.impact_energy = 0.5 * float(mass[incident]) * impact_speed ** 2
        self.ejected = {}           # index -> record
        self.decided_time = None

    def _is_ejected(self, position, velocity, radius, n_contacts):
        vz = velocity[:, 2]
        free = (n_contacts == 0) & (position[:, 2] - radius > self.bed_top) & (vz > 0.0)
        if self.gravity_down > 0.0:
            free &= vz * vz / (2.0 * self.gravity_down) >= 2.0 * radius
        return free

    def update(self, time, position, velocity, radius, mass, n_contacts, incident_touched):
        """Count new ejections; return True once the outcome is decided."""
        for i in np.nonzero(self._is_ejected(position, velocity, radius, n_contacts))[0]:
            i = int(i)
            if i not in self.ejected:
                speed = float(np.linalg.norm(velocity[i]))
                self.ejected[i] = {"index": i, "name": self.names.get(i), "time": time, "speed": speed,
                                   "direction": [float(c) / speed for c in velocity[i]]}
        if self.decided_time is None:
            moving = np.ones(len(radius), dtype=bool)
            moving[list(self.ejected)] = False
            energy = 0.5 * float(np.sum(mass[moving] * np.einsum("ij,ij->i", velocity[moving], velocity[moving])))
            started = incident_touched or self.incident in self.ejected
            if started and energy < DECIDE_ENERGY_FRACTION * self.impact_energy:
                self.decided_time = time
        return self.decided_time is not None

    def summary(self):
        record = self.ejected.get(self.incident)
        rebound = record["speed"] if record else None
        return {
            "decided": self.decided_time is not None,
            "decided_time": self.decided_time,
            "rule": RULE,
            "ejected_count": len(self.ejected),
            "ejected": [self.ejected[i] for i in sorted(self.ejected)],
            "incident": {
                "stuck": record is None,
                "rebound_speed": rebound,
                "restitution": rebound / self.impact_speed if rebound is not None and self.impact_speed > 0 else None,
            },
        }

    def state(self):
        return {"ejected": self.ejected, "decided_time": self.decided_time}

    def restore(self, state):
        self.ejected = {int(k): v for k, v in state["ejected"].items()}
        self.decided_time = state["decided_time"]

