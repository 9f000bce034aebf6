"""The Taichi side of a simulation: fields and kernels wired from a frozen configuration.

Two execution modes share every `ti.func`:
- serial (small scenes, < ~5,000 spheres): one kernel advances many steps with no thread-pool
  wake-up per loop, on one thread or on a team of them (engine/team.py: each member steps a
  slice of the particles, with barriers between the phases).
- parallel (large scenes): one launch per phase and step; under velocity Verlet the kicks of two
  steps share one pass where nothing looks at the state between them.
Each pair is evaluated once, by slices of the particles (`interactions`: serial mode's team
members, or a few slices per thread in parallel mode on the CPU); in parallel mode off the CPU
each side of a pair evaluates it.

Forces are gathered per particle, never scattered with float atomics, so results are
bit-reproducible for a given thread count. A bed with periodic sides (`period` set) wraps
positions at each neighbour build and takes the minimum image of pair separations
(engine/periodic.py); a walled scene compiles none of it. The engine knows no effect by name: the
registry (`physics.effects`) tells which laws fill the contact model's slots, which coefficients
the pair table holds and which fields the contact history keeps.
"""

from dataclasses import dataclass, replace

import numpy as np
import taichi as ti
from taichi.lang.matrix import MatrixField

from ..physics.effects import EFFECTS, history_fields
from .contact_model import ContactModel
from .contacts import ContactHistory
from . import affinity
from .guards import NO_TRIP, Guard
from .integrate import TRIP_CAPACITY, Integrator
from .interactions import Interactions
from .neighbours import NeighbourList
from . import pool
from .pair_table import PairTable
from .periodic import PeriodicBox
from .state import ENERGY_PARTS, ParticleState
from .team import BLOCK as TEAM_BLOCK, PAIR_RING, Team, pool_threads, team_size
from .tracks import TrackBuffer
from .walls import WallSet

ADVANCE, START, FORCES, FINISH = range(4)     # jobs of the serial-mode kernel (`Engine._serial_steps`)
CONTACT_TOLERANCE = {"f64": 1e-9, "f32": 1e-5}   # touching if overlap > -tol R* (lattices touch exactly)
N_PARTS = len(ENERGY_PARTS)                   # energy columns per particle (state.ENERGY_PARTS)


@dataclass(frozen=True)
class EngineConfig:
    n: int
    effects: frozenset
    integrator: str
    precision: str
    serial: bool
    capacity: int
    skin: float
    cell_size: float
    grid_origin: tuple
    grid_dims: tuple
    max_overlap_ratio: float
    max_step_displacement: float
    n_materials: int = 1
    n_tracked: int = 0
    track_every: int = 10
    track_buffer: int = 256        # samples held on the device between host reads
    period: tuple = ()             # (LX, LY) m of a periodic bed; () = walled
    period_origin: tuple = ()      # (x, y) m, the periodic box's lower corner
    slices: int = 0                # parallel mode: pair-once slices (engine/interactions.py); 0: both sides
    ring: int = PAIR_RING          # pair-once records kept per slice (a power of 2; engine/interactions.py)

    def has(self, effect):
        return effect in self.effects

    @property
    def periodic(self):
        return bool(self.period)


