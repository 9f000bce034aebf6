"""Closed-form references for binary impacts: what an exact integrator must reproduce.

A binary impact is two spheres (both free, or one fixed) or one sphere on a wall, head-on, with
effects among hertz / plasticity / adhesion and negligible gravity. Its normal motion is a
one-degree-of-freedom problem in the overlap delta with reduced mass m*, reduced radius R* and
effective modulus E* (docs/physics.md sec. 0):
    1/R* = 1/R_1 + 1/R_2 (wall: R* = R),  1/m* = 1/m_1 + 1/m_2 (fixed body or wall: m* = m),
    1/E* = (1 - nu_1^2)/E_1 + (1 - nu_2^2)/E_2,  k = 4/3 E* sqrt(R*).
Pair parameters follow the model's mixing rules: p_y = min(y_1, y_2), Gamma = sqrt(Gamma_1 Gamma_2).

Hertz elastic impact at approach speed V (Johnson 1987, impact chapter; docs/physics.md 1.1):
    delta_max = (15 m* V^2 / (16 E* sqrt(R*)))^(2/5)
    t_c       = 2 I delta_max / V,  I = int_0^1 dx / sqrt(1 - x^(5/2)) = 1.4716376,   e = 1
Thornton (1997) elastic-perfectly-plastic sphere, no adhesion (docs/physics.md 2.4-2.5):
    V_y = [pi^5 R*^3 p_y^5 / (30 E*^4 m*)]^(1/2)
    e   = (6 sqrt(3)/5)^(1/2) [1 - q^2/6]^(1/2) {q / (q + 2 sqrt(6/5 - q^2/5))}^(1/4),  q = V_y/V
          (e = 1 for V <= V_y)
The paper's model, Thornton loading/unloading plus constant adhesion F_adh = 3/2 pi R* Gamma
while delta > 0, obeys an exact energy balance (docs/physics.md 3.4):
    loading:   W_L(delta*) - F_adh delta* = 1/2 m* V^2,
               W_L = 2/5 k delta^(5/2) (delta <= delta_y),
                     2/5 k delta_y^(5/2) + F_y (delta - delta_y) + 1/2 pi p_y R* (delta - delta_y)^2
    rebound:   1/2 m* V_r^2 = 2/5 F* (delta* - delta_p) - F_adh delta*   (stuck if <= 0)
with delta_y = (pi p_y / (2 E*))^2 R*, F_y = pi^3 p_y^3 R*^2 / (6 E*^2) and the unloading curve
R_p = 4 E* a*^3 / (3 F*), delta_p = delta* - a*^2 / R_p, a*^2 = R* delta* (Thornton 1997).
The contact duration (delta > 0, as the simulator counts it) is int d delta / |d delta/dt| over
loading and unloading, by quadrature; for Hertz it reproduces t_c above.

Everything here is plain Python and SciPy and shares no code with the simulator on purpose: a
reference that reused the engine's formulas would agree with the engine's mistakes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


HERTZ_TIME_INTEGRAL = 1.4716376      # int_0^1 dx / sqrt(1 - x^(5/2)), quadrature (docs/physics.md 1.1)
REFERENCE_EFFECTS = frozenset(("hertz", "plasticity", "adhesion"))
GRAVITY_NEGLIGIBLE = 1e-6            # gravity's speed change over the run, fraction of V
HEAD_ON_TOLERANCE = 1e-6             # tangential / normal relative speed accepted as head-on


# ----------------------------------------------------------------------------- pair constants

def effective_modulus(youngs_1, poisson_1, youngs_2, poisson_2):
    """E*, 1/E* = (1 - nu_1^2)/E_1 + (1 - nu_2^2)/E_2 (Johnson 1987; paper eq. 7)."""
    return 1.0 / ((1.0 - poisson_1 ** 2) / youngs_1 + (1.0 - poisson_2 ** 2) / youngs_2)


def sphere_mass(diameter, density):
    return math.pi / 6.0 * diameter ** 3 * density


def hertz_stiffness(reduced_radius, effective_modulus_):
    """k in F = k delta^(3/2), k = 4/3 E* sqrt(R*) (Hertz 1896)."""
    return 4.0 / 3.0 * effective_modulus_ * math.sqrt(reduced_radius)


# ----------------------------------------------------------------------------- Hertz

def hertz_max_overlap(reduced_mass, reduced_radius, effective_modulus_, speed):
    """delta_max = (15 m* V^2 / (16 E* sqrt(R*)))^(2/5), m (Johnson 1987; docs/physics.md 1.1)."""
    return (15.0 * reduced_mass * speed ** 2 / (16.0 * effective_modulus_ * math.sqrt(reduced_radius))) ** 0.4


def hertz_contact_time(reduced_mass, reduced_radius, effective_modulus_, speed):
    """t_c = 2 I delta_max / V = 2.9432752 delta_max / V, s (docs/physics.md 1.1)."""
    delta_max = hertz_max_overlap(reduced_mass, reduced_radius, effective_modulus_, speed)
    return 2.0 * HERTZ_TIME_INTEGRAL * delta_max / speed


# ----------------------------------------------------------------------------- Thornton 1997

def thornton_yield_overlap(reduced_radius, effective_modulus_, yield_pressure):
    """delta_y = (pi p_y / (2 E*))^2 R*, m (Thornton 1997; paper eq. 8)."""
    return (math.pi * yield_pressure / (2.0 * effective_modulus_)) ** 2 * reduced_radius


def thornton_yield_force(reduced_radius, effective_modulus_, yield_pressure):
    """F_y = pi^3 p_y^3 R*^2 / (6 E*^2), N (Thornton 1997; paper eq. 9)."""
    return (math.pi * yield_pressure) ** 3 * reduced_radius ** 2 / (6.0 * effective_modulus_ ** 2)


def thornton_yield_velocity(reduced_mass, reduced_radius, effective_modulus_, yield_pressure):
    """V_y = [pi^5 R*^3 p_y^5 / (30 E*^4 m*)]^(1/2), m/s: 1/2 m* V_y^2 = 2/5 F_y delta_y (docs/physics.md 2.4)."""
    return math.sqrt(math.pi ** 5 * reduced_radius ** 3 * yield_pressure ** 5
                     / (30.0 * effective_modulus_ ** 4 * reduced_mass))


def thornton_restitution(speed, yield_velocity):
    """Thornton's (1997) closed-form e(V/V_y) without adhesion; 1 below yield (docs/physics.md 2.5)."""
    if speed <= yield_velocity:
        return 1.0
    q = yield_velocity / speed
    return (math.sqrt(6.0 * math.sqrt(3.0) / 5.0) * math.sqrt(1.0 - q * q / 6.0)
            * (q / (q + 2.0 * math.sqrt(6.0 / 5.0 - q * q / 5.0))) ** 0.25)


