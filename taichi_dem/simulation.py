"""A simulation run from a scene: assembly, time step, engine, the stepping loop and its summary.

    scene = taichi_dem.load_scene("cases/binary.toml")
    sim = taichi_dem.Simulation(scene)
    summary = sim.run(out_dir="results/binary")

The host loop advances in chunks (serial mode: one kernel launch per chunk) and between chunks
collects tracked-particle samples, checks the guards and the energy, and reports progress.
"""

import math
import sys
import time

import numpy as np

from . import runtime
from .assembly import assemble
from .errors import GuardTrip
from .grid import capacity_bound, grid_geometry
from .integrate import TRIP_CAPACITY, TRIP_NAMES
from .pairs import mix
from .progress import Progress
from .timestep import choose_dt, critical_times

SERIAL_BELOW = 5000          # particles: below this, all loops serial and many steps per launch


def _energy_total(parts):
    return parts["kinetic"] + parts["elastic"] + parts["adhesion"] + parts["gravity"]


def _dissipated(parts):
    return parts["dissipated_plastic"] + parts["dissipated_friction"]


class Simulation:
    def __init__(self, scene, *, threads=None, progress=False, arch="cpu"):
        from .engine import Engine, EngineConfig

        self.wall_start = time.perf_counter()
        self.scene = scene
        self.threads = threads
        self.progress = progress
        self.warnings = []
        sim = scene.simulation
        asm = assemble(scene)
        self.assembly = asm
        self.t_rayleigh, self.t_contact = critical_times(asm.radius, asm.mass, asm.material_index, asm.materials,
                                                         asm.wall_material_index, asm.velocity)
        self.dt, self.dt_max = choose_dt(sim.dt, self.t_rayleigh, self.t_contact, sim.allow_unstable)
        self.n_steps = max(int(math.ceil(sim.end_time / self.dt * (1.0 - 1e-12))), 1)
        runtime.init(sim.precision, threads, arch)

        skin = sim.skin if sim.skin is not None else 0.5 * float(asm.radius.min())
        capacity = sim.neighbour_capacity or capacity_bound(asm.radius, skin)
        cell_size, origin, dims = grid_geometry(asm.position, asm.radius, skin)
        serial = sim.execution == "serial" or (sim.execution == "auto" and asm.n < SERIAL_BELOW)
        self.tracked_names = list(asm.names)
        track_every = scene.output.track_every
        cfg = EngineConfig(
            n=asm.n, effects=frozenset(sim.effects), integrator=sim.integrator, precision=sim.precision,
            serial=serial, capacity=capacity, skin=skin, cell_size=cell_size, grid_origin=origin, grid_dims=dims,
            gravity=tuple(sim.gravity), max_overlap_ratio=scene.guards.max_overlap_ratio,
            max_step_displacement=scene.guards.max_step_displacement, n_tracked=len(self.tracked_names),
            track_every=track_every)
        self.cfg = cfg
        engine = Engine(cfg, asm.walls, asm.wall_material_index, mix(asm.materials, sim.effects))
        engine.state.load(asm.position, asm.velocity, asm.radius, asm.mass, asm.fixed, asm.material_index)
        if self.tracked_names:
            engine.track_ids.from_numpy(np.array([asm.names[k] for k in self.tracked_names], dtype=np.int32))
        engine.dt[None] = self.dt
        engine.damping[None] = 0.0
        engine.start()
        self.engine = engine
        self.track_rows = []
        self.energy_initial = engine.energy()
        self._record_tracks_at_start()

    # ------------------------------------------------------------------ helpers
    @property
    def steps_done(self):
        return int(self.engine.step[None])

    def _record_tracks_at_start(self):
        if not self.tracked_names:
            return
        st = self.engine.state
        pos, vel = st.position.to_numpy(), st.velocity.to_numpy()
        nc, mo = st.n_contacts.to_numpy(), st.max_overlap.to_numpy()
        for name in self.tracked_names:
            i = self.assembly.names[name]
            self.track_rows.append((0.0, name, *map(float, pos[i]), *map(float, vel[i]), int(nc[i]), float(mo[i])))

    def _collect_tracks(self):
        samples = self.engine.take_track_samples()
        for sample in samples:
            for t, name in enumerate(self.tracked_names):
                row = sample[t]
                self.track_rows.append((float(row[0]) * self.dt, name, *map(float, row[1:7]), int(row[7]),
                                        float(row[8])))

    def energy_scale(self):
        e = self.energy_initial
        return e["kinetic"] + abs(e["elastic"]) + abs(e["adhesion"])

    def energy_drift(self, parts):
        """(E + dissipated - E_0) / (KE_0 + |elastic_0| + |adhesion_0|)."""
        scale = self.energy_scale()
        change = _energy_total(parts) + _dissipated(parts) - _energy_total(self.energy_initial) \
            - _dissipated(self.energy_initial)
        return change / scale if scale > 0.0 else 0.0

    def suggested_dt(self):
        return min(0.5 * self.dt, 0.05 * min(self.t_rayleigh, self.t_contact))

    def _check_guards(self):
        trip = self.engine.guard.decode()
        if trip is None:
            return
        step, particle, code = trip
        if code == TRIP_CAPACITY:
            needed = int(self.engine.neighbours.needed_capacity[None])
            message = (f"neighbour rows overflowed at step {step}: a particle needs {needed} slots, capacity is "
                       f"{self.cfg.capacity}; set simulation.neighbour_capacity = {int(needed * 1.25) + 1}")
            raise GuardTrip(message, step=step, particle=-1, quantity="neighbour_capacity",
                            suggested_dt=self.dt)
        quantity = TRIP_NAMES[code]
        detail = {
            "position": "position became NaN/Inf",
            "overlap_ratio": f"overlap exceeded guards.max_overlap_ratio = {self.scene.guards.max_overlap_ratio} R*",
            "step_displacement": f"moved more than guards.max_step_displacement = "
                                 f"{self.scene.guards.max_step_displacement} x its radius in one step",
        }[quantity]
        raise GuardTrip(f"guard tripped at step {step} (t = {step * self.dt:.4g} s): particle {particle} "
                        f"{detail}; reduce simulation.dt to {self.suggested_dt():.3g} s or below",
                        step=step, particle=particle, quantity=quantity, suggested_dt=self.suggested_dt())

    def _check_energy(self):
        parts = self.engine.energy()
        drift = self.energy_drift(parts)
        limit = self.scene.guards.energy_rise
        if drift > limit:
            raise GuardTrip(f"guard tripped at step {self.steps_done} (t = {self.steps_done * self.dt:.4g} s): "
                            f"total energy rose by {drift:.3g} of its initial scale, above guards.energy_rise = "
                            f"{limit}; reduce simulation.dt to {self.suggested_dt():.3g} s or use velocity_verlet",
                            step=self.steps_done, particle=-1, quantity="energy", suggested_dt=self.suggested_dt())
        return parts

    # ------------------------------------------------------------------ stepping
    def advance(self, n_steps, *, on_chunk=None, label="run"):
        """Advance n_steps, checking guards between chunks. `on_chunk()` may return True to stop."""
        engine = self.engine
        chunk = min(self.scene.guards.check_every, self.cfg.track_buffer * self.cfg.track_every)
        target = self.steps_done + n_steps
        bar = Progress(label, n_steps, self.dt, enabled=self.progress)
        first = self.steps_done
        while self.steps_done < target:
            engine.advance(min(chunk, target - self.steps_done))
            self._collect_tracks()
            self._check_guards()
            self._check_energy()
            bar.update(self.steps_done - first)
            if on_chunk is not None and on_chunk():
                break
        bar.close(self.steps_done - first)

    def run(self, out_dir=None):
        """Run to end_time; returns the summary (and writes it with tracks.csv into out_dir)."""
        from .output import write_summary, write_tracks

        warm_steps = self.engine.warm_up()
        self._collect_tracks()
        step_start = time.perf_counter()
        self.timed_from_step = warm_steps
        try:
            self.advance(self.n_steps - self.steps_done)
        except GuardTrip as trip:
            summary = self.summary(time.perf_counter() - step_start, status="tripped", trip=trip)
            if out_dir is not None:
                write_tracks(out_dir, self.track_rows)
                write_summary(out_dir, summary)
            raise
        step_time = time.perf_counter() - step_start
        summary = self.summary(step_time)
        if out_dir is not None:
            write_tracks(out_dir, self.track_rows)
            write_summary(out_dir, summary)
        return summary

    # ------------------------------------------------------------------ summary
    def tracked_summary(self):
        st = self.engine.state
        pos, vel = st.position.to_numpy(), st.velocity.to_numpy()
        nc, mo = st.n_contacts.to_numpy(), st.max_overlap.to_numpy()
        first, last = st.first_contact_step.to_numpy(), st.last_contact_end_step.to_numpy()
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
        return out

    def summary(self, step_time, status="ok", trip=None):
        sim = self.scene.simulation
        parts = self.engine.energy()
        steps = self.steps_done
        ratio = float(np.max(self.engine.state.max_overlap_ratio.to_numpy())) if self.assembly.n else 0.0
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
            "wall_time_s": time.perf_counter() - self.wall_start,
            "step_time_s": step_time,
            "particle_steps_per_s": self.assembly.n * (steps - getattr(self, "timed_from_step", 0)) / step_time
            if step_time > 0 else None,
            "integrator": sim.integrator,
            "precision": sim.precision,
            "effects": list(sim.effects),
            "execution": "serial" if self.cfg.serial else "parallel",
            "threads": self.threads,
            "max_overlap_ratio": ratio,
            "neighbours": {"skin": self.cfg.skin, "capacity": self.cfg.capacity,
                           "builds": int(self.engine.neighbours.builds[None])},
            "energy": {
                "initial": _energy_total(self.energy_initial),
                "final": _energy_total(parts),
                "dissipated": _dissipated(parts),
                "drift": self.energy_drift(parts),
                "scale": self.energy_scale(),
                "parts_initial": self.energy_initial,
                "parts_final": parts,
            },
            "tracked": self.tracked_summary(),
            "warnings": self.warnings,
        }
        if trip is not None:
            summary["trip"] = {"message": str(trip), "step": trip.step, "particle": trip.particle,
                               "quantity": trip.quantity, "suggested_dt": trip.suggested_dt}
        return summary


def run_scene(scene, out_dir=None, **kwargs):
    """Build and run a scene; returns its summary."""
    return Simulation(scene, **kwargs).run(out_dir)
