"""Bringing a bed to rest before t = 0, and checking that it bears load.

Two preparations:

- `settle_lattice` (cubic lattices, and random beds in scenes without gravity): the scene's
  effects plus a numerical drag until no bed sphere is faster than `bed.settle_quiet_speed`.
  Lattice spheres touch exactly, so nothing has to close.
- `prepare_bed` (random beds under gravity): the generator leaves gaps of 0.1-1 um between
  neighbours, which 1 g cannot close in any affordable time, and an adhesive contact locks at
  first touch. The bed is therefore
    1. loaded: gravity raised `bed.settle_gravity_factor` times (default 1000) with a drag
       `bed.settle_damping` (default 1e5 1/s) until the bulk porosity is down to just above
       `bed.porosity`, within `bed.settle_load_time` (all of it with a press), at the preparation surface energy
       `bed.prep_surface_energy` (default: the material's), so that spheres slide into place
       before the contacts lock (at PREP_DT_FRACTION of t_R, 12x the automatic dt);
    1b. pressed ([bed.press] only): a plate with no adhesion or friction moves down to a global
       porosity or a pressure, holds and goes back, still loaded;
    2. switched: Gamma ramped to the impact value in `SWITCH_STEPS` steps while the raised
       gravity still holds the contacts closed (a contact that opens by 0.1 nm with zero-range
       adhesion never closes again), then held loaded until every sphere touches something (at
       least `HOLD_FRACTION` of the load time, at most `bed.settle_max_time` less the load time),
       or until the bulk porosity is `HOLD_MARGIN` of the tolerance below the target; clusters
       that nothing holds up (a sphere without a contact, or spheres touching only one another)
       are then moved straight down, each as one rigid body, to their first touch and held loaded
       for `HOLD_FRACTION` of the load time more;
    3. released: gravity ramped back to 1 g over `bed.settle_release_time`;
    4. relaxed: the drag lowered geometrically from `bed.settle_relax_damping` to
       `RELAX_DRAG_SPAN` of it over `bed.settle_relax_time`, then switched off;
    5. checked: `bed.settle_check_time` (>= 5 us) with no drag at all; a bed not at rest is
       relaxed and checked again, `bed.settle_relax_tries` times in all, after toppling each
       cluster of two or more spheres that a single contact holds up and that holds a sphere not
       at rest (topple.py).
  The generated bed starts `bed.compaction` looser than `bed.porosity`, so that loading has that
  much bulk porosity to remove before it stops at the target. `bed.porosity_tolerance` sets where
  the load and the hold stop, besides the acceptance.

The acceptance report (`acceptance`) is measured from the bed's positions and radii alone: a
contact is a gap <= 1e-8 R* (sphere-sphere) or <= 1e-8 r (sphere-wall), the coordination Z of a
sphere counts its wall contacts, surface spheres have z + r >= max(z + r) - one mean diameter,
and the bulk porosity is that of `packing` (two mean diameters in from floor, side walls and top).
A bed with periodic sides has no side walls: its pairs across the boundary count by the minimum
image, and its bulk region spans the whole period in x and y.
A prepared bed that fails acceptance raises `BedNotAccepted` (exit 3) naming what failed by how much.
"""

import math
import time

import numpy as np

from ..errors import GuardTrip
from ..physics.timestep import AUTO_FRACTION
from .progress import Progress

SETTLE_DAMPING_RAYLEIGH = 0.1   # lattice settling drag: 0.1 / t_R (1/s)
# preparation dt: 0.6 t_R, with t_R the Rayleigh time of the smallest sphere (t_c is infinite at rest).
# The Rayleigh criterion guards impacts; the preparation has none. Its limits are elsewhere: a sphere
# landing at the drag's terminal speed (f g / zeta ~ 0.1 m/s) makes a Hertz contact of 0.25-0.35 us,
# about 14-20 steps; the stiffest contacts, at the bottom of a bed under 1000 g, vibrate at about
# 1e7 rad/s, omega dt ~ 0.2, 0.3 for the smallest spheres (Verlet is stable below 2; docs/physics.md
# sec. 1.2: the measured limit is lower than these estimates give); the relaxation drag 0.1 / t_R gives
# zeta dt = 0.06. Measured on the case's bed (`python benchmarks/bench_prepare.py --porosity 0.48
# --dt-fraction F`, README): accepted with Z 3.73-3.79 at every F from 0.2 to 2.4, not at 3.2. On the
# README's 14 beds all are accepted at 0.6, 13 at 0.8 (the 0.52 bed: max_force_ratio 0.119). 0.6
# takes a third of the steps of 0.2.
PREP_DT_FRACTION = 0.6
SWITCH_STEPS = 10               # steps over which Gamma goes from the preparation to the impact value
RELAX_DRAG_SPAN = 1e-3          # relaxation drag: from bed.settle_relax_damping down to this fraction of it
HOLD_FRACTION = 0.1             # shortest loaded hold after the switch, as a fraction of the load time
LOAD_MARGIN = 0.25              # the load ends at this share of bed.porosity_tolerance above the target,
LOAD_MAX_CONTACTLESS = 0.05     # once at most this share of the spheres has no contact
HOLD_MARGIN = 0.5               # the hold ends at this share of bed.porosity_tolerance below the target
CONTACT_GAP = 1e-8              # a contact: gap <= 1e-8 R* (pairs) or 1e-8 r (walls)
REFERENCE_SPEED = 0.2           # m/s: the quiet limit is a fraction of this incident's kinetic energy
QUIET_FRACTION = 1e-3           # kinetic energy limit of the undamped check, fraction of the above
MAX_TOP_MOVE = 1e-9             # m, largest move of the bed top during the undamped check
LOAD_QUIET_QUANTILE = 0.99      # the loaded bed's speed is reported as this quantile (a rattler may go on moving)
PLATE_STEPS = 10                # steps between moves of the press plate
PLATE_MAX_STEPS = 50_000_000    # give up pressing after this many steps
CHECK_STRIDE = 10               # steps between velocity samples of the undamped check
CHECK_SAMPLES = 10              # kinetic-energy samples of the undamped check


def _trapezoid(y, x):
    """Trapezoidal integral of y (samples along axis 0) over x (numpy < 2 has no trapezoid)."""
    y = np.asarray(y, dtype=float)
    dx = np.diff(np.asarray(x, dtype=float))
    mid = 0.5 * (y[1:] + y[:-1])
    return np.tensordot(dx, mid, axes=(0, 0))


class BedNotAccepted(GuardTrip):
    """A prepared bed failed its acceptance check (exit 3)."""

    def __init__(self, message, report=None):
        super().__init__(message, step=-1, particle=-1, quantity="bed_acceptance", suggested_dt=float("nan"))
        self.report = report


