"""The one contact loop: for each particle, its contacts in a fixed order (pairs in row order,
then walls), used by the force evaluation and the energy diagnostics alike.

Contact slot s of particle i is its s-th partner for s < partner_count[i], then the walls listed
for it at the last build (`NeighbourList.wall`: those it may touch before the next). Each particle
gathers its own force (no float atomics), so the sums are bit-reproducible on any thread count.

Two ways to evaluate pairs, chosen at compile time:
- pair-once (on the CPU): particles are taken in slices, each slice in id order by one task. A
  pair is evaluated when its lower id (the owner) comes; the owner writes a compact record and
  its own row of the history, and the partner, which comes later in the same slice, reads the
  record negated (its row of the history is filled later: `ContactHistory.fill_from_owners`).
  A pair whose owner lies in an earlier slice is evaluated by both of its particles, so no slice
  writes what another reads and the slices need no barrier. Records live
  in a ring per slice (`ring` records, a power of 2): pairs are numbered in owner order
  (`NeighbourList.owned_pair`) and pair p sits at p mod ring, so a record is overwritten in
  cache rather than sent to memory once read; a pair whose record would be overwritten before
  its partner reads it (more than `ring` records from it to the end of the partner's own pairs:
  ids far apart) is evaluated by both particles too.
- both sides (parallel mode off the CPU, where a few serial slices would waste the device): each
  particle evaluates every pair it is in.
The two sides of a pair compute the same numbers with the opposite sign, so both ways give the
same results, bit for bit, on any slicing (the state; in the history a zero may differ in sign
between the two ways, which no force can see).
"""

import taichi as ti

from ..physics.effects.gravity import Gravity
from ..physics.effects.rotation import SolidSphere
from .geometry import Geometry
from .integrate import TRIP_OVERLAP
from .team import BLOCK as SLICE_BLOCK


