"""Ejection counting and the decision rule for impact scenes (host side, NumPy).

A particle is ejected when it has no contacts, its lowest point is above the bed's top surface
at t = 0, it moves upward, and its ballistic rise v_z^2 / (2 g) is at least its own diameter
(with gravity off: any upward speed). The incident counts when it rebounds this way, as in the
paper ("one particle evolves" = the incident rebounds); `stuck` = the incident is not ejected.
Once ejected, a particle stays counted; its speed and direction are those at detection.

Decision rule: the outcome is decided once the incident has touched the bed and every particle
is either ejected, in free flight towards ejection, or quiet. Quiet means bound: its free energy --
kinetic + elastic stored in its contacts + adhesion potential (negative), pair energies split
half and half -- exceeds its resting energy (its free energy at t = 0, when the accepted bed was
at rest; 0 for the incident) by less than DECIDE_ENERGY_FRACTION of the incident's impact energy:
it cannot spring free, since what the impact gave it does not pay for pulling its contacts apart
(the paper model's stick criterion, 2/5 F* (delta* - delta_p) < F_adh delta*, per particle). The
resting energy matters in a prepared bed: a sphere held under the load of its neighbours stores
elastic energy of the order of the threshold itself without being able to leave. Kinetic
energy alone is not enough: at the turning point of a rebound it is zero. (Per particle, not
summed: elastic waves keep ringing through a lattice, but spread over many particles they
cannot lift one out of the bed.) A particle without contacts that is not on a clear
flight to ejection (below) is held to the same energy bound: one falling into a pore with energy
to spare will hit something and may bounce, so the run goes on. A particle rising in free flight
with its lowest point still below the top surface (out of a hollow, say) is followed along its
parabola through the quiet bed: if the path is clear it meets the ejection criterion when its
lowest point crosses the top surface, and is counted with the speed and time it will have there
(`"predicted": true`); this saves simulating a flight that nothing can disturb. With periodic
sides the path is checked against every lateral image of the bed (scene/periodic.py), so a
flight that crosses the boundary meets what lies beyond it. Ejection itself concerns z alone.
A run stops once decided when `simulation.stop_when_decided` is true; otherwise ejections go on
being counted to the end (a particle counted once stays counted). A run that ends undecided says
why (`undecided_reason`: the first particle still able to move on, and its energy).
"""

import math

import numpy as np
from scipy.spatial import cKDTree

DECIDE_ENERGY_FRACTION = 0.01
PATH_SAMPLES = 16

RULE = (f"decided when the incident has touched the bed and every particle is ejected, in clear free flight "
        f"to ejection, or quiet (kinetic + elastic + adhesion energy above its value at t = 0 below "
        f"{DECIDE_ENERGY_FRACTION} x the incident's impact energy)")