# ---------------------------------------------------------------------- measurement
def contact_counts(positions, radii, walls=(), period=None):
    """Per-sphere contact count (pairs + walls) and the pair list, from positions and radii alone.

    `walls`: (point, unit normal to the spheres' side) pairs; `period` (scene.periodic.LateralPeriod):
    periodic sides, pairs by the minimum image. A pair touches when its gap |x_i - x_j| - (r_i + r_j)
    <= 1e-8 R*, a sphere touches a wall when distance - r <= 1e-8 r."""
    from ..scene.periodic import near_pairs

    positions = np.asarray(positions, dtype=float)
    radii = np.asarray(radii, dtype=float)
    n = len(radii)
    z = np.zeros(n, dtype=int)
    pairs = np.zeros((0, 2), dtype=int)
    if n > 1:
        i, j, delta = near_pairs(positions, 2.0 * float(radii.max()) * (1.0 + 1e-7), period)
        gap = np.linalg.norm(delta, axis=1) - (radii[i] + radii[j])
        reduced = radii[i] * radii[j] / (radii[i] + radii[j])
        touch = gap <= CONTACT_GAP * reduced
        pairs = np.stack([i[touch], j[touch]], axis=1)
        np.add.at(z, pairs[:, 0], 1)
        np.add.at(z, pairs[:, 1], 1)
    for point, normal in walls:
        distance = (positions - np.asarray(point, dtype=float)) @ np.asarray(normal, dtype=float)
        z += (distance - radii <= CONTACT_GAP * radii).astype(int)
    return z, pairs


def bulk_porosity(positions, radii, box_min, box_max, periodic=False):
    """Bulk porosity (two mean diameters in from floor, side walls and max(z + r)), or None."""
    import packing
    from packing.metrics import bulk_solid_fraction

    try:
        bed = packing.Bed(positions=np.asarray(positions, dtype=float), radii=np.asarray(radii, dtype=float),
                          box_min=np.asarray(box_min, dtype=float), box_max=np.asarray(box_max, dtype=float),
                          periodic=periodic)
        solid = bulk_solid_fraction(bed)
    except (packing.PackingError, ValueError):
        return None
    return None if solid is None else 1.0 - solid


def drop_heights(positions, radii, falling, walls=(), period=None):
    """Centre heights at which the `falling` spheres, each moved straight down, first touch a
    sphere or a wall below them (lowest first, so that one may land on another that was dropped);
    the others keep theirs. `falling`: sphere indices, or groups of them (sequences) that touch
    one another and fall as one rigid cluster, down the shortest free path of their members.
    `walls`: (point, unit normal) pairs, those facing up block; `period`
    (scene.periodic.LateralPeriod): columns across periodic sides by the minimum image."""
    p = np.array(positions, dtype=float).reshape(-1, 3)
    radii = np.asarray(radii, dtype=float)
    groups = [np.atleast_1d(np.asarray(g, dtype=int)) for g in falling]
    for group in sorted(groups, key=lambda g: p[g, 2].min()):
        landing = []
        for i in group:
            z = _first_touch(p, radii, i, group, walls, period)
            if z is not None:
                landing.append((p[i, 2] - z, i, z))
        if not landing:
            continue
        fall, i, z = min(landing)
        if len(group) == 1:
            p[i, 2] = z                      # exactly where it touches
        else:
            p[group, 2] -= fall
    return p[:, 2]


def _first_touch(p, radii, i, group, walls, period):
    """Height of sphere i's centre where, moved straight down, it first meets a sphere outside
    `group` or a wall facing up; None if nothing is below it."""
    delta = p - p[i]
    if period is not None:
        delta = period.minimum_image(delta)
    reach = radii + radii[i]
    across = delta[:, 0] ** 2 + delta[:, 1] ** 2
    column = across < reach ** 2
    column[group] = False
    # moving down, sphere j is met where the centres are r_i + r_j apart, above j's centre
    touch = p[i, 2] + delta[column, 2] + np.sqrt(reach[column] ** 2 - across[column])
    heights = list(touch[touch <= p[i, 2]])
    for point, normal in walls:
        n = np.asarray(normal, dtype=float)
        if n[2] > 1e-12:
            z = point[2] + (radii[i] - n[0] * (p[i, 0] - point[0]) - n[1] * (p[i, 1] - point[1])) / n[2]
            if z <= p[i, 2]:
                heights.append(z)
    return max(heights) if heights else None


def unsupported_groups(positions, radii, walls=(), period=None):
    """The clusters of spheres that nothing holds up: connected components of the contact graph
    (contact_counts) of which no member touches a wall. A sphere without any contact is a cluster
    of one; two spheres stuck together and falling through a channel are one cluster."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    positions = np.asarray(positions, dtype=float)
    radii = np.asarray(radii, dtype=float)
    n = len(radii)
    z, pairs = contact_counts(positions, radii, walls, period)
    pair_count = np.bincount(pairs.ravel(), minlength=n)
    on_wall = z > pair_count
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    held = np.zeros(label.max() + 1, dtype=bool)
    held[label[on_wall]] = True
    return [np.flatnonzero(label == c) for c in np.flatnonzero(~held)]


def _histogram(values):
    counts = np.bincount(values) if len(values) else np.zeros(0, dtype=int)
    return {str(k): int(c) for k, c in enumerate(counts) if c}


def acceptance(positions, radii, walls, box_min, box_max, periodic=False):
    """Coordination, surface coordination, contactless spheres and bulk porosity of a bed (with
    `periodic` sides its contacts across the boundary count, by the minimum image)."""
    from ..scene.periodic import LateralPeriod

    radii = np.asarray(radii, dtype=float)
    positions = np.asarray(positions, dtype=float)
    period = LateralPeriod.of_bed({"periodic": periodic, "box_min": box_min, "box_max": box_max})
    z, pairs = contact_counts(positions, radii, walls, period)
    tops = positions[:, 2] + radii
    mean_d = 2.0 * float(np.mean(radii))
    surface = tops >= float(tops.max()) - mean_d
    return {
        "n": int(len(radii)),
        "coordination_mean": float(np.mean(z)),
        "coordination_histogram": _histogram(z),
        "surface_count": int(np.sum(surface)),
        "surface_coordination_mean": float(np.mean(z[surface])),
        "surface_coordination_histogram": _histogram(z[surface]),
        "contactless_count": int(np.sum(z == 0)),
        "contactless_fraction": float(np.mean(z == 0)),
        "surface_contactless_count": int(np.sum(z[surface] == 0)),
        "single_contact_count": int(np.sum(z == 1)),
        "n_pair_contacts": int(len(pairs)),
        "bulk_porosity": bulk_porosity(positions, radii, box_min, box_max, periodic),
        "top": float(tops.max()),
    }


def bed_walls(asm):
    """(point, normal) of every wall of the assembly but the press plate (parked outside pressing)."""
    plate = asm.bed_info.get("plate_wall")
    return [(tuple(w.point), tuple(w.normal)) for k, w in enumerate(asm.walls) if k != plate]


# ---------------------------------------------------------------------- lattice settling
def settle_lattice(sim):
    """Bring the bed to rest before t = 0: the scene's effects plus a numerical drag.

    The incident is held still meanwhile (the caller re-aims it). Runs at the automatic dt;
    none of it counts in the run's steps, time or energy."""
    engine, asm, bed = sim.engine, sim.assembly, sim.scene.bed
    start = time.perf_counter()
    settle_dt = AUTO_FRACTION * min(sim.t_rayleigh, sim.t_contact)
    damping = bed.settle_damping or SETTLE_DAMPING_RAYLEIGH / sim.t_rayleigh
    engine.dt[None] = settle_dt
    engine.damping[None] = damping
    max_time = bed.max_settle_time(False, asm.bed_height)
    max_steps = int(math.ceil(max_time / settle_dt))
    chunk = max(1, min(sim.chunk, max_steps))
    bed_ids = asm.bed_indices
    speed = math.inf
    bar = Progress("settle", max_steps, settle_dt, enabled=sim.progress)
    while sim.engine.step[None] < max_steps:
        sim._advance_engine(chunk)
        sim.engine.take_track_samples()
        sim._check_guards()
        speed = float(np.max(np.linalg.norm(sim.engine.state.velocity.to_numpy()[bed_ids], axis=1)))
        bar.update(sim.engine.step[None])
        if speed < bed.settle_quiet_speed:
            break
    bar.close(sim.engine.step[None])
    steps = int(sim.engine.step[None])
    quiet = speed < bed.settle_quiet_speed
    if not quiet:
        sim.warnings.append(f"the bed did not come to rest within bed.settle_max_time = {max_time} s "
                            f"(largest speed {speed:.3g} m/s > bed.settle_quiet_speed = {bed.settle_quiet_speed}); "
                            f"raise bed.settle_max_time")
    positions = sim.engine.state.position.to_numpy()[bed_ids]
    radii = asm.radius[bed_ids]
    report = {"method": "drag", "steps": steps, "time": steps * settle_dt, "dt": settle_dt, "damping": damping,
              "quiet_speed": bed.settle_quiet_speed, "max_speed": speed, "quiet": quiet,
              "top_before": asm.bed_top, "top_after": float(np.max(positions[:, 2] + radii)),
              "wall_time_s": time.perf_counter() - start}
    info = asm.bed_info
    report["bulk_porosity_before"] = (info.get("params") or {}).get("achieved", {}).get("bulk_porosity")
    report["bulk_porosity_after"] = bulk_porosity(positions, radii, info["box_min"], info["box_max"],
                                                  info["periodic"])
    return report


