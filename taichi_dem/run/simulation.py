"""A simulation run from a scene: assembly, time step, settling, the stepping loop and its summary.

    scene = taichi_dem.load_scene("cases/paper_lattice_v0.6.toml")
    sim = taichi_dem.Simulation(scene)
    summary = sim.run(out_dir="results/paper_lattice_v0.6")

The host loop advances in chunks (serial mode: one kernel launch per chunk); between chunks it
collects tracked-particle samples, checks the guards and the energy, counts ejections, writes
frames and checkpoints, and reports progress. A bed is settled before t = 0 (see `settle`).

Taichi is imported only once the host has checked everything it can (the scene's particles, a
prepared bed, the time step, a checkpoint to resume), so bad input is refused before Taichi starts
and prints its banner: this module imports no engine module at its top.
"""

import math
import time
from pathlib import Path

import numpy as np

from ..io import checkpoint
from ..io.output import check_writable_dir
from ..engine import runtime
from ..scene.assembly import assemble, incident_start
from ..scene.parse import loaded_preparation
from ..scene.periodic import LateralPeriod
from . import settle as settling
from ..errors import GuardTrip, SceneError
from ..engine.grid_layout import grid_geometry, skin_and_capacity
from .ledger import EnergyLedger
from .outcome import EjectionCounter
from ..physics.mixing import mix
from .progress import Progress
from .readout import Readout
from ..physics.timestep import AUTO_FRACTION, choose_dt, critical_times

SERIAL_BELOW = 5000          # particles: below this, all loops serial and many steps per launch