class EjectionCounter:
    def __init__(self, bed_top, incident, impact_speed, gravity, names, mass, period=None):
        self.bed_top = bed_top
        self.period = period        # scene.periodic.LateralPeriod, or None (walled)
        self.incident = incident
        self.impact_speed = impact_speed
        self.g = max(-float(gravity[2]), 0.0)
        self.names = {i: name for name, i in names.items()}
        self.impact_energy = 0.5 * float(mass[incident]) * impact_speed ** 2
        self.ejected = {}           # index -> record
        self.decided_time = None
        self.undecided_reason = "the incident has not touched the bed"
        self.resting = None         # J per particle: free energy at t = 0 (set_resting)

    def set_resting(self, free_energy):
        """The free energy of each particle at t = 0, from which its gain is measured; the
        incident's is 0 (its impact energy is what it brings)."""
        self.resting = np.array(free_energy, dtype=np.float64)
        self.resting[self.incident] = 0.0

    def _record(self, i, time, velocity, predicted=False):
        speed = float(np.linalg.norm(velocity))
        return {"index": i, "name": self.names.get(i), "time": time, "speed": speed,
                "direction": [float(c) / speed for c in velocity], "predicted": predicted}

    def _meets_criterion(self, position, velocity, radius, n_contacts):
        vz = velocity[:, 2]
        free = (n_contacts == 0) & (position[:, 2] - radius > self.bed_top) & (vz > 0.0)
        if self.g > 0.0:
            free &= vz * vz / (2.0 * self.g) >= 2.0 * radius
        return free

    def _obstacles(self, position, radius):
        """(tree, centres, index) of the spheres a flight can meet: the positions themselves, or with
        periodic sides every image within reach of the box."""
        if self.period is None:
            centres, index = position, np.arange(len(position))
        else:
            lo, hi = self.period.box()
            reach = 2.0 * float(radius.max())
            centres, index = self.period.images(position, lo - reach, hi + reach)
        return cKDTree(centres), centres, index

    def _flight(self, i, time, position, velocity, radius, obstacles):
        """Ejection record if particle i, rising freely from below the surface, clears it along a
        clear path with the speed to rise a diameter; None otherwise."""
        r, x, v = radius[i], position[i], velocity[i]
        climb = self.bed_top - (x[2] - r)
        if v[2] <= 0.0 or climb <= 0.0:
            return None                           # falling, or above the surface (the criterion decides)
        if self.g > 0.0:
            disc = v[2] ** 2 - 2.0 * self.g * climb
            if disc < 0.0 or disc / (2.0 * self.g) < 2.0 * r:
                return None                       # turns back below the surface or too slow there
            tau = (v[2] - math.sqrt(disc)) / self.g
            v_top = np.array([v[0], v[1], math.sqrt(disc)])
        else:
            tau = climb / v[2]
            v_top = v.copy()
        reach = r + float(radius.max())
        tree, centres, index = obstacles
        for t in np.linspace(0.0, tau, PATH_SAMPLES):
            p = x + v * t + np.array([0.0, 0.0, -0.5 * self.g * t * t])
            if self.period is not None:
                p = self.period.wrap(p[None, :])[0][0]
            for k in tree.query_ball_point(p, reach):
                j = index[k]
                if j != i and np.linalg.norm(centres[k] - p) < r + radius[j]:
                    return None                   # something is in the way
        return self._record(i, time + tau, v_top, predicted=True)

    def update(self, time, position, velocity, radius, mass, n_contacts, incident_touched, free_energy=None):
        """Count new ejections; return True once the outcome is decided. `free_energy` (J, per
        particle): kinetic + elastic + adhesion; kinetic alone if not given (no contacts)."""
        for i in np.nonzero(self._meets_criterion(position, velocity, radius, n_contacts))[0]:
            i = int(i)
            if i not in self.ejected:
                self.ejected[i] = self._record(i, time, velocity[i])
        if self.decided_time is not None:
            return True
        if not (incident_touched or self.incident in self.ejected):
            return False
        kinetic = 0.5 * mass * np.einsum("ij,ij->i", velocity, velocity)
        energy = kinetic if free_energy is None else free_energy
        if self.resting is not None:
            energy = energy - self.resting
        threshold = DECIDE_ENERGY_FRACTION * self.impact_energy
        pending = np.ones(len(radius), dtype=bool)
        pending[list(self.ejected)] = False
        free = pending & (n_contacts == 0)
        lively = np.nonzero(pending & ~free & (energy >= threshold))[0]
        if len(lively):                           # a particle in contact can still spring free
            i = int(lively[0])
            self.undecided_reason = (f"particle {i} (in contact) still holds {energy[i]:.3g} J of kinetic + elastic "
                                     f"+ adhesion energy above its resting energy, >= {threshold:.3g} J")
            return False
        obstacles = None
        predicted = {}
        for i in np.nonzero(free)[0]:
            obstacles = obstacles or self._obstacles(position, radius)
            record = self._flight(int(i), time, position, velocity, radius, obstacles)
            if record is not None:
                predicted[int(i)] = record
            elif energy[i] >= threshold:          # it will hit something with energy to spare
                self.undecided_reason = (f"particle {int(i)} is in free flight with {energy[i]:.3g} J, >= "
                                         f"{threshold:.3g} J, and not on a clear path out of the bed")
                return False
        self.ejected.update(predicted)
        self.decided_time = time
        self.undecided_reason = None
        return True

    def summary(self):
        record = self.ejected.get(self.incident)
        rebound = record["speed"] if record else None
        return {
            "decided": self.decided_time is not None,
            "decided_time": self.decided_time,
            "undecided_reason": self.undecided_reason,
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
        return {"ejected": self.ejected, "decided_time": self.decided_time, "undecided_reason": self.undecided_reason,
                "resting": None if self.resting is None else self.resting.tolist()}

    def restore(self, state):
        self.ejected = {int(k): v for k, v in state["ejected"].items()}
        self.decided_time = state["decided_time"]
        self.undecided_reason = state.get("undecided_reason")
        if state.get("resting") is not None:
            self.resting = np.array(state["resting"], dtype=np.float64)