@ti.data_oriented
class Engine:
    def __init__(self, cfg: EngineConfig, walls, wall_material, pair_tables):
        real = ti.f64 if cfg.precision == "f64" else ti.f32
        self.cfg = cfg
        self.real = real
        self.n = cfg.n
        self._walls_spec = (walls, wall_material, pair_tables)
        has_body_gravity = any(EFFECTS[e].slot == "body" for e in cfg.effects)
        history = history_fields(cfg.effects)
        self.pairs = PairTable(pair_tables, cfg.n_materials, real)
        self.model = ContactModel(cfg.effects, self.pairs, CONTACT_TOLERANCE[cfg.precision])
        self.state = ParticleState(cfg.n, real, self.model.has_tangential, self.model.has_rotation)
        self.walls = WallSet(walls, wall_material, real)
        self.periodic = cfg.periodic
        self.box = PeriodicBox(cfg.n, cfg.period_origin, cfg.period) if cfg.periodic else None
        self.team = Team(cfg.n, team_size(cfg.n) if cfg.serial else 1)
        # cores the stepping threads are bound to, one each; () when not bound
        self.bound_cpus = affinity.bind_threads(self.team.size if cfg.serial else pool_threads(), TEAM_BLOCK)
        slices = self.team                        # pair-once slices: serial mode's team members
        if not cfg.serial:
            slices = Team(cfg.n, cfg.slices, barrier=False) if cfg.slices > 0 else None
        self.has_history = bool(history)
        self.history = ContactHistory(history, cfg.n, cfg.capacity, self.walls.n, real) if history else None
        self.neighbours = NeighbourList(cfg.n, cfg.capacity, cfg.skin, cfg.cell_size, cfg.grid_origin,
                                        cfg.grid_dims, real, with_mirror=slices is not None, box=self.box,
                                        walls=self.walls, contact_tolerance=CONTACT_TOLERANCE[cfg.precision],
                                        wall_history=self.history)
        self.guard = Guard(cfg.n)
        self.gravity = ti.Vector.field(3, real, ())   # m/s^2, a runtime value: changing it never recompiles
        self.integrator = Integrator(cfg.integrator, self.state, self.neighbours, self.guard,
                                     cfg.max_step_displacement, self.model.has_tangential, self.model.has_rotation)
        self.interactions = Interactions(self.state, self.neighbours, self.walls, self.model, self.history,
                                         self.guard, self.gravity, has_body_gravity, slices, cfg.ring,
                                         cfg.max_overlap_ratio, real, self.box)
        # pair-once evaluation writes only the owner's row of a pair's history while stepping
        # where the partner reads the owner's record (`ContactHistory.fill_from_owners`)
        self.fills_history = self.has_history and self.interactions.pair_once
        self.tracks = TrackBuffer(self.state, cfg.n_tracked, cfg.track_every, cfg.track_buffer, real,
                                  self.model.has_rotation, self.box)
        self.verlet = cfg.integrator == "velocity_verlet"
        self.dt = ti.field(real, ())
        self.damping = ti.field(real, ())         # 1/s, settling only
        self.step = ti.field(ti.i32, ())          # steps completed
        self.opened = ti.field(ti.i32, ())        # parallel mode: the next step's first half was taken
        self.join_steps = True                    # parallel Verlet: join two steps' kicks in one pass
                                                  # (False: benchmarks/bench_engine.py --joined measures it)
        self.grown_from = []                      # capacities this run outgrew
        self.owner = lambda: None                 # weak reference to the Simulation using it (engine.pool)
        self._leaves = None                       # every field, in groups, listed at the first reset

    # ------------------------------------------------------------------ reuse (engine.pool)
    def reset(self, walls, wall_material, pair_tables):
        """Back to the start of a new engine for a scene of the same layout: every field zeroed
        (as Taichi allocates them), the walls and coefficients of the new scene loaded."""
        if self._leaves is None:
            # in groups: Taichi warns of a static loop that unrolls more than 32 times
            leaves = tuple(_leaf_fields(self))
            self._leaves = tuple(leaves[k:k + 16] for k in range(0, len(leaves), 16))
        self._zero_fields()
        self.walls.load(walls, wall_material)
        self.pairs.load(pair_tables)
        self.guard.key[None] = NO_TRIP
        self.grown_from = []
        self._walls_spec = (walls, wall_material, pair_tables)

    @ti.kernel
    def _zero_fields(self):
        # exact +0 of the field's type (x * 0 would keep a NaN, and give -0.0 for a negative x)
        for group in ti.static(self._leaves):
            for f in ti.static(group):
                for I in ti.grouped(f):
                    if ti.static(not isinstance(f, MatrixField)):
                        f[I] = 0
                    elif ti.static(f.ndim == 1):
                        f[I] = ti.Vector.zero(f.dtype, f.n)
                    else:
                        f[I] = ti.Matrix.zero(f.dtype, f.n, f.m)

    # ------------------------------------------------------------------ neighbour rebuild
    @ti.func
    def _rebuild(self):
        if ti.static(self.fills_history):
            self.history.fill_from_owners(self.neighbours)
        if ti.static(self.has_history):
            self.history.save(self.neighbours)
        if ti.static(self.periodic):
            self.box.wrap(self.state.position)
        self.neighbours.build(self.state.position, self.state.radius)
        if self.neighbours.needed_capacity[None] > self.cfg.capacity:
            # Rows were cut short: stop before they are used; `grown` continues from here.
            self.guard.trip(self.step[None], 0, TRIP_CAPACITY)
        if ti.static(self.has_history):
            # not inside the `if` above: Taichi runs a loop nested in a runtime `if` on one thread
            self.history.carry_over(self.neighbours, ti.static(self.cfg.capacity))

    @ti.func
    def _fill_history(self):
        """The partners' rows of the history, before the host reads them; not on an engine whose
        rows were ever cut short, since the history was never carried to them (`grown` goes back
        to the rows before)."""
        if self.neighbours.needed_capacity[None] <= ti.static(self.cfg.capacity):
            self.history.fill_from_owners(self.neighbours)

    @ti.kernel
    def _fill_history_parallel(self):
        self.history.fill_from_owners(self.neighbours)   # the host asks `overflowed` first

    # ------------------------------------------------------------------ one step
    @ti.func
    def _eval_step(self):
        return self.step[None] + ti.static(1 if self.verlet else 0)

    @ti.func
    def _after_drift(self):
        """Rest of a step once positions have moved: rebuild if needed, forces, second kick."""
        if self.neighbours.needs_rebuild[None] != 0:
            self._rebuild()
        if not self.guard.tripped():
            self._forces_and_kick()

    @ti.func
    def _forces_and_kick(self):
        self.interactions.evaluate_forces(self.dt[None], self._eval_step())
        self.integrator.after_force(self.dt[None], self.damping[None], self.step[None] + 1, 0, self.n)
        self.step[None] += 1
        self.tracks.sample(self.step[None])

    @ti.func
    def _serial_steps(self, m, job, n_steps):
        """Every serial-mode job, run by team member m on its slice of particles: the force code
        is inlined into each kernel that calls it and costs about half a second of compilation
        per kernel, so it is compiled once.

        ADVANCE: n_steps steps; START: build the rows, then forces at the current step (Verlet
        needs a_0 before its first kick); FORCES: forces on the present rows; FINISH: complete a
        step stopped by a row overflow, on an engine with longer rows. Rebuilds, the step count
        and the track samples belong to the leader; the guard is read only between two barriers
        with nothing tripping it in between, or for trips up to the present step, so every member
        takes the same branch."""
        team = self.team
        first, end = team.span(m)
        dt = self.dt[None]
        damping = self.damping[None]
        step = self.step[None]               # steps completed; the leader writes it back
        stepping = job == ADVANCE or job == FINISH
        stop = job == ADVANCE and self.guard.tripped()
        team.sync(m)
        for _ in range(n_steps):
            if stop:
                break
            if job == ADVANCE:
                self.integrator.before_force(dt, damping, step + 1, first, end)
            team.sync(m)
            if job == START or (job != FORCES and self.neighbours.needs_rebuild[None] != 0):
                team.sync(m)                 # every member has read the mark the rebuild clears
                if team.leads(m):
                    self._rebuild()
                team.sync(m)
            proceed = not self.guard.tripped()
            team.sync(m)                     # every member has read the guard before any force trips it
            if not proceed:
                break
            eval_step = step
            if stepping:
                eval_step = step + ti.static(1 if self.verlet else 0)
            self.interactions.gather_forces(dt, eval_step, m)
            team.sync(m)                     # partners' contact counts are read until here
            if ti.static(self.verlet):
                # the second kick trips nothing, but a fast member may already be in the next
                # step's drift: only trips of this step (step + 1) and before count
                stop = job == ADVANCE and self.guard.tripped_before(step + 2)
            # two ifs, not if/else: with `else` this kernel never returned under Taichi 1.7.4
            if not stepping:
                self.integrator.publish_contacts(first, end)
            if stepping:
                self.integrator.after_force(dt, damping, step + 1, first, end)
                step += 1
                if self.tracks.due(step):
                    team.sync(m)
                    if team.leads(m):
                        self.tracks.sample(step)
                    team.sync(m)             # nothing moves before the sample is taken
                if team.leads(m):
                    self.step[None] = step
            if ti.static(not self.verlet):   # the Euler schemes drift, and may trip, in the kick
                team.sync(m)
                stop = job == ADVANCE and self.guard.tripped()
        if ti.static(self.fills_history):
            team.sync(m)                     # every member's rows are written
            if team.leads(m):
                self._fill_history()

    @ti.kernel
    def _serial(self, job: ti.i32, n_steps: ti.i32):
        ti.loop_config(serialize=True)
        for _ in range(1):
            self._serial_steps(0, job, n_steps)

    @ti.kernel
    def _serial_team(self, job: ti.i32, n_steps: ti.i32):
        ti.loop_config(block_dim=TEAM_BLOCK)
        for g in range(self.team.launch_size):
            m = self.team.member(g)
            if m >= 0:
                self._serial_steps(m, job, n_steps)

    def _run_serial(self, job, n_steps):
        if self.team.size > 1:
            self._serial_team(job, n_steps)
        else:
            self._serial(job, n_steps)

    @ti.kernel
    def _finish_parallel(self):
        ti.loop_config(serialize=True)
        for _ in range(1):
            self._after_drift()

    @ti.kernel
    def before_force_parallel(self):
        self.integrator.before_force(self.dt[None], self.damping[None], self.step[None] + 1, 0, self.n)

    @ti.kernel
    def rebuild(self):
        self._rebuild()

    @ti.kernel
    def force_and_after_parallel(self):
        self._forces_and_kick()

    @ti.kernel
    def _forces_and_kicks_parallel(self):
        """Velocity Verlet between two steps that no sample or host check looks at: this step's
        forces, then its second half-kick and the next step's half-kick and drift in one pass
        (one pass less over the particles' state). A trip in the forces stops before the next
        step, as `force_and_after_parallel` does."""
        self.interactions.evaluate_forces(self.dt[None], self._eval_step())
        self.opened[None] = ti.cast(not self.guard.tripped(), ti.i32)
        self.integrator.after_force_and_before_next(self.dt[None], self.damping[None], self.step[None] + 1,
                                                    self.opened[None], 0, self.n)
        self.step[None] += 1

    @ti.kernel
    def _forces_parallel(self):
        self.interactions.evaluate_forces(self.dt[None], self.step[None])
        self.integrator.publish_contacts(0, self.n)

    def move_wall(self, w, point):
        """Move wall w (a plane through `point`, m) between steps. The spheres' wall lists assume
        walls that do not move, so they are made again for the new place (from the positions at
        the last build, which every sphere is within skin/2 of)."""
        self.walls.point[w] = tuple(float(v) for v in point)
        self._list_walls()

    @ti.kernel
    def _list_walls(self):
        self.neighbours.list_walls(self.state.radius)

    def evaluate_forces(self):
        """Forces on the present rows at the current step (after a change of state from the host)."""
        if self.cfg.serial:
            self._run_serial(FORCES, 1)
        else:
            self._forces_parallel()
            self._return_to_host()

    def finish_step(self):
        """Complete a step stopped by a row overflow, on an engine with longer rows."""
        if self.cfg.serial:
            self._run_serial(FINISH, 1)
        else:
            self._finish_parallel()
            self._return_to_host()

    def _return_to_host(self):
        """Parallel mode (serial mode does it at the end of its kernel): what the host may read is whole."""
        if self.fills_history and not self.overflowed():
            self._fill_history_parallel()

    def take_track_samples(self):
        return self.tracks.take()

    def advance(self, n_steps):
        """Advance n_steps (fewer if a guard trips); at most `track_buffer * track_every` per call."""
        if self.cfg.serial:
            self._run_serial(ADVANCE, n_steps)
            return
        self._advance_parallel(n_steps)
        self._return_to_host()

    def _advance_parallel(self, n_steps):
        opened = False                      # this step's first half already taken (Verlet)
        done = int(self.step[None])
        for k in range(n_steps):
            if self.verlet and not opened:
                self.before_force_parallel()
            if self.neighbours.needs_rebuild[None]:
                self.rebuild()
                if self.guard.key[None] != NO_TRIP:
                    break
            done += 1
            opened = self.join_steps and self.verlet and k + 1 < n_steps and not self.tracks.due_on_host(done)
            if opened:
                self._forces_and_kicks_parallel()
                if not self.opened[None]:
                    break
            else:
                self.force_and_after_parallel()
                if self.guard.key[None] != NO_TRIP:
                    break

    def start(self):
        """First neighbour build and force evaluation (Verlet needs a_0 before its first kick)."""
        if self.cfg.serial:
            self._run_serial(START, 1)
            return
        self.rebuild()
        if self.guard.key[None] == NO_TRIP:     # rows cut short (an overflow) are never used
            self._forces_parallel()
        self._return_to_host()

    def warm_up(self, steps_left=2):
        """Compile the stepping kernels and the track samples' copy outside the timed loop;
        returns the steps this took (0 to 2).

        Taichi compiles on first call; a serial chunk of 0 steps compiles without stepping, the
        parallel kernels can only be compiled by taking real steps: two under velocity Verlet (the
        first compiles the pass that joins two steps), at most `steps_left`, at least one."""
        self.tracks.warm_up()
        if self.cfg.serial:
            self._run_serial(ADVANCE, 0)
            return 0
        steps = 2 if self.verlet and steps_left >= 2 else 1
        self.advance(steps)
        return steps

    # ------------------------------------------------------------------ longer rows
    def overflowed(self):
        """True when the last rebuild needed longer rows than this engine has."""
        return int(self.neighbours.needed_capacity[None]) > self.cfg.capacity

    def grown(self):
        """A new engine with rows long enough for the last build, holding this engine's state
        as it was just before that build; `finish_step` then completes the interrupted step.

        Kernels compile anew for the new fields (seconds; not for a free engine of that length in
        the pool), which an overflow, being rare, can afford; the partner order and so every result are as with long rows from the start."""
        needed = int(self.neighbours.needed_capacity[None])
        capacity = min(self.n - 1, int(needed * 1.25) + 1) if self.n > 1 else 1
        new = pool.acquire(replace(self.cfg, capacity=max(capacity, needed)), *self._walls_spec, owner=self.owner())
        arrays = self.snapshot()
        arrays["guard.key"] = np.array(NO_TRIP, dtype=np.int64)
        if self.history is not None:
            # The cut rows were never used: go back to the rows (and history) from before the build.
            partner = self.history.previous_partner.to_numpy()
            count = self.history.previous_count.to_numpy()
            arrays["neighbours.partner"] = partner
            arrays["neighbours.partner_count"] = count
            # rows list their higher ids first: those before the first lower one are owned
            listed = np.arange(partner.shape[1])[None, :] < count[:, None]
            arrays["neighbours.owned_count"] = np.sum(listed & (partner > np.arange(self.n)[:, None]),
                                                      axis=1).astype(np.int32)
            for f in self.history.fields:
                value = arrays[f"history.{f.name}"]
                value[:, :self.cfg.capacity] = getattr(self.history.previous, f.name).to_numpy()
        # walls where they are now, not where the scene put them (a press plate moves)
        new.walls.point.from_numpy(self.walls.point.to_numpy())
        new.walls.normal.from_numpy(self.walls.normal.to_numpy())
        new.restore(arrays)
        new.tracks.ids.from_numpy(self.tracks.ids.to_numpy())
        new.neighbours.needs_rebuild[None] = 1
        new.grown_from = self.grown_from + [self.cfg.capacity]
        return new

    # ------------------------------------------------------------------ checkpoints
    def _persistent_fields(self):
        """Every field whose value carries from one step to the next (scratch fields excluded)."""
        fields = {f"state.{name}": getattr(self.state, name) for name in self.state.snapshot_fields}
        for name in ("partner", "partner_count", "owned_count", "position_at_build", "needs_rebuild", "needed_capacity", "builds"):
            fields[f"neighbours.{name}"] = getattr(self.neighbours, name)
        if self.history is not None:
            fields.update(self.history.checkpoint_fields())
        if self.box is not None:
            fields["periodic.image"] = self.box.image
        fields.update({"step": self.step, "dt": self.dt, "damping": self.damping, "gravity": self.gravity,
                       "guard.key": self.guard.key})
        return fields

    def snapshot(self):
        return {name: f.to_numpy() for name, f in self._persistent_fields().items()}

    def restore(self, arrays):
        """Load a snapshot; row-shaped arrays from an engine with shorter rows are widened
        (pair columns first, then the wall columns of the history)."""
        for name, f in self._persistent_fields().items():
            value = np.ascontiguousarray(arrays[name])
            if f.shape == () and value.size == 1:
                value = value.reshape(())
            elif name in self._row_shaped() and value.shape[1] != f.shape[1]:
                value = self._widened(name, value, tuple(f.shape))
            f.from_numpy(value)
        self._rows_loaded()

    @ti.kernel
    def _rows_loaded(self):
        """What a build derives from the rows and positions it leaves (a snapshot keeps neither)."""
        if ti.static(self.neighbours.with_mirror):
            self.neighbours.index_pairs()
        self.neighbours.list_walls(self.state.radius)

    def _row_shaped(self):
        names = {"neighbours.partner"}
        if self.history is not None:
            names |= set(self.history.checkpoint_fields())
        return names

    def _widened(self, name, value, shape):
        wide = np.zeros(shape, dtype=value.dtype)
        walls = self.walls.n if name.startswith("history.") else 0
        old_capacity = value.shape[1] - walls
        wide[:, :old_capacity] = value[:, :old_capacity]
        wide[:, shape[1] - walls:] = value[:, old_capacity:]
        return wide

    @ti.kernel
    def begin_run(self):
        """t = 0 after settling: zero the step count and every per-run diagnostic."""
        for i in range(self.n):
            self.state.position_initial[i] = self.state.position[i]
            self.state.max_overlap[i] = 0.0
            self.state.max_overlap_ratio[i] = 0.0
            self.state.first_contact_step[i] = -1
            self.state.last_contact_end_step[i] = -1
            self.state.dissipated_plastic[i] = 0.0
            self.state.dissipated_friction[i] = 0.0
        if ti.static(self.periodic):
            self.box.reset_images()
        self.step[None] = 0

    # ------------------------------------------------------------------ diagnostics
    @ti.kernel
    def _host_view(self, out: ti.types.ndarray()):
        """Per-particle energy parts, then what the host reads of each particle, into `out` (float64,
        columns as `host_view` lists them): one launch, where a copy per field cost Taichi about
        0.1 ms each."""
        self.interactions.compute_energy()
        for i in range(self.n):
            x = self.state.position[i]
            v = self.state.velocity[i]
            e = self.state.energy[i]
            for d in ti.static(range(3)):
                out[i, d] = ti.cast(x[d], ti.f64)
                out[i, 3 + d] = ti.cast(v[d], ti.f64)
            out[i, 6] = ti.cast(self.state.n_contacts[i], ti.f64)
            for k in ti.static(range(N_PARTS)):
                out[i, 7 + k] = ti.cast(e[k], ti.f64)
            out[i, 7 + N_PARTS] = ti.cast(self.state.dissipated_plastic[i], ti.f64)
            out[i, 8 + N_PARTS] = ti.cast(self.state.dissipated_friction[i], ti.f64)

    def host_view(self):
        """(n, 9 + N_PARTS) float64: position (3), velocity (3), contact count, the energy
        parts of `state.ENERGY_PARTS`, dissipated_plastic, dissipated_friction, per particle, with
        the energy parts evaluated now."""
        out = np.empty((self.n, 9 + N_PARTS))
        self._host_view(out)
        return out

    def energy(self, view=None):
        """Energy parts (J), each summed on the host in particle order (reproducible), from
        `view` (a `host_view`) or from a new one.

        `dissipated_friction` is the work the tangential forces and the rolling and twisting couples
        took from the particles, less what a tangential spring still stores (that is in `elastic`)."""
        view = self.host_view() if view is None else view
        parts = energy_rows(view)
        sums = {name: float(np.sum(parts[:, k])) for k, name in enumerate(ENERGY_PARTS)}
        plastic = sums["active_dissipated"] + float(np.sum(np.ascontiguousarray(view[:, 7 + N_PARTS])))
        friction = float(np.sum(np.ascontiguousarray(view[:, 8 + N_PARTS])))
        return {"kinetic": sums["kinetic"], "rotational": sums["rotational"],
                "elastic": sums["elastic"] + sums["tangential_elastic"], "adhesion": sums["adhesion"],
                "gravity": sums["gravity"], "dissipated_plastic": plastic,
                "dissipated_friction": friction - sums["tangential_elastic"]}


def energy_rows(view):
    """The per-particle energy parts of a `host_view`, laid out as `state.energy` is (the sums of
    `Engine.energy` run over them in the same order as over that field's copy, bit for bit)."""
    return np.ascontiguousarray(view[:, 7:7 + N_PARTS])


def _leaf_fields(root):
    """Every scalar and matrix field held by `root` and the engine parts under it (struct fields
    by member), each once, in attribute order."""
    from taichi.lang.field import Field
    from taichi.lang.struct import StructField

    seen, leaves = set(), []

    def add(field):
        if isinstance(field, StructField):
            for key in field.keys:
                add(field.get_member_field(key))
        elif id(field) not in seen:
            seen.add(id(field))
            leaves.append(field)

    def walk(obj, visited):
        if id(obj) in visited:
            return
        visited.add(id(obj))
        for value in vars(obj).values():
            if isinstance(value, Field):
                add(value)
            elif type(value).__module__.startswith("taichi_dem.engine"):
                walk(value, visited)

    walk(root, set())
    return leaves