# ----------------------------------------------------------------------------- energy balance (3.4)

def adhesion_pulloff_force(reduced_radius, surface_energy):
    """F_adh = 3/2 pi R* Gamma, N (paper eq. 12; JKR pull-off with Gamma the work of adhesion)."""
    return 1.5 * math.pi * reduced_radius * surface_energy


@dataclass(frozen=True)
class NormalContact:
    """The 1-DOF normal problem of a binary impact; yield_pressure None = elastic (no plasticity)."""

    reduced_mass: float          # m*, kg
    reduced_radius: float        # R*, m
    effective_modulus: float     # E*, Pa
    speed: float                 # V, normal approach speed at first contact, m/s
    yield_pressure: float | None = None   # p_y, Pa
    pulloff_force: float = 0.0   # F_adh, N

    @property
    def stiffness(self):
        return hertz_stiffness(self.reduced_radius, self.effective_modulus)

    @property
    def yield_overlap(self):
        if self.yield_pressure is None:
            return math.inf
        return thornton_yield_overlap(self.reduced_radius, self.effective_modulus, self.yield_pressure)

    @property
    def yield_force(self):
        return thornton_yield_force(self.reduced_radius, self.effective_modulus, self.yield_pressure)

    @property
    def kinetic_energy(self):
        return 0.5 * self.reduced_mass * self.speed ** 2

    def loading_force(self, overlap):
        """Envelope force: Hertz up to delta_y, then F_y + pi p_y R* (delta - delta_y) (paper eq. 10-11)."""
        if overlap <= self.yield_overlap:
            return self.stiffness * overlap ** 1.5
        return self.yield_force + math.pi * self.yield_pressure * self.reduced_radius * (overlap - self.yield_overlap)

    def loading_work(self, overlap):
        """W_L(delta), J: the integral of the loading force from 0 (docs/physics.md 3.4)."""
        if overlap <= self.yield_overlap:
            return 0.4 * self.stiffness * overlap ** 2.5
        plastic = overlap - self.yield_overlap
        return (0.4 * self.stiffness * self.yield_overlap ** 2.5 + self.yield_force * plastic
                + 0.5 * math.pi * self.yield_pressure * self.reduced_radius * plastic ** 2)

    def max_overlap(self):
        """delta*: root of W_L(delta) - F_adh delta = 1/2 m* V^2 (unique: W_L is convex, W_L(0) = 0)."""
        def excess(overlap):
            return self.loading_work(overlap) - self.pulloff_force * overlap - self.kinetic_energy

        from scipy import optimize             # imported where used: the CLI loads this module for every command

        upper = hertz_max_overlap(self.reduced_mass, self.reduced_radius, self.effective_modulus, self.speed)
        while excess(upper) <= 0.0:
            upper *= 2.0
        return optimize.brentq(excess, 0.0, upper, xtol=1e-30, rtol=1e-14)

    def unloading(self):
        """(delta*, F*, R_p, delta_p) of the unloading curve F = 4/3 E* sqrt(R_p) (delta - delta_p)^(3/2)."""
        overlap_max = self.max_overlap()
        force_max = self.loading_force(overlap_max)
        if overlap_max <= self.yield_overlap:
            return overlap_max, force_max, self.reduced_radius, 0.0
        contact_radius_cubed = (self.reduced_radius * overlap_max) ** 1.5
        unloading_radius = 4.0 * self.effective_modulus * contact_radius_cubed / (3.0 * force_max)
        residual_overlap = overlap_max - self.reduced_radius * overlap_max / unloading_radius
        return overlap_max, force_max, unloading_radius, residual_overlap

    def rebound_energy(self):
        """1/2 m* V_r^2 = 2/5 F* (delta* - delta_p) - F_adh delta*, J; <= 0 means the pair sticks."""
        overlap_max, force_max, _, residual_overlap = self.unloading()
        return 0.4 * force_max * (overlap_max - residual_overlap) - self.pulloff_force * overlap_max

    def restitution(self):
        """e from the energy balance (docs/physics.md 3.4); 0 when stuck."""
        return math.sqrt(max(self.rebound_energy(), 0.0) / self.kinetic_energy)

    def contact_duration(self):
        """Time with delta > 0, s, by quadrature of d delta / |v(delta)|; None when the pair sticks."""
        if self.rebound_energy() <= 0.0:
            return None
        overlap_max, force_max, unloading_radius, residual_overlap = self.unloading()
        unloading_stiffness = hertz_stiffness(unloading_radius, self.effective_modulus)

        def unloading_energy(overlap):
            return 0.4 * unloading_stiffness * max(overlap - residual_overlap, 0.0) ** 2.5

        def speed_loading(overlap):
            energy = self.kinetic_energy - self.loading_work(overlap) + self.pulloff_force * overlap
            return math.sqrt(2.0 * max(energy, 0.0) / self.reduced_mass)

        def speed_unloading(overlap):
            energy = (unloading_energy(overlap_max) - unloading_energy(overlap)
                      - self.pulloff_force * (overlap_max - overlap))
            return math.sqrt(2.0 * max(energy, 0.0) / self.reduced_mass)

        return (_time_to_turn(speed_loading, overlap_max, ())
                + _time_to_turn(speed_unloading, overlap_max, (residual_overlap,)))