# ---------------------------------------------------------------------- loaded preparation
class _Preparation:
    def __init__(self, sim):
        self.sim = sim
        self.asm = sim.assembly
        self.bed = sim.scene.bed
        self.g = np.array(sim.scene.simulation.gravity, dtype=float)
        self.g_norm = float(np.linalg.norm(self.g))
        self.dt = PREP_DT_FRACTION * min(sim.t_rayleigh, sim.t_contact)
        self.bed_ids = self.asm.bed_indices
        self.chunk = max(1, min(sim.chunk, 1000))
        self.phases = {}
        self.gamma_impact = None
        self.gamma_table = None
        if "adhesion" in sim.scene.simulation.effects:
            self.gamma_impact = sim.engine.pairs.table.surface_energy.to_numpy()
        self.current_gamma = self.gamma_impact

    # the engine may be replaced (longer rows) by any advance: its pair table starts from the scene's
    def _set_gamma(self, table):
        self.current_gamma = table
        if table is not None:
            pairs = self.sim.engine.pairs
            pairs.table.surface_energy.from_numpy(np.ascontiguousarray(table, dtype=pairs.host_real))

    def _advance(self, n):
        before = self.sim.engine
        self.sim._advance_engine(n)
        if self.sim.engine is not before:
            self._set_gamma(self.current_gamma)
        self.sim.engine.take_track_samples()
        self.sim._check_guards()

    def _set(self, gravity_factor=None, damping=None):
        engine = self.sim.engine
        if gravity_factor is not None:
            engine.gravity[None] = tuple(self.g * gravity_factor)
        if damping is not None:
            engine.damping[None] = damping

    def _bed_velocity(self):
        return self.sim.engine.state.velocity.to_numpy()[self.bed_ids]

    def _bed_kinetic(self):
        v = self._bed_velocity()
        return float(0.5 * np.sum(self.asm.mass[self.bed_ids] * np.einsum("ij,ij->i", v, v)))

    def _bed_top(self):
        p = self.sim.engine.state.position.to_numpy()[self.bed_ids]
        return float(np.max(p[:, 2] + self.asm.radius[self.bed_ids]))

    def _bulk_porosity_now(self):
        p, r = self._bed_now()
        info = self.asm.bed_info
        return bulk_porosity(p, r, info["box_min"], info["box_max"], info["periodic"])

    def _drop_falling(self):
        """Move every cluster of bed spheres that nothing holds up (unsupported_groups: a sphere
        without a contact, or spheres touching only one another) straight down, as one rigid
        body, to its first touch (drop_heights: on any particle of the scene or a wall facing up);
        how many spheres and clusters, and how far they fell."""
        engine = self.sim.engine
        positions = engine.state.position.to_numpy()
        ids, walls = self.bed_ids, bed_walls(self.asm)
        groups = [ids[g] for g in unsupported_groups(positions[ids], self.asm.radius[ids], walls, self.sim.period)]
        if not groups:
            return {"count": 0, "clusters": 0, "max_fall": 0.0, "median_fall": 0.0}
        falling = np.concatenate(groups)
        z = drop_heights(positions, self.asm.radius, groups, walls, self.sim.period)
        fall = positions[falling, 2] - z[falling]
        positions[:, 2] = z
        # the next step's skin check sees the move and rebuilds the neighbour rows
        engine.state.position.from_numpy(positions)
        return {"count": int(len(falling)), "clusters": int(sum(len(g) > 1 for g in groups)),
                "max_fall": float(fall.max()), "median_fall": float(np.median(fall))}

    def _topple_restless(self, ratio):
        """Topple (topple.topple) each cluster of two or more spheres that a single contact holds up
        and that holds a sphere whose net force in the last check was at least bed.max_force_ratio
        of its weight, and stop it; how many spheres and clusters, and the largest angle turned."""
        from .topple import bridge_tree, clusters_to_topple, topple

        engine, ids = self.sim.engine, self.bed_ids
        positions = engine.state.position.to_numpy()
        radii, mass, walls = self.asm.radius, self.asm.mass, bed_walls(self.asm)
        z, pairs = contact_counts(positions[ids], radii[ids], walls, self.sim.period)
        tree = bridge_tree(pairs, z - np.bincount(pairs.ravel(), minlength=len(ids)), len(ids))
        groups = clusters_to_topple(tree, np.flatnonzero(ratio >= self.bed.max_force_ratio))
        moved, angles = [], []
        up = -self.g / self.g_norm
        for group, member, supporter in groups:
            # every particle of the scene is an obstacle, as in the drop
            group, member = ids[group], ids[member]
            supporter = None if supporter is None else ids[supporter]
            turned = topple(positions, radii, mass, group, member, supporter, walls, self.sim.period, up)
            if turned is None:
                continue
            positions[group], angle = turned
            moved.append(group)
            angles.append(angle)
        if moved:
            moved = np.concatenate(moved)
            # wrapped, if periodic, at the neighbour rebuild that the move sets off
            engine.state.position.from_numpy(positions)
            velocity = engine.state.velocity.to_numpy()
            velocity[moved] = 0.0
            engine.state.velocity.from_numpy(velocity)
            if hasattr(engine.state, "angular_velocity"):
                spin = engine.state.angular_velocity.to_numpy()
                spin[moved] = 0.0
                engine.state.angular_velocity.from_numpy(spin)
        return {"count": int(len(moved)), "clusters": len(angles), "max_angle": float(max(angles, default=0.0))}

    def _contactless(self):
        return int(np.sum(self.sim.engine.state.n_contacts.to_numpy()[self.bed_ids] == 0))

    def _steps(self, duration):
        return max(1, int(math.ceil(duration / self.dt)))

    def _prep_table(self, gamma_prep):
        """The pair table with the bed material's Gamma replaced by the preparation value."""
        table = self.gamma_impact.copy()
        k = [m.name for m in self.asm.materials].index(self.bed.material)
        gammas = np.array([m.surface_energy or 0.0 for m in self.asm.materials], dtype=float)
        gammas[k] = gamma_prep
        return np.sqrt(np.outer(gammas, gammas)).astype(table.dtype)

    def run(self):
        sim, bed = self.sim, self.bed
        wall_start = time.perf_counter()
        engine = sim.engine
        engine.dt[None] = self.dt
        factor = bed.settle_gravity_factor
        load_drag = bed.settle_damping if bed.settle_damping is not None else 1e5
        relax_drag = bed.settle_relax_damping if bed.settle_relax_damping is not None else \
            SETTLE_DAMPING_RAYLEIGH / sim.t_rayleigh
        gamma_prep = bed.prep_surface_energy
        if self.gamma_impact is not None and gamma_prep is not None:
            self._set_gamma(self._prep_table(gamma_prep))
        height = self.asm.bed_height
        load_time = bed.load_time(height)
        n_load_max = self._steps(load_time)
        shortest_hold = self._steps(HOLD_FRACTION * load_time)
        longest_hold = max(shortest_hold, self._steps(bed.max_settle_time(True, height) - load_time))
        n_relax_check = self._steps(bed.settle_relax_time) + self._steps(bed.settle_check_time)
        total = (n_load_max + SWITCH_STEPS + longest_hold + shortest_hold + self._steps(bed.settle_release_time)
                 + bed.settle_relax_tries * n_relax_check)
        bar = Progress("prepare", total, self.dt, enabled=sim.progress)

        # 1. loaded: the bulk compacts at a near-steady rate the whole time (0.48 beds: about 0.01
        # per 60 us at 1000 g, the median sphere still at ~1 cm/s after 0.4 ms), at a rate that
        # differs from seed to seed (the same start ended 0.466-0.474 after 0.4 ms). So the load
        # ends as soon as the bulk porosity is down to LOAD_MARGIN of the tolerance above the
        # target (displacement control, like the tablet pressed to a volume), within
        # bed.settle_load_time; the hold (step 2) compacts a little more. Not before most spheres
        # have landed, though: while the bed falls as a whole, its bulk region (measured down from
        # its top) sees the porosity of a bed that has not settled. A press sets the density
        # itself: then the load lasts bed.settle_load_time.
        t0 = time.perf_counter()
        self._set(factor, load_drag)
        to_target = bed.press is None
        load_end_porosity = bed.porosity + LOAD_MARGIN * bed.porosity_tolerance
        n_load, reached, porosity = 0, False, None
        while n_load < n_load_max and not reached:
            n = min(self.chunk, n_load_max - n_load)
            self._run_steps(n, bar)
            n_load += n
            if to_target and self._contactless() <= LOAD_MAX_CONTACTLESS * len(self.bed_ids):
                porosity = self._bulk_porosity_now()
                reached = porosity is not None and porosity <= load_end_porosity
        speeds = np.linalg.norm(self._bed_velocity(), axis=1)
        self.phases["load"] = {"steps": n_load, "time": n_load * self.dt, "max_time": load_time,
                               "gravity_factor": factor, "damping": load_drag, "surface_energy": gamma_prep,
                               "ended": "porosity" if reached else "time",
                               "bulk_porosity": porosity if reached else self._bulk_porosity_now(),
                               "max_speed": float(np.max(speeds)),
                               "bulk_speed": float(np.quantile(speeds, LOAD_QUIET_QUANTILE)),
                               "contactless": self._contactless(), "wall_time_s": time.perf_counter() - t0}
        # 1b. press (still loaded, preparation Gamma)
        if bed.press is not None:
            self.phases["press"] = self._press(bed.press, bar)
        # 2. switch Gamma while loaded, then hold
        t0 = time.perf_counter()
        if self.gamma_impact is not None and gamma_prep is not None:
            start_table = self.current_gamma
            for k in range(1, SWITCH_STEPS + 1):
                self._set_gamma(start_table + (self.gamma_impact - start_table) * (k / SWITCH_STEPS))
                self._advance(1)
        # Held loaded at the impact Gamma until every sphere has landed (one still falling in a void
        # at the release stays a rattler: 1 g takes ~0.5 ms to close 1 um), for at least
        # HOLD_FRACTION of the load time. The deep bulk, which carries more of the raised weight
        # above it than adhesion holds, goes on compacting (0.0002-0.013 in 200 us on the case's
        # beds): whenever the bulk porosity is HOLD_MARGIN of the tolerance below the target, the
        # hold ends, however short.
        hold_end_porosity = bed.porosity - HOLD_MARGIN * bed.porosity_tolerance
        hold, ended = 0, "time"
        while hold < longest_hold:
            n = min(self.chunk, longest_hold - hold)
            self._run_steps(n, bar)
            hold += n
            falling = self._contactless()
            porosity = self._bulk_porosity_now() if to_target else None
            if porosity is not None and porosity <= hold_end_porosity:
                ended = "porosity"
                break
            if hold >= shortest_hold and falling == 0:
                ended = "landed"
                break
        # The last ones fall straight down at the drag's terminal speed through channels in a bed
        # locked beside them (with no contact nothing pushes them sideways), up to ~50 um more
        # (phases.switch.dropped.max_fall), which would take them another ~0.5 ms. Their fall is run
        # forward instead: each moved down its free path to its first touch, as fast as it was
        # falling, then held loaded to land and lock.
        dropped = self._drop_falling()
        if dropped["count"]:
            self._run_steps(shortest_hold, bar)
            hold += shortest_hold
            falling = self._contactless()
        self.phases["switch"] = {"steps": SWITCH_STEPS + hold, "time": (SWITCH_STEPS + hold) * self.dt,
                                 "ended": ended, "dropped": dropped, "contactless": falling,
                                 "bulk_porosity": self._bulk_porosity_now(), "wall_time_s": time.perf_counter() - t0}
        # 3. release: gravity back to 1 g
        t0 = time.perf_counter()
        n_release = self._steps(bed.settle_release_time)
        self._ramp(n_release, bar, lambda s: self._set(factor + (1.0 - factor) * s))
        self._set(1.0)
        self.phases["release"] = {"steps": n_release, "time": n_release * self.dt,
                                  "wall_time_s": time.perf_counter() - t0}
        # 4-5. relax, then check undamped; a bed not yet at rest (a sphere still rolling off its
        # support, a chain still turning) is relaxed and checked again, bed.settle_relax_tries in all;
        # before it is relaxed again, the clusters that one contact holds up and that are still not
        # at rest are toppled about it (topple.py)
        tries, toppled = [], None
        for attempt in range(bed.settle_relax_tries):
            if attempt:
                toppled = self._topple_restless(ratio)
            tries.append(self._relax(bar, relax_drag))
            kinetic, top_move, ratio = self._check(bar)
            tries[-1].update({"check_kinetic_max": kinetic, "check_top_move": top_move,
                              "max_force_ratio": float(np.max(ratio))})
            if toppled is not None:
                tries[-1]["toppled"] = toppled
            if not restless(kinetic, self.kinetic_limit(), top_move, float(np.max(ratio)), bed):
                break
        self.phases["relax"] = {"tries": len(tries), "steps": sum(t["steps"] for t in tries),
                                "time": sum(t["time"] for t in tries),
                                "wall_time_s": sum(t["wall_time_s"] for t in tries), "each": tries}
        bar.close(sim.engine.step[None])
        steps = int(sim.engine.step[None])
        return self._report(steps, kinetic, top_move, ratio, time.perf_counter() - wall_start)

    def _relax(self, bar, relax_drag):
        """The drag falls geometrically, RELAX_DRAG_SPAN over the relax time, then to zero.

        Each mode is damped best near critical drag, twice its frequency: from ~6e6 rad/s (a
        contact) down to ~4e4 rad/s (a sphere rocking on a single contact). A linear ramp spends
        its last 3 % below 1e5 1/s, too short for the slow modes, which the strong drag before
        only froze out of equilibrium."""
        t0 = time.perf_counter()
        n_relax = self._steps(self.bed.settle_relax_time)
        self._ramp(n_relax, bar, lambda s: self._set(damping=relax_drag * RELAX_DRAG_SPAN ** s))
        self._set(damping=0.0)
        return {"steps": n_relax, "time": n_relax * self.dt, "damping_start": relax_drag,
                "damping_end": relax_drag * RELAX_DRAG_SPAN, "wall_time_s": time.perf_counter() - t0}

    def _check(self, bar):
        """The undamped check: largest kinetic energy, largest move of the top, and each sphere's
        net force over its weight (0 for a sphere without contacts)."""
        sim = self.sim
        t0 = time.perf_counter()
        n_check = self._steps(self.bed.settle_check_time)
        top_start = self._bed_top()
        v_start = self._bed_velocity()
        kinetic, top_move = self._bed_kinetic(), 0.0
        # velocities sampled every CHECK_STRIDE steps: kinetic energy, top, and the windowed mean force
        samples = max(CHECK_SAMPLES, n_check // CHECK_STRIDE)
        bounds = [(n_check * k) // samples for k in range(samples + 1)]
        times, velocities = [0.0], [v_start]
        for k in range(samples):
            n = bounds[k + 1] - bounds[k]
            if n <= 0:
                continue
            self._run_steps(n, bar)
            v = self._bed_velocity()
            times.append(bounds[k + 1] * self.dt)
            velocities.append(v)
            kinetic = max(kinetic, float(0.5 * np.sum(self.asm.mass[self.bed_ids] * np.einsum("ij,ij->i", v, v))))
            top_move = max(top_move, abs(self._bed_top() - top_start))
        # The net force that does not average out: friction included as the integrator applies it
        # (the force of one evaluation lacks the friction that holds a resting sphere, this friction
        # law acting on sliding only), contact vibrations removed by a Hann window w over the check:
        # a = -integral(v w') / integral(w), exact for a constant force, vibrations of period
        # P << T leak in as (P/T)^3.
        check_time = n_check * self.dt
        mass = self.asm.mass[self.bed_ids]
        weight = mass * self.g_norm
        t = np.array(times) / check_time
        vel = np.stack(velocities)                                   # (samples, n, 3)
        w = 0.5 - 0.5 * np.cos(2.0 * np.pi * t)
        dw = np.pi * np.sin(2.0 * np.pi * t) / check_time            # dw/dt
        acceleration = -_trapezoid(vel * dw[:, None, None], times) / _trapezoid(w, times)
        mean_force = np.linalg.norm(acceleration, axis=1) * mass
        endpoint_force = np.linalg.norm(vel[-1] - vel[0], axis=1) * mass / check_time
        instant = np.linalg.norm(sim.engine.state.force.to_numpy()[self.bed_ids], axis=1)
        self.contacts_end = sim.engine.state.n_contacts.to_numpy()[self.bed_ids]
        self.speed_end = np.linalg.norm(self._bed_velocity(), axis=1)
        touching = self.contacts_end > 0
        ratio = np.where(touching, mean_force / weight, 0.0)
        self.instant_ratio = np.where(touching, instant / weight, 0.0)
        self.endpoint_ratio = np.where(touching, endpoint_force / weight, 0.0)
        self.phases["check"] = {"steps": n_check, "time": n_check * self.dt, "wall_time_s": time.perf_counter() - t0}
        return kinetic, top_move, ratio

    # ------------------------------------------------------------------ pressing
    def _bed_now(self):
        p = self.sim.engine.state.position.to_numpy()[self.bed_ids]
        return p, self.asm.radius[self.bed_ids]

    def _plate_pressure(self, z_plate, area):
        """Plate force / area from the spheres' overlaps with the plate, by the normal law on loading
        (Hertz, or Thornton's loading curve with plasticity): exact while the plate moves down."""
        p, r = self._bed_now()
        overlap = r - (z_plate - p[:, 2])
        touching = overlap > 0.0
        if not np.any(touching):
            return 0.0
        d, rr = overlap[touching], r[touching]
        table = self.sim.engine.pairs.table
        a, b = self.bed_material, self.plate_material
        e_star = float(table.effective_modulus.to_numpy()[a, b])
        force = 4.0 / 3.0 * e_star * np.sqrt(rr) * d ** 1.5
        if "plasticity" in self.sim.scene.simulation.effects:
            y = float(table.yield_stress.to_numpy()[a, b])
            d_el = (math.pi / 2.0) ** 2 * rr * y ** 2 / e_star ** 2
            f_el = (math.pi * y) ** 3 * rr ** 2 / (6.0 * e_star ** 2)
            force = np.where(d > d_el, f_el + math.pi * rr * y * (d - d_el), force)
        return float(np.sum(force)) / area

    def _set_plate(self, z):
        self.sim.engine.move_wall(self.plate, (0.0, 0.0, float(z)))

    def _porosities(self):
        p, r = self._bed_now()
        info = self.asm.bed_info
        area = (info["box_max"][0] - info["box_min"][0]) * (info["box_max"][1] - info["box_min"][1])
        top = float(np.max(p[:, 2] + r))
        solid = float(np.sum(4.0 / 3.0 * math.pi * r ** 3))
        return {"bulk_porosity": self._bulk_porosity_now(),
                "global_porosity": 1.0 - solid / (area * (top - info["box_min"][2]))}

    def _coordination_now(self):
        p, r = self._bed_now()
        info = self.asm.bed_info
        a = acceptance(p, r, bed_walls(self.asm), info["box_min"], info["box_max"], info["periodic"])
        return {key: a[key] for key in ("coordination_mean", "surface_coordination_mean")}

    def _press(self, press, bar):
        from ..scene.assembly import PLATE_MATERIAL, PLATE_PARKED

        t0 = time.perf_counter()
        info = self.asm.bed_info
        names = [m.name for m in self.asm.materials]
        self.plate = info["plate_wall"]
        self.bed_material = names.index(self.bed.material)
        self.plate_material = names.index(PLATE_MATERIAL)
        area = (info["box_max"][0] - info["box_min"][0]) * (info["box_max"][1] - info["box_min"][1])
        floor = info["box_min"][2]
        p, r = self._bed_now()
        solid = float(np.sum(4.0 / 3.0 * math.pi * r ** 3))
        before = {**self._coordination_now(), **self._porosities()}
        z = float(np.max(p[:, 2] + r)) + 1e-7
        z_start = z
        z_target = floor + solid / ((1.0 - press.porosity) * area) if press.porosity is not None else floor
        step = PLATE_STEPS
        peak, steps = 0.0, 0
        # down
        while True:
            pressure = self._plate_pressure(z, area)
            peak = max(peak, pressure)
            if press.pressure is not None and pressure >= press.pressure:
                break
            if z <= z_target:
                break
            z = max(z - press.speed * step * self.dt, z_target)
            self._set_plate(z)
            self._advance(step)
            steps += step
            if steps > PLATE_MAX_STEPS:
                raise BedNotAccepted(f"bed.press: the plate did not reach its target in {PLATE_MAX_STEPS} steps "
                                     f"(at {z:.4g} m, target {z_target:.4g} m, pressure {pressure:.3g} Pa); raise "
                                     f"bed.press.speed")
        bottom = z
        down_steps = steps
        # hold
        self._run_steps(self._steps(press.hold) if press.hold > 0 else 0, bar)
        pressed = {**self._coordination_now(), **self._porosities()}
        # back up
        speed = press.release_speed or press.speed
        while z < z_start:
            z = min(z + speed * step * self.dt, z_start)
            self._set_plate(z)
            self._advance(step)
            steps += step
        self._set_plate(info["box_max"][2] + PLATE_PARKED)
        bar.update(self.sim.engine.step[None])
        return {"control": "porosity" if press.porosity is not None else "pressure",
                "target_porosity": press.porosity, "target_pressure": press.pressure,
                "peak_pressure": peak, "plate_start": z_start, "plate_lowest": bottom,
                "global_porosity_at_lowest": 1.0 - solid / (area * (bottom - floor)),
                "before": before, "pressed": pressed, "down_steps": down_steps,
                "steps": steps + (self._steps(press.hold) if press.hold > 0 else 0),
                "wall_time_s": time.perf_counter() - t0}

    def _run_steps(self, n, bar):
        while n > 0:
            k = min(self.chunk, n)
            self._advance(k)
            n -= k
            bar.update(self.sim.engine.step[None])

    def _ramp(self, n, bar, apply, pieces=20):
        """Advance n steps in `pieces` equal parts, calling apply(s) with s in (0, 1] before each."""
        pieces = max(1, min(pieces, n))
        done = 0
        for p in range(1, pieces + 1):
            apply(p / pieces)
            k = (n * p) // pieces - done
            self._run_steps(k, bar)
            done += k

    def kinetic_limit(self):
        """J, the undamped check's kinetic energy limit: QUIET_FRACTION of the reference incident's."""
        return QUIET_FRACTION * self.reference_energy()

    def reference_energy(self):
        scene = self.sim.scene
        if scene.impact is not None:
            diameter, material = scene.impact.diameter, scene.impact.material
        else:
            diameter, material = 2.0 * float(np.mean(self.asm.radius[self.bed_ids])), self.bed.material
        density = scene.materials[material].density
        mass = density * math.pi / 6.0 * diameter ** 3
        return 0.5 * mass * REFERENCE_SPEED ** 2

    def _report(self, steps, kinetic, top_move, ratio, wall_time):
        sim, asm, bed = self.sim, self.asm, self.bed
        info = asm.bed_info
        positions = sim.engine.state.position.to_numpy()[self.bed_ids]
        radii = asm.radius[self.bed_ids]
        generated = generated_acceptance(asm)
        after = acceptance(positions, radii, bed_walls(asm), info["box_min"], info["box_max"], info["periodic"])
        limit = self.kinetic_limit()
        worst = int(np.argmax(ratio))
        unrest = restless(kinetic, limit, top_move, float(ratio[worst]), bed, int(self.bed_ids[worst]))
        report = {
            "method": "loaded",
            "steps": steps, "time": steps * self.dt, "dt": self.dt,
            "damping": self.phases["load"]["damping"],
            "gravity_factor": bed.settle_gravity_factor,
            "prep_surface_energy": bed.prep_surface_energy,
            "phases": self.phases,
            "press": self.phases.get("press"),
            "coordination_mean": after["coordination_mean"],
            "surface_coordination_mean": after["surface_coordination_mean"],
            "coordination_histogram": after["coordination_histogram"],
            "surface_coordination_histogram": after["surface_coordination_histogram"],
            "contactless_count": after["contactless_count"],
            "contactless_fraction": after["contactless_fraction"],
            "surface_contactless_count": after["surface_contactless_count"],
            "single_contact_count": after["single_contact_count"],
            "surface_count": after["surface_count"],
            "max_force_ratio": float(ratio[worst]),
            "max_force_particle": int(self.bed_ids[worst]),
            "max_force_particle_contacts": int(self.contacts_end[worst]),
            "max_force_particle_speed": float(self.speed_end[worst]),
            "force_ratio_above_limit": int(np.sum(ratio >= bed.max_force_ratio)),
            "force_ratio_median": float(np.median(ratio)),
            "force_ratio_method": "net force over the undamped check, Hann-windowed mean of m dv/dt (friction "
                                  "included, contact vibrations averaged out), over spheres in contact "
                                  "(contactless spheres are counted in contactless_count)",
            "max_force_ratio_endpoints": float(np.max(self.endpoint_ratio)),
            "max_force_ratio_instant": float(np.max(self.instant_ratio)),
            "force_ratio_instant_median": float(np.median(self.instant_ratio)),
            "check_time": self.phases["check"]["time"],
            "check_kinetic_max": kinetic,
            "check_kinetic_limit": limit,
            "check_top_move": top_move,
            "quiet": "kinetic" not in unrest and "top_move" not in unrest,
            "porosity_target": bed.porosity,
            "bulk_porosity_generated": generated["bulk_porosity"],
            "bulk_porosity_before": generated["bulk_porosity"],
            "bulk_porosity_after": after["bulk_porosity"],
            "generated": {k: generated[k] for k in ("coordination_mean", "surface_coordination_mean",
                                                    "contactless_fraction")},
            "top_before": generated["top"], "top_after": after["top"],
            "wall_time_s": wall_time,
        }
        report["failed"] = failures(report, bed, unrest)
        report["accepted"] = not report["failed"]
        return report


def generated_acceptance(asm):
    info = asm.bed_info
    ids = asm.bed_indices
    return acceptance(asm.position[ids], asm.radius[ids], bed_walls(asm), info["box_min"], info["box_max"],
                      info["periodic"])


def restless(kinetic, kinetic_limit, top_move, force_ratio, bed, particle=None):
    """Why a bed is not at rest after its undamped check, by check ("max_force_ratio", "kinetic",
    "top_move"; empty: at rest): the largest net force over weight, kinetic energy and move of the top."""
    out = {}
    if not force_ratio < bed.max_force_ratio:
        which = f" (particle {particle})" if particle is not None else ""
        out["max_force_ratio"] = (f"max_force_ratio = {force_ratio:.3g} >= bed.max_force_ratio = "
                                  f"{bed.max_force_ratio:g}{which}")
    if not kinetic < kinetic_limit:
        out["kinetic"] = f"kinetic energy {kinetic:.3g} J during the undamped check >= {kinetic_limit:.3g} J"
    if not top_move < MAX_TOP_MOVE:
        out["top_move"] = f"bed top moved {top_move:.3g} m during the undamped check >= {MAX_TOP_MOVE:g} m"
    return out


def failures(report, bed, unrest):
    """What a prepared bed failed, each with its value and its limit (empty: accepted); `unrest`:
    what `restless` found in its last check."""
    out = []
    if report["contactless_fraction"] > bed.max_contactless_fraction:
        out.append(f"contactless_fraction = {report['contactless_fraction']:.4g} > bed.max_contactless_fraction = "
                   f"{bed.max_contactless_fraction:g} ({report['contactless_count']} spheres)")
    rest = list(unrest.values())
    if rest:
        tries = report["phases"]["relax"]["tries"]
        rest[-1] += (f" (not at rest after {tries} relaxation{'s' if tries > 1 else ''} of "
                     f"bed.settle_relax_time = {bed.settle_relax_time:g} s; raise it or bed.settle_relax_tries)")
    out += rest
    after = report["bulk_porosity_after"]
    if after is None:
        out.append("bulk porosity not measurable (bed too small for a bulk region two mean diameters in)")
    elif abs(after - bed.porosity) > bed.porosity_tolerance:
        out.append(f"bulk porosity {after:.4f} is {after - bed.porosity:+.4f} from bed.porosity = {bed.porosity} "
                   f"(bed.porosity_tolerance = {bed.porosity_tolerance:g}); set bed.compaction = "
                   f"{bed.compaction + bed.porosity - after:.4f}")
    if report["coordination_mean"] < bed.min_coordination:
        out.append(f"coordination_mean = {report['coordination_mean']:.3f} < bed.min_coordination = "
                   f"{bed.min_coordination:g}")
    if report["surface_coordination_mean"] < bed.min_surface_coordination:
        out.append(f"surface_coordination_mean = {report['surface_coordination_mean']:.3f} < "
                   f"bed.min_surface_coordination = {bed.min_surface_coordination:g}")
    return out


def prepare_bed(sim):
    """The loaded preparation of a random bed (see the module docstring); returns its report.

    Raises BedNotAccepted when the prepared bed fails acceptance."""
    report = _Preparation(sim).run()
    if report["failed"]:
        raise BedNotAccepted("the prepared bed failed acceptance: " + "; ".join(report["failed"]), report)
    return report




# ---------------------------------------------------------------------- prepared beds: save and load
PREPARED_FORMAT = 3             # 3: clusters held by one contact toppled between relaxations


def bed_key(scene):
    """Hash of everything a prepared bed depends on: the [bed] table (but `prepared`), the
    materials, the effects, gravity, precision, the preparation's dt fraction and its format."""
    import dataclasses
    import hashlib
    import json

    bed = dataclasses.asdict(scene.bed)
    bed.pop("prepared", None)
    sim = scene.simulation
    data = {"bed": bed, "materials": {k: dataclasses.asdict(m) for k, m in sorted(scene.materials.items())},
            "effects": sorted(sim.effects), "gravity": list(sim.gravity), "precision": sim.precision,
            "dt_fraction": PREP_DT_FRACTION, "format": PREPARED_FORMAT}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _bed_wall_range(asm):
    """Indices of the container walls the bed brought (after the scene's own walls; not the plate)."""
    first = asm.bed_info.get("first_wall", len(asm.walls))
    return range(first, first + asm.bed_info.get("n_walls", 0))


def prepared_arrays(sim):
    """The arrays of a prepared bed file: packing's bed keys, velocities, contact history, report."""
    import json

    asm, engine = sim.assembly, sim.engine
    ids = asm.bed_indices
    info = asm.bed_info
    local = -np.ones(asm.n, dtype=np.int64)
    local[ids] = np.arange(len(ids))
    positions = engine.state.position.to_numpy()[ids].astype(np.float64)
    if sim.period is not None:
        positions = sim.period.wrap(positions)[0]     # in the box, as the engine's next build would put them
    arrays = {
        "positions": positions,
        "radii": asm.radius[ids].astype(np.float64),
        "box_min": np.array(info["box_min"], dtype=np.float64),
        "box_max": np.array(info["box_max"], dtype=np.float64),
        "periodic": np.array(bool(info["periodic"])),
        "seed": np.array(json.dumps((info.get("params") or {}).get("seed"))),
        "params": np.array(json.dumps({"preparation": sim.settle_report,
                                       "generated": info.get("params") or {}}, default=float)),
        "velocities": engine.state.velocity.to_numpy()[ids].astype(np.float64),
        "prepared_format": np.array(PREPARED_FORMAT),
        "preparation": np.array(json.dumps(sim.settle_report, default=float)),
        "key": np.array(bed_key(sim.scene)),
    }
    if hasattr(engine.state, "angular_velocity"):
        arrays["angular_velocities"] = engine.state.angular_velocity.to_numpy()[ids].astype(np.float64)
    names = []
    if engine.history is not None:
        snap = engine.snapshot()
        partner = snap["neighbours.partner"]
        count = snap["neighbours.partner_count"]
        cap = partner.shape[1]
        rows, cols = [], []
        for i in ids:
            for k in range(int(count[i])):
                j = int(partner[i, k])
                if local[j] >= 0:
                    rows.append(i)
                    cols.append(k)
        rows, cols = np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64)
        arrays["history_pairs"] = np.stack([local[rows], local[partner[rows, cols]]], axis=1).reshape(-1, 2)
        walls = list(_bed_wall_range(asm))
        for f in engine.history.fields:
            value = snap[f"history.{f.name}"]
            arrays[f"history_pair_{f.name}"] = value[rows, cols].astype(np.float64)
            arrays[f"history_wall_{f.name}"] = value[ids][:, [cap + w for w in walls]].astype(np.float64)
            names.append(f.name)
    arrays["history_fields"] = np.array(json.dumps(names))
    return arrays


def save_prepared(path, sim):
    """Write the prepared bed of `sim` to an .npz, atomically."""
    from ..io.output import atomic_write_with

    arrays = prepared_arrays(sim)

    def write(tmp):
        with open(tmp, "wb") as stream:
            np.savez(stream, **arrays)

    atomic_write_with(path, write)


def read_prepared(path, n_bed):
    """The extras of a prepared bed file (velocities, history, report), or None for a plain bed file.
    packing.load_bed has read the bed's own keys; the preparation's are checked here (a damaged
    member, a wrong type or shape is a one-line SceneError)."""
    import json
    import zipfile
    import zlib

    from ..errors import SceneError

    path = str(path)
    if not path.lower().endswith(".npz"):
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if "prepared_format" not in data.files:
                return None
            return _prepared_extras(data, n_bed)
    except (KeyError, ValueError, TypeError, OSError, EOFError, RecursionError, zipfile.BadZipFile,
            zlib.error) as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise SceneError(f"bed.path = {path!r} is not a valid prepared bed ({detail}); prepare it again with "
                         f"taichi-dem prepare") from None


def _prepared_extras(data, n_bed):
    import json

    fmt = int(data["prepared_format"])
    if fmt != PREPARED_FORMAT:
        raise ValueError(f"format {fmt}, this version reads {PREPARED_FORMAT}")
    out = {"velocities": np.array(data["velocities"], dtype=np.float64),
           "preparation": json.loads(str(data["preparation"])),
           "history_fields": json.loads(str(data["history_fields"])), "pairs": None,
           "key": str(data["key"]) if "key" in data.files else None}
    if out["preparation"] is not None and not isinstance(out["preparation"], dict):
        raise ValueError(f"preparation is {type(out['preparation']).__name__}, not a JSON table")
    if not isinstance(out["history_fields"], list) or not all(isinstance(f, str) for f in out["history_fields"]):
        raise ValueError("history_fields is not a JSON list of names")
    if out["velocities"].shape != (n_bed, 3) or not np.all(np.isfinite(out["velocities"])):
        raise ValueError(f"velocities of shape {out['velocities'].shape}, expected ({n_bed}, 3), finite")
    if "angular_velocities" in data.files:
        out["angular_velocities"] = np.array(data["angular_velocities"], dtype=np.float64)
        if out["angular_velocities"].shape != (n_bed, 3) or not np.all(np.isfinite(out["angular_velocities"])):
            raise ValueError(f"angular_velocities of shape {out['angular_velocities'].shape}, expected ({n_bed}, 3), "
                             f"finite")
    if out["history_fields"]:
        pairs = np.array(data["history_pairs"], dtype=np.int64).reshape(-1, 2)
        if pairs.size and (pairs.min() < 0 or pairs.max() >= n_bed):
            raise ValueError("history_pairs name spheres that are not in the bed")
        out["pairs"] = pairs
        for name in out["history_fields"]:
            out[f"pair_{name}"] = np.array(data[f"history_pair_{name}"], dtype=np.float64)
            out[f"wall_{name}"] = np.array(data[f"history_wall_{name}"], dtype=np.float64)
            # scalar histories: one value per pair and wall slot; vector ones (the spring's stretch): three
            pair_shape, wall_shape = out[f"pair_{name}"].shape, out[f"wall_{name}"].shape
            vector = pair_shape[1:] == (3,)
            if pair_shape[:1] != (len(pairs),) or len(pair_shape) != 1 + vector \
                    or len(wall_shape) != 2 + vector or wall_shape[0] != n_bed or wall_shape[2:] != pair_shape[1:]:
                raise ValueError(f"history_{name} does not match the bed")
            if not (np.all(np.isfinite(out[f"pair_{name}"])) and np.all(np.isfinite(out[f"wall_{name}"]))):
                raise ValueError(f"history_{name} holds NaN or infinite values")
    return out


def load_prepared(sim, extras):
    """Put a prepared bed's velocities and contact history into the engine (after its first
    neighbour build), then evaluate the forces again with that history."""
    asm, engine = sim.assembly, sim.engine
    ids = asm.bed_indices
    velocity = engine.state.velocity.to_numpy()
    velocity[ids] = extras["velocities"]
    engine.state.velocity.from_numpy(velocity)
    if "angular_velocities" in extras and hasattr(engine.state, "angular_velocity"):
        spin = engine.state.angular_velocity.to_numpy()
        spin[ids] = extras["angular_velocities"]
        engine.state.angular_velocity.from_numpy(spin)
    fields = extras["history_fields"]
    if engine.history is not None and fields:
        known = {f.name for f in engine.history.fields}
        partner = engine.neighbours.partner.to_numpy()
        count = engine.neighbours.partner_count.to_numpy()
        cap = partner.shape[1]
        lookup = {}
        for m, (a, b) in enumerate(extras["pairs"]):
            lookup[(int(ids[a]), int(ids[b]))] = m
        walls = list(_bed_wall_range(asm))
        for name in fields:
            if name not in known:
                continue
            field = getattr(engine.history.value, name)
            value = field.to_numpy()
            pair_values = extras[f"pair_{name}"]
            for i in ids:
                for k in range(int(count[i])):
                    m = lookup.get((int(i), int(partner[i, k])))
                    value[i, k] = pair_values[m] if m is not None else 0.0
            wall_values = extras[f"wall_{name}"]
            if wall_values.shape[1] == len(walls):
                for c, w in enumerate(walls):
                    value[ids, cap + w] = wall_values[:, c]
            field.from_numpy(value)
    engine.evaluate_forces()
    report = dict(extras["preparation"] or {})
    report["method"] = "file"
    report["loaded_from"] = sim.scene.bed.path or sim.scene.bed.prepared
    return report