@ti.data_oriented
class Interactions:
    def __init__(self, state, neighbours, walls, model, history, guard, gravity, has_gravity, slices, ring,
                 max_overlap_ratio, real, box=None):
        self.state = state
        self.neighbours = neighbours
        self.walls = walls
        self.model = model
        self.history = history                  # ContactHistory, or None when no effect keeps history
        self.has_history = history is not None
        self.books_ended = model.books_ended_work   # else an ended contact's work is 0: nothing booked
        self.guard = guard
        self.gravity = gravity                  # 0-d vector field, m/s^2 (runtime value)
        self.has_gravity = has_gravity
        self.has_contacts = model.has_contacts
        self.slices = slices                    # engine.team.Team whose slices evaluate pairs once, or None
        self.sliced = slices is not None
        self.pair_once = self.sliced and model.has_contacts
        self.has_rotation = model.has_rotation
        self.has_couple = model.has_rolling or model.has_twisting
        self.geometry = Geometry(state, walls, real, model.has_rotation, box)
        self.box = box                          # engine.periodic.PeriodicBox, or None (walled)
        self.periodic = box is not None
        self.max_overlap_ratio = max_overlap_ratio
        self.n = state.n
        if self.pair_once:
            members = dict(force=ti.math.vec3, overlap=real, ratio=real, touching=ti.i32)
            if model.has_tangential:
                members["tangential"] = ti.math.vec3
            if model.has_rotation:
                members["spin"] = ti.math.vec3         # n x F_t: times each body's arm, its torque (N)
            if self.has_couple:
                members["couple"] = ti.math.vec3       # rolling + twisting torque on the owner (N m)
            if self.books_ended:
                members["ended"] = real
            # a ring per slice, no longer than all pairs (a power of 2: p mod ring is a mask)
            if ring < 1 or ring & (ring - 1):
                raise ValueError(f"ring = {ring} records: must be a power of 2")
            self.ring = min(ring, 1 << (neighbours.max_pairs - 1).bit_length())
            self.record = ti.types.struct(**members).field(shape=slices.size * self.ring)

    # ------------------------------------------------------------------ one contact
    @ti.func
    def _particle(self, i):
        """What every loop over i's contacts reads of i once, before the loop."""
        return self.geometry.body(i), self.state.material[i], self.state.n_contacts[i]

    @ti.func
    def _history(self, i, col):
        if ti.static(self.has_history):
            return self.history.value[i, col]
        else:
            return 0

    @ti.func
    def _slot(self, i, s, count_i, body_i, contacts_i):
        """Geometry of contact slot s of i, the other body's material, the history column,
        the friction shares, i's part of the contact's energy (1/2 for a pair) and the partner
        (-1 for a wall)."""
        geom = self.geometry.empty()
        mat_b = 0
        col = s
        shares = 1
        share = 0.5
        j = -1
        if s < count_i:
            j = self.neighbours.partner[i, s]
            geom = self.geometry.pair(i, j, body_i)
            mat_b = self.state.material[j]
            shares = ti.max(contacts_i, self.state.n_contacts[j], 1)
        else:
            w = self.neighbours.wall(i, s - count_i)
            geom = self.geometry.wall(w, body_i)
            mat_b = self.walls.material[w]
            col = self.neighbours.capacity + w
            shares = ti.max(contacts_i, 1)
            share = 1.0
        return geom, mat_b, col, shares, share, j

    @ti.func
    def _evaluate(self, geom, mat_a, mat_b, shares, h, dt):
        """(touching, force on the first body, tangential part, couple (rolling and twisting torque),
        history, work of an ended contact)."""
        force = ti.math.vec3(0.0, 0.0, 0.0)
        tangential = ti.math.vec3(0.0, 0.0, 0.0)
        couple = ti.math.vec3(0.0, 0.0, 0.0)
        ended = 0.0
        touching = self.model.touching(geom)
        if touching:
            force, tangential, couple, h = self.model.force(geom, mat_a, mat_b, shares, h, dt)
        elif ti.static(self.has_history):
            if ti.static(self.books_ended):
                ended = self.model.ended(geom, mat_a, mat_b, h)
            h = self.history.empty()
        return touching, force, tangential, couple, h, ended

    # ------------------------------------------------------------------ forces
    @ti.func
    def evaluate_forces(self, dt, eval_step):
        """Force on every particle (N), its tangential part, contact counts and peaks: in
        pair-once mode one task per slice (the launch loop of `engine.team`), else a parallel loop."""
        if ti.static(self.pair_once):
            ti.loop_config(block_dim=SLICE_BLOCK)
            for g in range(self.slices.launch_size):
                m = self.slices.member(g)
                if m >= 0:
                    self.gather_forces(dt, eval_step, m)
        else:
            self.gather_forces(dt, eval_step, -1)

    @ti.func
    def _shared(self, p, partner, end):
        """Whether the record of pair p, owned by a particle of this slice, is read by its partner
        (a higher id): the partner is in this slice and comes before the ring wraps round to p."""
        return partner < end and self.neighbours.owned_start[partner + 1] - p <= ti.static(self.ring)

    @ti.func
    def _write_record(self, base, p, geom, touching, ratio, f, f_t, couple, ended):
        """The owner's evaluation of pair p, for the partner to read."""
        p = base + (p & ti.static(self.ring - 1))
        self.record.force[p] = f
        self.record.overlap[p] = geom.overlap
        self.record.ratio[p] = ratio
        self.record.touching[p] = ti.cast(touching, ti.i32)
        if ti.static(self.model.has_tangential):
            self.record.tangential[p] = f_t
        if ti.static(self.has_rotation):
            self.record.spin[p] = geom.normal.cross(f_t)
        if ti.static(self.has_couple):
            self.record.couple[p] = couple
        if ti.static(self.books_ended):
            self.record.ended[p] = ended

    @ti.func
    def gather_forces(self, dt, eval_step, m):
        """Force on the particles of slice m (N; m = -1: all of them), its tangential part, contact
        counts and peaks; in pair-once mode in id order."""
        first, end = 0, self.n
        base = 0                                    # slice m's ring of records
        if ti.static(self.sliced):                  # (a team member's slice, with or without contacts)
            if m >= 0:
                first, end = self.slices.span(m)
                if ti.static(self.pair_once):
                    base = m * ti.static(self.ring)
        for i in range(first, end):
            body_i, mat_i, contacts_i = self._particle(i)
            force = ti.math.vec3(0.0, 0.0, 0.0)
            if ti.static(self.has_gravity):
                force += Gravity.force(self.state.mass[i], self.gravity[None])
            tangential = ti.math.vec3(0.0, 0.0, 0.0)
            torque = ti.math.vec3(0.0, 0.0, 0.0)
            contacts = 0
            peak = 0.0
            peak_ratio = 0.0
            ended = 0.0
            if ti.static(self.has_contacts):
                count_i = self.neighbours.partner_count[i]
                owned_i = self.neighbours.owned_count[i]
                for s in range(count_i + self.neighbours.wall_slots(i)):
                    touching = False
                    f = ti.math.vec3(0.0, 0.0, 0.0)
                    f_t = ti.math.vec3(0.0, 0.0, 0.0)
                    tau = ti.math.vec3(0.0, 0.0, 0.0)
                    overlap = 0.0
                    ratio = 0.0
                    e = 0.0
                    evaluate_here = True
                    if ti.static(self.pair_once):
                        # a lower partner of this slice came earlier; its record is still in the ring
                        p = 0
                        if owned_i <= s < count_i:                  # (a wall slot reads no row)
                            if self.neighbours.partner[i, s] >= first:
                                p = self.neighbours.mirrored_pair(i, s)
                                evaluate_here = not self._shared(p, i, end)   # the owner's own test
                        if not evaluate_here:
                            rec = self.record[base + (p & ti.static(self.ring - 1))]
                            touching = rec.touching != 0
                            f = -rec.force
                            if ti.static(self.model.has_tangential):
                                f_t = -rec.tangential
                            if ti.static(self.books_ended):
                                e = 0.5 * rec.ended
                            overlap = rec.overlap
                            ratio = rec.ratio
                            if ti.static(self.has_rotation):
                                tau = SolidSphere.pair_arm(body_i.radius, overlap) * rec.spin
                            if ti.static(self.has_couple):
                                tau -= rec.couple
                    if evaluate_here:
                        geom, mat_b, col, shares, share, j = self._slot(i, s, count_i, body_i, contacts_i)
                        touching, f, f_t, couple, h, e = self._evaluate(geom, mat_i, mat_b, shares,
                                                                     self._history(i, col), dt)
                        overlap = geom.overlap
                        if touching:
                            ratio = geom.overlap / geom.reduced_radius
                        if ti.static(self.pair_once):
                            if s < owned_i:
                                p = self.neighbours.owned_pair(i, s)
                                if self._shared(p, j, end):
                                    self._write_record(base, p, geom, touching, ratio, f, f_t, couple, e)
                        e *= share
                        if ti.static(self.has_rotation):
                            tau = geom.arm * geom.normal.cross(f_t) + couple
                        if ti.static(self.has_history):
                            self.history.value[i, col] = h
                    force += f
                    tangential += f_t
                    torque += tau
                    ended += e
                    if touching:
                        contacts += 1
                        peak = ti.max(peak, overlap)
                        peak_ratio = ti.max(peak_ratio, ratio)
            self.state.force[i] = force
            self._record_contacts(i, contacts, peak, peak_ratio, eval_step)
            if ti.static(self.books_ended):
                self.state.dissipated_plastic[i] += ended
            if ti.static(self.model.has_tangential):
                self.state.friction_force[i] = tangential
            if ti.static(self.has_rotation):
                self.state.torque[i] = torque

    @ti.func
    def _record_contacts(self, i, contacts, peak, peak_ratio, eval_step):
        # n_contacts keeps the previous evaluation's counts until every particle has been
        # evaluated (partners read them for the friction cap); the integrator's pass after the
        # forces then copies them (`Integrator.publish_contacts`).
        before = self.state.n_contacts[i]
        if contacts > 0 and before == 0 and self.state.first_contact_step[i] < 0:
            self.state.first_contact_step[i] = eval_step
        if contacts == 0 and before > 0:
            self.state.last_contact_end_step[i] = eval_step
        self.state.contacts_counted[i] = contacts
        self.state.max_overlap[i] = ti.max(self.state.max_overlap[i], peak)
        self.state.max_overlap_ratio[i] = ti.max(self.state.max_overlap_ratio[i], peak_ratio)
        if peak_ratio > self.max_overlap_ratio:
            self.guard.trip(eval_step, i, TRIP_OVERLAP)

    # ------------------------------------------------------------------ energy
    @ti.func
    def compute_energy(self):
        """Per-particle energy parts into state.energy, in the order of state.ENERGY_PARTS (a pair's
        contact energy is shared half and half)."""
        for i in range(self.n):
            body_i, mat_i, contacts_i = self._particle(i)
            x_i, v_i = body_i.position, body_i.velocity
            kinetic = 0.0
            rotational = 0.0
            if body_i.inverse_mass > 0.0:
                kinetic = 0.5 * self.state.mass[i] * v_i.dot(v_i)
                if ti.static(self.has_rotation):
                    w = body_i.angular_velocity
                    rotational = 0.5 * w.dot(w) / body_i.inverse_inertia
            gravity = 0.0
            if ti.static(self.has_gravity):
                x_path = x_i
                if ti.static(self.periodic):    # measured along the path, not across the wrap
                    x_path = self.box.unwrapped(i, x_i)
                gravity = Gravity.energy(self.state.mass[i], self.gravity[None], x_path, self.state.position_initial[i])
            elastic = 0.0
            spring = 0.0
            adhesion = 0.0
            dissipated = 0.0
            if ti.static(self.has_contacts):
                count_i = self.neighbours.partner_count[i]
                for s in range(count_i + self.neighbours.wall_slots(i)):
                    geom, mat_b, col, shares, share, j = self._slot(i, s, count_i, body_i, contacts_i)
                    if self.model.touching(geom):
                        e, e_t, a, d = self.model.energy(geom, mat_i, mat_b, self._history(i, col))
                        elastic += share * e
                        spring += share * e_t
                        adhesion += share * a
                        dissipated += share * d
            self.state.energy[i] = ti.Vector([kinetic, rotational, elastic, spring, adhesion, gravity, dissipated])