def _time_to_turn(speed, overlap_max, kinks):
    """int_0^delta* d delta / speed(delta); speed ~ sqrt(delta* - delta) at the turning point.

    delta = delta* (1 - s^2) turns the inverse-square-root end into a smooth integrand. Where
    rounding puts a node exactly on the turning point (speed 0) its weight is negligible.
    """
    def integrand(s):
        v = speed(overlap_max * (1.0 - s * s))
        return 2.0 * overlap_max * s / v if v > 0.0 else 0.0

    from scipy import integrate

    points = [math.sqrt(1.0 - k / overlap_max) for k in kinks if 0.0 < k < overlap_max]
    value, _ = integrate.quad(integrand, 0.0, 1.0, points=points or None, epsabs=0.0, epsrel=1e-11, limit=200)
    return value


# ----------------------------------------------------------------------------- from a scene

@dataclass(frozen=True)
class BinaryImpact:
    """A scene recognised as a binary impact: its normal problem and how to measure it."""

    contact: NormalContact
    effects: frozenset
    incident: int                # index of the measured particle in scene.particles
    partner: int | None          # index of the other sphere; None for a wall
    normal: tuple                # unit vector from the partner (or wall) towards the incident

    def values(self):
        """Reference quantities: rebound_speed (m/s), restitution, max_overlap (m), contact_duration (s), stuck."""
        c = self.contact
        if "adhesion" in self.effects:
            restitution = c.restitution()
        elif "plasticity" in self.effects:
            yield_velocity = thornton_yield_velocity(c.reduced_mass, c.reduced_radius, c.effective_modulus,
                                                     c.yield_pressure)
            restitution = thornton_restitution(c.speed, yield_velocity)
        else:
            restitution = 1.0
        elastic = "plasticity" not in self.effects and "adhesion" not in self.effects
        if elastic:
            max_overlap = hertz_max_overlap(c.reduced_mass, c.reduced_radius, c.effective_modulus, c.speed)
            duration = hertz_contact_time(c.reduced_mass, c.reduced_radius, c.effective_modulus, c.speed)
        else:
            max_overlap = c.max_overlap()
            duration = c.contact_duration()
        stuck = restitution == 0.0
        return {
            "rebound_speed": None if stuck else restitution * c.speed,
            "restitution": restitution,
            "max_overlap": max_overlap,
            "contact_duration": duration,
            "stuck": stuck,
        }