class Simulation:
    def __init__(self, scene, *, threads=None, progress=False, arch="cpu", resume=None):
        """`resume`: (arrays, meta) from checkpoint.load, to continue a checkpointed run."""
        self.wall_start = time.perf_counter()
        self._readout = None                 # what the host read at the present step (`readout`)
        pressed, pressed_file = None, None
        if _pressed_with_others(scene):
            # The plate would pass through the incident (and explicit particles): press the bed in a
            # scene of its own, then load it here as a prepared bed.
            scene, pressed, pressed_file = _press_apart(scene, threads=threads, progress=progress, arch=arch)
        self.scene = scene
        self.threads = threads
        self.progress = progress
        self.warnings = []
        sim = scene.simulation
        asm = assemble(scene)
        self.assembly = asm
        self.period = LateralPeriod.of_bed(asm.bed_info)      # None: no periodic sides
        self.assembly_s = time.perf_counter() - self.wall_start     # includes building (packing) a bed
        # a prepared bed file is read and checked before Taichi starts, so a damaged one costs nothing
        prepared = self._prepared_extras() if resume is None else None
        self.t_rayleigh, self.t_contact = critical_times(asm.radius, asm.mass, asm.material_index, asm.materials,
                                                         asm.wall_material_index, asm.velocity)
        self.dt, self.dt_max = choose_dt(sim.dt, self.t_rayleigh, self.t_contact, sim.allow_unstable)
        self.n_steps = max(int(math.ceil(sim.end_time / self.dt * (1.0 - 1e-12))), 1)
        runtime.init(sim.precision, threads, arch)
        from ..engine import pool
        from ..engine import team
        from ..engine.engine import EngineConfig

        skin, capacity = skin_and_capacity(sim, asm.position, asm.radius, self.period,
                                           rows=resume[0]["neighbours.partner"].shape[1] if resume else None)
        cell_size, origin, dims = grid_geometry(asm.position, asm.radius, skin, period=self.period)
        serial = sim.execution == "serial" or (sim.execution == "auto" and asm.n < SERIAL_BELOW)
        self.tracked_names = list(asm.names)
        out = scene.output
        # chunk ends must land on every frame and checkpoint step
        self.chunk = math.gcd(scene.guards.check_every, out.frames_every, out.checkpoint_every)
        cfg = EngineConfig(
            n=asm.n, effects=frozenset(sim.effects), integrator=sim.integrator, precision=sim.precision,
            serial=serial, capacity=capacity, skin=skin, cell_size=cell_size, grid_origin=origin, grid_dims=dims,
            n_materials=len(asm.materials), max_overlap_ratio=scene.guards.max_overlap_ratio,
            max_step_displacement=scene.guards.max_step_displacement, n_tracked=len(self.tracked_names),
            track_every=out.track_every, track_buffer=max(256, -(-self.chunk // out.track_every)),
            period=self.period.period if self.period else (), period_origin=self.period.origin if self.period else (),
            slices=team.parallel_slices(asm.n) if arch == "cpu" else 0, ring=team.PAIR_RING)
        engine = pool.acquire(cfg, asm.walls, asm.wall_material_index, mix(asm.materials, sim.effects), owner=self)
        engine.state.load(asm.position, asm.velocity, asm.radius, asm.mass, asm.fixed, asm.material_index,
                          asm.angular_velocity)
        if self.tracked_names:
            engine.tracks.ids.from_numpy(np.array([asm.names[k] for k in self.tracked_names], dtype=np.int32))
        engine.dt[None] = self.dt
        engine.damping[None] = 0.0
        engine.gravity[None] = tuple(sim.gravity)
        self.engine = engine
        self._start_engine()
        self.track_rows = []
        self.frames = None
        self.settle_report = None
        self.counter = self._ejection_counter()
        if resume is not None:
            self._restore(*resume)
            self._resumed = True
        else:
            if prepared is not None:
                self.settle_report = settling.load_prepared(self, prepared)
            elif wants_settling(scene):
                self.settle()
            if pressed is not None:
                self.settle_report = pressed
            start = self.readout()
            self.energy_initial = start.energy
            if self.counter is not None:
                self.counter.set_resting(self._free_energy(start))
            self._record_tracks_at_start()
        if pressed_file is not None:
            Path(pressed_file).unlink(missing_ok=True)

    # ------------------------------------------------------------------ settling
    def _prepared_extras(self):
        """A `kind = "file"` bed saved by `taichi-dem prepare`: its velocities, history and report."""
        bed = self.scene.bed
        if bed is None:
            return None
        if bed.kind == "random" and bed.prepared is not None:
            extras = settling.read_prepared(Path(self.scene.base_dir) / bed.prepared, len(self.assembly.bed_indices))
            if extras is None or extras.get("key") != settling.bed_key(self.scene):
                raise SceneError(f"bed.prepared = {bed.prepared!r} was not prepared from this bed, its materials, "
                                 f"effects and preparation; prepare it again with taichi-dem prepare")
            return extras
        if bed.kind != "file":
            return None
        return settling.read_prepared(Path(self.scene.base_dir) / bed.path, len(self.assembly.bed_indices))

    def settle(self):
        """Bring the bed to rest before t = 0 (run/settle.py): random beds under gravity by the
        loaded preparation with its acceptance check (a failed bed raises settle.BedNotAccepted,
        exit 3), lattices by drag settling.

        The incident is held still meanwhile, then re-aimed at the settled bed. Settling runs at
        the automatic dt (whatever the scene's dt), and none of it counts in the run's steps,
        time or energy."""
        asm = self.assembly
        incident = asm.names.get("incident")
        if incident is not None:
            self.engine.state.inverse_mass[incident] = 0.0
            self.engine.state.velocity[incident] = (0.0, 0.0, 0.0)
        if loaded_preparation(self.scene):
            self.settle_report = settling.prepare_bed(self)
        else:
            self.settle_report = settling.settle_lattice(self)
        self._begin_after_preparation()

    def _begin_after_preparation(self):
        """t = 0 after a preparation: the scene's dt, no drag, 1 g, the incident re-aimed."""
        engine, asm = self.engine, self.assembly
        incident = asm.names.get("incident")
        bed_ids = asm.bed_indices
        positions = engine.state.position.to_numpy()[bed_ids]
        radii = asm.radius[bed_ids]
        asm.bed_top = float(np.max(positions[:, 2] + radii))
        engine.dt[None] = self.dt
        engine.damping[None] = 0.0
        engine.gravity[None] = tuple(self.scene.simulation.gravity)
        if incident is not None:
            centre = asm.bed_info["centre"]
            position, velocity = incident_start(self.scene.impact, centre, positions, radii,
                                                asm.bed_info["box_min"][2], self.period)
            engine.state.position[incident] = position
            engine.state.velocity[incident] = velocity
            engine.state.inverse_mass[incident] = 1.0 / asm.mass[incident]
        engine.begin_run()
        self._start_engine()
        self.counter = self._ejection_counter()

    # ------------------------------------------------------------------ outcome
    def _ejection_counter(self):
        incident = self.assembly.names.get("incident")
        if incident is None or self.assembly.bed_top is None:
            return None
        return EjectionCounter(self.assembly.bed_top, incident, self.scene.impact.speed,
                               self.scene.simulation.gravity if "gravity" in self.scene.simulation.effects
                               else (0.0, 0.0, 0.0), self.assembly.names, self.assembly.mass, self.period)

    def _update_outcome(self):
        if self.counter is None:
            return False
        now = self.readout()
        touched = int(self.engine.state.first_contact_step[self.counter.incident]) >= 0
        return self.counter.update(self.steps_done * self.dt, now.position, now.velocity, self.assembly.radius,
                                   self.assembly.mass, now.n_contacts, touched, self._free_energy(now))

    @staticmethod
    def _free_energy(readout):
        """J per particle: what could set a particle free -- its motion, the normal elastic energy of
        its contacts, their adhesion (negative). A tangential spring's energy is left out: in a bed
        at rest under load the springs stay stretched, and the Coulomb cap keeps them from pushing a
        particle loose."""
        from ..engine.state import ENERGY_PARTS

        parts = readout.energy_rows
        column = {name: k for k, name in enumerate(ENERGY_PARTS)}
        return sum(parts[:, column[name]] for name in ("kinetic", "rotational", "elastic", "adhesion"))

    def readout(self):
        """What the host reads of the engine at its present step, each part read once (run/readout.py)."""
        if self._readout is None or not self._readout.describes(self.engine):
            self._readout = Readout(self.engine)
        return self._readout

    # ------------------------------------------------------------------ helpers
    @property
    def cfg(self):
        """The engine's configuration (its rows may have grown since the start)."""
        return self.engine.cfg

    @property
    def steps_done(self):
        return int(self.engine.step[None])

    def path_positions(self):
        """Positions (m) along each sphere's path: with periodic sides continued across the boundary
        (x + image L), as tracks.csv and the summary give them."""
        position = self.engine.state.position.to_numpy()
        if self.period is None:
            return position
        return self.period.unwrapped(position, self.engine.box.image.to_numpy())

    def box_positions(self):
        """Positions (m) as frames show them: with periodic sides wrapped into the box."""
        position = self.engine.state.position.to_numpy()
        return position if self.period is None else self.period.wrap(position)[0]

    def _record_tracks_at_start(self):
        if not self.tracked_names:
            return
        st = self.engine.state
        pos, vel = self.path_positions(), st.velocity.to_numpy()
        nc, mo = st.n_contacts.to_numpy(), st.max_overlap.to_numpy()
        spin = st.angular_velocity.to_numpy() if hasattr(st, "angular_velocity") else None
        for name in self.tracked_names:
            i = self.assembly.names[name]
            self.track_rows.append((0.0, name, *map(float, pos[i]), *map(float, vel[i]), int(nc[i]), float(mo[i]),
                                    *(map(float, spin[i]) if spin is not None else ())))

    def _collect_tracks(self):
        # tolist() converts a whole chunk at once (a tiny scene's steps are cheaper than its rows)
        for sample in self.engine.take_track_samples().tolist():
            for name, row in zip(self.tracked_names, sample):
                self.track_rows.append((row[0] * self.dt, name, *row[1:7], int(row[7]), *row[8:]))

    @property
    def ledger(self):
        """The energy books against this run's start (run/ledger.py)."""
        return EnergyLedger(self.energy_initial)

    def suggested_dt(self):
        return min(0.5 * self.dt, AUTO_FRACTION * min(self.t_rayleigh, self.t_contact))

    def _start_engine(self):
        """First neighbour build and forces, on longer rows if the first build outgrows them."""
        self.engine.start()
        while self.engine.overflowed():
            self.engine = self.engine.grown()
            self.engine.start()

    def _advance_engine(self, n_steps, keep_tracks=False):
        """Advance the engine n_steps; when a rebuild outgrows the neighbour rows, go on with
        longer rows from where it stopped (never a lost contact, never a stop)."""
        target = self.steps_done + n_steps
        self._readout = None
        self.engine.advance(n_steps)
        while self.engine.overflowed():
            if keep_tracks:
                self._collect_tracks()
            self.engine = self.engine.grown()
            self.engine.finish_step()
            if self.steps_done < target:
                self.engine.advance(target - self.steps_done)

    def _check_guards(self):
        from ..engine.integrate import TRIP_NAMES

        trip = self.engine.guard.decode()
        if trip is None:
            return
        step, particle, code = trip
        quantity = TRIP_NAMES[code]
        guards = self.scene.guards
        detail = {
            "position": "position became NaN/Inf",
            "overlap_ratio": f"overlap exceeded guards.max_overlap_ratio = {guards.max_overlap_ratio} R*",
            "step_displacement": f"moved more than guards.max_step_displacement = {guards.max_step_displacement} "
                                 f"x its radius in one step",
        }[quantity]
        raise GuardTrip(f"guard tripped at step {step} (t = {step * self.dt:.4g} s): particle {particle} {detail}; "
                        f"reduce simulation.dt to {self.suggested_dt():.3g} s or below",
                        step=step, particle=particle, quantity=quantity, suggested_dt=self.suggested_dt())

    def _check_energy(self):
        self.ledger.check(self.readout().energy, self.scene.guards.energy_rise, self.steps_done,
                          self.steps_done * self.dt, self.suggested_dt())

    # ------------------------------------------------------------------ frames and checkpoints
    def _frame_mesh(self):
        from ..io.frames import frame_mesh

        st = self.engine.state
        ejected = np.zeros(self.assembly.n, dtype=np.int32)
        if self.counter is not None:
            ejected[list(self.counter.ejected)] = 1
        return frame_mesh(self.box_positions(), self.assembly.radius, st.velocity.to_numpy(),
                          st.force.to_numpy(), st.n_contacts.to_numpy(), ejected,
                          st.angular_velocity.to_numpy() if hasattr(st, "angular_velocity") else None)

    def write_frame(self):
        if self.frames is not None:
            self.frames.write(self.steps_done * self.dt, self._frame_mesh(), self.steps_done)

    def write_checkpoint(self, out_dir, path=None, series=None):
        """The state and host bookkeeping; `series`: the lengths of the files written so far (the
        recorder's state), not their rows, so a checkpoint's size does not grow with the run."""
        if series is None:
            series = self.recorder.state() if getattr(self, "recorder", None) is not None else {}
        meta = {"format": checkpoint.FORMAT, "scene_raw": self.scene.raw, "scene_source": self.scene.source,
                "scene_stem": self.scene.stem, "scene_base_dir": self.scene.base_dir, "threads": self.threads,
                "series": series, "energy_initial": self.energy_initial, "warnings": self.warnings,
                "settle": self.settle_report, "bed_top": self.assembly.bed_top,
                "outcome": self.counter.state() if self.counter is not None else None,
                "period": {"origin": list(self.period.origin), "period": list(self.period.period)}
                if self.period is not None else None}
        checkpoint.save(path or Path(out_dir) / checkpoint.CHECKPOINT_NAME, self.engine.snapshot(), meta)

    def _restore(self, arrays, meta):
        self.engine.restore(arrays)
        self.track_rows = []                   # the rows up to the checkpoint are in tracks.csv
        self._recorder_state = meta["series"]
        self.energy_initial = meta["energy_initial"]
        self.warnings = list(meta["warnings"])
        self.settle_report = meta["settle"]
        self.assembly.bed_top = meta["bed_top"]
        self.counter = self._ejection_counter()
        if self.counter is not None and meta["outcome"] is not None:
            self.counter.restore(meta["outcome"])

    # ------------------------------------------------------------------ stepping
    def advance(self, n_steps, out_dir=None):
        """Advance up to n_steps; stops early once the outcome is decided (stop_when_decided).

        The guards, the energy check and the outcome are looked at every chunk (and at the last
        step); the recorder's thermo rows may fall between, without changing where the checks are."""
        recorder = getattr(self, "recorder", None)
        thermo = recorder.thermo_every if recorder is not None and recorder.energy is not None else 0
        target = self.steps_done + n_steps
        first = self.steps_done
        bar = Progress("run", self.n_steps, self.dt, enabled=self.progress, first_step=first)
        stop = self.scene.simulation.stop_when_decided
        self.stopped_early = False
        while self.steps_done < target:
            step = self.steps_done
            ahead = self.chunk - step % self.chunk
            if thermo:
                ahead = min(ahead, thermo - step % thermo)
            self._advance_engine(min(ahead, target - step), keep_tracks=True)
            self._collect_tracks()
            step = self.steps_done
            decided = False
            if step % self.chunk == 0 or step >= target or self.engine.guard.decode() is not None:
                self._check_guards()
                self._check_energy()
                decided = self._update_outcome()
            if recorder is not None:
                recorder.after_steps(step)
            bar.update(step)
            if decided and stop:
                self.stopped_early = self.steps_done < self.n_steps
                break
        note = None
        if self.stopped_early:
            note = f"decided at t = {self.steps_done * self.dt:.4g} s (step {self.steps_done:,})"
        bar.close(self.steps_done, note)

    def run(self, out_dir=None):
        """Run to end_time (or until decided); returns the summary, also written into out_dir."""
        from .recorder import Recorder, resolution_warnings

        if self.steps_done == 0 and not getattr(self, "_resumed", False):
            self.warnings.extend(w for w in resolution_warnings(self) if w not in self.warnings)
        self.recorder = Recorder(self, out_dir, getattr(self, "_recorder_state", None))
        self.recorder.begin()
        # warm-up steps are not seen by the host loop: at most one where a check or a record
        # falls on step 2
        thermo = self.recorder.thermo_every if self.recorder.energy is not None else 0
        early_stop = self.chunk <= 2 or 0 < thermo <= 2
        self.engine.warm_up(min(self.n_steps - self.steps_done, 1 if early_stop else 2))
        self._collect_tracks()
        self.timed_from_step = self.steps_done
        step_start = time.perf_counter()
        self.setup_s = step_start - self.wall_start
        try:
            self.advance(self.n_steps - self.steps_done, out_dir)
        except GuardTrip as trip:
            summary = self.summary(time.perf_counter() - step_start, status="tripped", trip=trip)
            self.recorder.finish(summary)
            raise
        summary = self.summary(time.perf_counter() - step_start)
        self.recorder.finish(summary)
        return summary

    # ------------------------------------------------------------------ summary
    def tracked_summary(self):
        st = self.engine.state
        pos, vel = self.path_positions(), st.velocity.to_numpy()
        nc, mo = st.n_contacts.to_numpy(), st.max_overlap.to_numpy()
        first, last = st.first_contact_step.to_numpy(), st.last_contact_end_step.to_numpy()
        spin = st.angular_velocity.to_numpy() if hasattr(st, "angular_velocity") else None
        out = {}
        for name in self.tracked_names:
            i = self.assembly.names[name]
            ended = first[i] >= 0 and last[i] > first[i] and nc[i] == 0
            out[name] = {
                "index": int(i),
                "final_position": [float(v) for v in pos[i]],
                "final_velocity": [float(v) for v in vel[i]],
                "max_overlap": float(mo[i]),
                "contact_duration": float((last[i] - first[i]) * self.dt) if ended else None,
                "first_contact_time": float(first[i] * self.dt) if first[i] >= 0 else None,
                "n_contacts": int(nc[i]),
            }
            if spin is not None:
                out[name]["final_angular_velocity"] = [float(w) for w in spin[i]]
        return out

    def summary(self, step_time, status="ok", trip=None):
        from ..io.provenance import provenance, resolved_scene
        from .recorder import thermo_interval

        sim = self.scene.simulation
        now = time.perf_counter()
        setup = getattr(self, "setup_s", now - self.wall_start)
        bed = getattr(self, "assembly_s", 0.0) + ((self.settle_report or {}).get("wall_time_s") or 0.0)
        if getattr(self, "_resumed", False):
            bed = getattr(self, "assembly_s", 0.0)
        made = provenance(self.scene, requested_threads=self.threads, arch=(runtime._initialised or ("cpu",))[0])
        parts = self.engine.energy()
        steps = self.steps_done
        timed_steps = steps - getattr(self, "timed_from_step", 0)
        ratio = float(np.max(self.engine.state.max_overlap_ratio.to_numpy()))
        if ratio > self.scene.guards.warn_overlap_ratio:
            self.warnings.append(f"largest overlap reached {ratio:.3g} R*, above guards.warn_overlap_ratio = "
                                 f"{self.scene.guards.warn_overlap_ratio}: the contact laws are outside their range")
        summary = {
            "status": status,
            "scene": self.scene.source,
            "n_particles": int(self.assembly.n),
            "steps": steps,
            "dt": self.dt,
            "dt_stable_max": self.dt_max,
            "rayleigh_time": self.t_rayleigh,
            "contact_time": self.t_contact,
            "simulated_time": steps * self.dt,
            "wall_time_s": now - self.wall_start,
            "timings_s": {"setup": max(setup - bed, 0.0), "bed": bed, "stepping": step_time,
                          "total": now - self.wall_start},
            "step_time_s": step_time,
            "particle_steps_per_s": self.assembly.n * timed_steps / step_time if step_time > 0 else None,
            "integrator": sim.integrator,
            "precision": sim.precision,
            "effects": list(sim.effects),
            "execution": "serial" if self.engine.cfg.serial else "parallel",
            "threads": made["threads"],
            "team": self.engine.team.size,
            "bound_cpus": list(self.engine.bound_cpus),
            "stopped_early": bool(getattr(self, "stopped_early", False)),
            "max_overlap_ratio": ratio,
            "neighbours": {"skin": self.engine.cfg.skin, "capacity": self.engine.cfg.capacity,
                           "grown_from": list(self.engine.grown_from),
                           "builds": int(self.engine.neighbours.builds[None])},
            "energy": self.ledger.summary(parts),
            "tracked": self.tracked_summary(),
            "warnings": self.warnings,
            "output": {"thermo_every": thermo_interval(self.scene)},
            "provenance": made,
            "scene_resolved": resolved_scene(self.scene),
        }
        if self.settle_report is not None:
            summary["settle"] = self.settle_report
        if self.assembly.bed_info:
            summary["bed"] = {k: v for k, v in self.assembly.bed_info.items() if k != "params"}
        if self.counter is not None:
            summary["outcome"] = self.counter.summary()
        if trip is not None:
            summary["trip"] = {"message": str(trip), "step": trip.step, "particle": trip.particle,
                               "quantity": trip.quantity, "suggested_dt": trip.suggested_dt}
        return summary


def wants_settling(scene):
    """Whether the run settles its bed before t = 0: bed.settle, by default under gravity or adhesion."""
    bed = scene.bed
    if bed is None:
        return False
    if bed.settle is not None:
        return bed.settle
    return bool({"gravity", "adhesion"} & set(scene.simulation.effects))


def _pressed_with_others(scene):
    bed = scene.bed
    return (bed is not None and bed.press is not None and loaded_preparation(scene)
            and (scene.impact is not None or bool(scene.particles)))


def _press_apart(scene, **kwargs):
    """Prepare (and press) the bed of `scene` alone; returns the scene set to load it and the report."""
    import dataclasses
    import os
    import tempfile

    from ..scene.parse import scene_from_dict

    raw = {k: v for k, v in scene.raw.items() if k not in ("impact", "particles")}
    bare = scene_from_dict(raw, source=scene.source, stem=scene.stem, base_dir=scene.base_dir)
    prep = Simulation(bare, **kwargs)
    fd, path = tempfile.mkstemp(prefix=".pressed-bed.", suffix=".npz")
    os.close(fd)
    settling.save_prepared(path, prep)
    report = prep.settle_report
    scene = dataclasses.replace(scene, bed=dataclasses.replace(scene.bed, prepared=path))
    return scene, report, path


def resume_run(out_dir, *, threads=None, progress=False, arch="cpu"):
    """Continue a checkpointed run in out_dir to its end; returns the summary."""
    # format, keys, dtypes and shapes, and against what its scene will allocate: before anything runs
    arrays, meta, scene = checkpoint.load_for_resume(out_dir)
    finished = _finished_run(out_dir)
    if finished is not None:
        raise SceneError(finished)
    folder = Path(out_dir).parent if Path(out_dir).is_file() else Path(out_dir)
    check_writable_dir("--resume", folder)
    from .recorder import check_series

    check_series(scene, folder, meta["series"])
    if threads is not None and meta["threads"] is not None and threads != meta["threads"]:
        raise SceneError(f"--threads {threads} differs from the checkpoint's {meta['threads']}; "
                         f"resume with --threads {meta['threads']} for an identical result")
    sim = Simulation(scene, threads=threads if threads is not None else meta["threads"], progress=progress,
                     arch=arch, resume=(arrays, meta))
    return sim, sim.run(out_dir)


def _finished_run(out_dir):
    """The message for a run folder whose run has ended (its summary.json says so), else None."""
    import json

    path = Path(out_dir)
    if path.is_file():
        path = path.parent
    try:
        summary = json.loads((path / "summary.json").read_text())
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(summary, dict) or summary.get("status") not in ("ok", "tripped"):
        return None
    how = "finished" if summary["status"] == "ok" else "stopped by a guard"
    return (f"the run in '{path}' is {how} (step {summary.get('steps')}, t = {summary.get('simulated_time')} s); "
            f"there is nothing to resume: its results are in '{path}' (run the scene again with --overwrite "
            f"to repeat it)")


def run_scene(scene, out_dir=None, **kwargs):
    """Build and run a scene; returns its summary."""
    return Simulation(scene, **kwargs).run(out_dir)