def _unit(vector):
    length = math.sqrt(sum(c * c for c in vector))
    return tuple(c / length for c in vector) if length > 0.0 else None


def _dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def _sub(a, b):
    return tuple(x - y for x, y in zip(a, b))


def measured_index(scene):
    """The particle to measure: the one named "incident", else the first named one; None if none is."""
    named = [k for k, p in enumerate(scene.particles) if p.name is not None]
    for k in named:
        if scene.particles[k].name == "incident":
            return k
    return named[0] if named else None


def binary_impact(scene) -> BinaryImpact | None:
    """Recognise a binary impact with a closed-form reference; None when the scene is anything else."""
    sim = scene.simulation
    effects = frozenset(sim.effects)
    if scene.bed is not None or scene.impact is not None or not effects <= REFERENCE_EFFECTS:
        return None
    incident = measured_index(scene)
    if incident is None or scene.particles[incident].fixed:
        return None
    p = scene.particles[incident]
    mat = scene.materials[p.material]
    mass = sphere_mass(p.diameter, mat.density)
    radius = 0.5 * p.diameter
    if len(scene.particles) == 2 and not scene.walls:
        partner = 1 - incident
        q = scene.particles[partner]
        other = scene.materials[q.material]
        normal = _unit(_sub(p.position, q.position))
        relative_velocity = _sub(p.velocity, q.velocity)
        other_radius = 0.5 * q.diameter
        reduced_radius = radius * other_radius / (radius + other_radius)
        other_mass = sphere_mass(q.diameter, other.density)
        reduced_mass = mass if q.fixed else mass * other_mass / (mass + other_mass)
    elif len(scene.particles) == 1 and len(scene.walls) == 1:
        partner = None
        wall = scene.walls[0]
        other = scene.materials[wall.material]
        normal = wall.normal
        relative_velocity = p.velocity
        reduced_radius, reduced_mass = radius, mass
    else:
        return None
    if normal is None:
        return None
    approach_speed = -_dot(relative_velocity, normal)
    tangential = _sub(relative_velocity, tuple(-approach_speed * n for n in normal))
    if approach_speed <= 0.0 or math.sqrt(_dot(tangential, tangential)) > HEAD_ON_TOLERANCE * approach_speed:
        return None
    if math.sqrt(_dot(sim.gravity, sim.gravity)) * sim.end_time > GRAVITY_NEGLIGIBLE * approach_speed:
        return None
    contact = NormalContact(
        reduced_mass=reduced_mass,
        reduced_radius=reduced_radius,
        effective_modulus=effective_modulus(mat.youngs_modulus, mat.poisson_ratio,
                                            other.youngs_modulus, other.poisson_ratio),
        speed=approach_speed,
        yield_pressure=min(mat.yield_stress, other.yield_stress) if "plasticity" in effects else None,
        pulloff_force=adhesion_pulloff_force(reduced_radius, math.sqrt(mat.surface_energy * other.surface_energy))
        if "adhesion" in effects else 0.0,
    )
    return BinaryImpact(contact=contact, effects=effects, incident=incident, partner=partner, normal=normal)
