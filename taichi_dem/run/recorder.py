"""What a run writes into its folder as it goes, each on its own cadence:

- `tracks.csv`: the tracked particles' samples (every output.track_every steps), appended at each
  checkpoint and at the end;
- `energy.csv`: the thermo series (every output.thermo_every steps, at t = 0 and at the last step),
  columns THERMO_COLUMNS, appended like tracks.csv;
- `ejected_tracks.csv`: every particle that left the bed (the ejection rule of run/outcome.py) and is
  not tracked by name, from its detection on, at every stop of the host loop (every
  guards.check_every steps, and at thermo rows), columns as tracks.csv, named by its scene name or
  `particle <index>`;
- `frames/` and `frames.pvd` (every output.frames_every steps), `checkpoint.npz` (every
  output.checkpoint_every steps), and at the end `final.npz` (the final state, in the checkpoint
  format, for `taichi-dem export`) and `summary.json`.

A checkpoint holds the state and the lengths of the series already on disk, not their rows, so its
size does not grow with the run's length; `state()` / `restore()` carry those lengths across a resume.

A write that fails while the run goes on (a full disk, a folder gone or read-only) stops the run:
stepping on could not be recorded. The last checkpoint stays as it was (checkpoints are written
atomically and a resume cuts the series back to its lengths), and the message says how to continue
from it. A write that fails at the end sends what was computed to a fallback folder (`finish`).
"""

import contextlib
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..engine.runtime import host_real
from ..errors import SceneError
from ..io.checkpoint import resume_hint
from ..io.output import TRACK_COLUMNS, SeriesFile, remove_stale_temporaries, track_columns, write_summary
from .ledger import dissipated, total

ENERGY_PART_COLUMNS = ("kinetic", "rotational", "elastic", "adhesion", "gravity", "dissipated_plastic",
                       "dissipated_friction")
THERMO_COLUMNS = ("step", "time", *ENERGY_PART_COLUMNS, "total", "dissipated", "drift", "contacts", "coordination",
                  "max_overlap_ratio", "kinetic_bed", "kinetic_incident")
FINAL_NAME = "final.npz"


# a step shorter than this many position spacings, or a contact overlap spanning fewer than this many, is warned of
MIN_STEP_SPACINGS = 10.0
MIN_OVERLAP_SPACINGS = 1000.0
HERTZ_OVERLAP_PER_CONTACT_TIME = 1.0 / 2.94    # Hertz: t_c = 2.94 delta_max / v


def resolution_warnings(sim):
    """Warnings when the precision cannot resolve the motion. A coordinate x is stored to a spacing
    of about eps |x| (1.2e-7 |x| in f32): each moving particle's step along each axis it moves on,
    |v_k| dt, and the contact overlap (about v_max t_c / 2.94, Hertz) must span many spacings of the
    coordinates involved, or the answer is silently wrong (f32 at dt = 1e-12 s never moves; a scene
    at x = 1 m in f32 computes its contact forces from rounded overlaps)."""
    precision = sim.scene.simulation.precision
    real = host_real(precision)
    st = sim.engine.state
    position = st.position.to_numpy().astype(real)
    velocity = st.velocity.to_numpy().astype(np.float64)
    if not len(position):
        return []
    speed = np.linalg.norm(velocity, axis=1)
    v_max = float(speed.max())
    if v_max <= 0.0:
        return []
    spacing = np.spacing(np.abs(position)).astype(np.float64)          # per particle and axis
    step = np.abs(velocity) * sim.dt
    moving = np.abs(velocity) >= 0.1 * speed[:, None]                   # the axes a particle really moves on
    moving &= speed[:, None] >= 0.5 * v_max                             # the fast particles
    out = []
    with np.errstate(all="ignore"):            # coordinates at 0 have subnormal spacings
        ratio = np.divide(step, spacing, out=np.full_like(step, np.inf), where=moving)
    i, k = np.unravel_index(int(np.argmin(ratio)), ratio.shape)
    if ratio[i, k] < MIN_STEP_SPACINGS:
        effect = "it does not move" if ratio[i, k] < 0.5 else f"each step is rounded by up to {0.5 / ratio[i, k]:.0%}"
        out.append(f"precision {precision}: particle {i} at {'xyz'[k]} = {float(position[i, k]):.3g} m moves "
                   f"{step[i, k]:.3g} m a step along {'xyz'[k]} (speed {abs(velocity[i, k]):.3g} m/s x dt "
                   f"{sim.dt:.3g} s), {ratio[i, k]:.2g} of the {spacing[i, k]:.3g} m between stored positions: "
                   f"{effect}; use simulation.precision = \"f64\" or a larger dt")
    overlap = v_max * sim.t_contact * HERTZ_OVERLAP_PER_CONTACT_TIME
    coarse = float(spacing.max())
    if np.isfinite(overlap) and overlap < MIN_OVERLAP_SPACINGS * coarse:
        where = float(np.abs(position).max())
        out.append(f"precision {precision}: contact overlaps of about {overlap:.3g} m (v_max x contact time / 2.94) "
                   f"span only {overlap / coarse:.3g} of the {coarse:.3g} m between stored positions near "
                   f"{where:.3g} m: contact forces come from rounded overlaps and the energy balance drifts; use "
                   f"simulation.precision = \"f64\" or place the scene near the origin")
    return out


def ejected_rows(sim):
    """Track rows, now, of the particles counted as ejected that are not tracked by name."""
    counter = getattr(sim, "counter", None)
    if counter is None or not counter.ejected:
        return []
    tracked = {sim.assembly.names[name] for name in sim.tracked_names}
    chosen = sorted(i for i in counter.ejected if i not in tracked)
    if not chosen:
        return []
    st = sim.engine.state
    position, velocity = sim.path_positions(), st.velocity.to_numpy()
    n_contacts, max_overlap = st.n_contacts.to_numpy(), st.max_overlap.to_numpy()
    names = {i: name for name, i in sim.assembly.names.items()}
    time = sim.steps_done * sim.dt
    return [(time, names.get(i, f"particle {i}"), *map(float, position[i]), *map(float, velocity[i]),
             int(n_contacts[i]), float(max_overlap[i])) for i in chosen]


def thermo_interval(scene):
    """Steps between rows of energy.csv (0: none); by default every guards.check_every steps, where the
    run computes its energy anyway."""
    every = getattr(scene.output, "thermo_every", None)
    return scene.guards.check_every if every is None else every


def series_files(scene, out_dir):
    """The series a run of `scene` may write into out_dir, by the key a checkpoint records them under."""
    return {"tracks": SeriesFile(out_dir, "tracks.csv", track_columns("rotation" in scene.simulation.effects)),
            "energy": SeriesFile(out_dir, "energy.csv", THERMO_COLUMNS),
            "ejected": SeriesFile(out_dir, "ejected_tracks.csv", TRACK_COLUMNS)}


def check_series(scene, out_dir, lengths):
    """Refuse a resume whose series files do not hold what its checkpoint records (before anything is built)."""
    for key, series in series_files(scene, out_dir).items():
        if lengths.get(key) is not None:
            series.restored(lengths[key])


class Recorder:
    def __init__(self, sim, out_dir, restored=None):
        self.sim = sim
        self.out_dir = Path(out_dir) if out_dir is not None else None
        out = sim.scene.output
        self.thermo_every = thermo_interval(sim.scene)
        self.tracks = self.energy = self.frames = self.ejected = None
        self._walls = [(np.asarray(w.point, dtype=np.float64), np.asarray(w.normal, dtype=np.float64))
                       for w in sim.assembly.walls]
        if self.out_dir is None:
            return
        from ..io.frames import FrameWriter

        series = series_files(sim.scene, self.out_dir)
        self.tracks = series["tracks"]
        if sim.counter is not None:
            self.ejected = series["ejected"]
        if self.thermo_every:
            self.energy = series["energy"]
        if out.frames_every:
            self.frames = FrameWriter(self.out_dir)
        if restored is not None:
            self.restore(restored)
        remove_stale_temporaries(self.out_dir)          # a killed run's, never part of a result

    # ------------------------------------------------------------------ state across a resume
    def state(self):
        return {"tracks": self.tracks.state() if self.tracks else None,
                "energy": self.energy.state() if self.energy else None,
                "ejected": self.ejected.state() if self.ejected else None,
                "frames": self.frames.state() if self.frames else None}

    def restore(self, state):
        kept = [(series, series.restored(length)) for series, length in
                ((self.tracks, state.get("tracks")), (self.energy, state.get("energy")),
                 (self.ejected, state.get("ejected"))) if series is not None and length is not None]
        for series, data in kept:         # only once every series is known to be whole
            series.restore(data)
        if self.frames is not None:
            self.frames.restore(state.get("frames") or [])

    # ------------------------------------------------------------------ cadence
    def begin(self):
        """At the start of a run's stepping: frame and thermo row of t = 0 (not again on a resume)."""
        if self.out_dir is None or self.sim.steps_done != 0:
            return
        if self.frames is not None:
            with self._stop_on_write_failure(0):
                self.write_frame()
        if self.energy is not None:
            self.energy.pending.append(self.thermo_row())
        self._last_thermo = 0

    def after_steps(self, step):
        """Called at every stop of the host loop (step = steps done)."""
        if self.out_dir is None:
            return
        out = self.sim.scene.output
        if self.ejected is not None:
            self.ejected.pending.extend(ejected_rows(self.sim))
        if self.energy is not None and step % self.thermo_every == 0:
            self.energy.pending.append(self.thermo_row())
        with self._stop_on_write_failure(step):
            if out.frames_every and step % out.frames_every == 0:
                self.write_frame()
            if out.checkpoint_every and step % out.checkpoint_every == 0:
                self.write_checkpoint()

    @contextlib.contextmanager
    def _stop_on_write_failure(self, step):
        try:
            yield
        except OSError as exc:
            hint = resume_hint(self.out_dir)
            then = (f"{hint} once the folder can be written again" if hint is not None else
                    "it kept no checkpoint (with --checkpoint-every STEPS a run can be continued): make room "
                    "and run it again")
            raise SceneError(f"cannot write into '{self.out_dir}' at step {step:,} ({exc.strerror or exc}), so the "
                             f"run stopped; {then}") from None

    def _take_tracks(self):
        if self.tracks is not None:
            self.tracks.pending.extend(self.sim.track_rows)
            self.sim.track_rows = []

    def write_frame(self):
        from ..io.frames import contact_mesh, walls_mesh

        sim = self.sim
        asm = sim.assembly
        position = sim.box_positions()
        if not hasattr(self, "_estar"):
            from ..physics.timestep import effective_modulus

            m = asm.materials
            table = np.array([[effective_modulus(a.youngs_modulus, a.poisson_ratio, b.youngs_modulus, b.poisson_ratio)
                               for b in m] for a in m])
            index = np.asarray(asm.material_index)
            self._estar = lambda i, j: table[index[i], index[j]]
        from ..engine.engine import CONTACT_TOLERANCE

        tolerance = CONTACT_TOLERANCE[sim.scene.simulation.precision]
        contacts = contact_mesh(position, asm.radius, self._estar, tolerance, sim.period)
        walls = walls_mesh(asm.walls, position, asm.radius) if asm.walls else None
        self.frames.write(sim.steps_done * sim.dt, sim._frame_mesh(), sim.steps_done, contacts, walls)

    def write_checkpoint(self, path=None):
        """The state and the series' lengths (rows since the last checkpoint are appended first)."""
        self._take_tracks()
        for series in (self.tracks, self.energy, self.ejected):
            if series is not None:
                series.flush()
        self.sim.write_checkpoint(self.out_dir, path=path)

    # ------------------------------------------------------------------ thermo
    def thermo_row(self):
        sim = self.sim
        st = sim.engine.state
        now = sim.readout()
        parts = now.energy
        n_contacts = now.n_contacts
        position = now.position.astype(np.float64)
        velocity = now.velocity.astype(np.float64)
        radius = sim.assembly.radius
        from ..engine.engine import CONTACT_TOLERANCE

        reach = radius * (1.0 + CONTACT_TOLERANCE[sim.scene.simulation.precision])   # the engine's touching rule
        wall_contacts = 0
        for point, normal in self._walls:
            wall_contacts += int(np.count_nonzero((position - point) @ normal < reach))
        contacts = (int(n_contacts.sum()) - wall_contacts) // 2 + wall_contacts
        kinetic = 0.5 * sim.assembly.mass * np.einsum("ij,ij->i", velocity, velocity)
        bed = sim.assembly.bed_indices
        incident = sim.assembly.names.get("incident")
        step = sim.steps_done
        ledger = sim.ledger
        return (step, step * sim.dt, *(float(parts[k]) for k in ENERGY_PART_COLUMNS), total(parts),
                dissipated(parts) - dissipated(ledger.initial), ledger.drift(parts), contacts,
                float(n_contacts.mean()), float(np.max(st.max_overlap_ratio.to_numpy())),
                float(kinetic[bed].sum()) if len(bed) else 0.0,
                float(kinetic[incident]) if incident is not None else 0.0)

    # ------------------------------------------------------------------ the end
    def finish(self, summary):
        """Final frame, thermo row, series, final state and summary.json. When the folder cannot be
        written (full disk, removed, read-only), what was computed goes to a fresh folder under the
        system's temporary directory and the message says where."""
        if self.out_dir is None:
            return
        try:
            self._finish(self.out_dir, summary)
        except OSError as exc:
            why = f"cannot write the results into '{self.out_dir}' ({exc.strerror or exc})"
            try:
                fallback = Path(tempfile.mkdtemp(prefix="taichi-dem-"))
            except OSError as second:
                raise SceneError(f"{why}, nor make a folder for them under '{tempfile.gettempdir()}' "
                                 f"({second.strerror or second}): they are lost; make room and run it again") from None
            saved = self._rescue(fallback, summary)
            if not saved:
                shutil.rmtree(fallback, ignore_errors=True)
                raise SceneError(f"{why}, nor into '{fallback}' under the system's temporary directory: they are "
                                 f"lost; make room and run it again") from None
            raise SceneError(f"{why}; {', '.join(saved)} written to '{fallback}' instead") from None

    def _finish(self, out_dir, summary):
        sim = self.sim
        step = sim.steps_done
        out = sim.scene.output
        # what is computed first (the last thermo row and track samples), so that a write failing
        # below leaves every row to _rescue; then the writes
        if self.energy is not None and step % self.thermo_every:
            self.energy.pending.append(self.thermo_row())
        self._take_tracks()
        if self.frames is not None and (not self.frames.entries or step % out.frames_every):
            self.write_frame()          # the final state, between two frame steps
        if summary.get("status") == "tripped":
            self.write_checkpoint()     # the state the guard stopped, to look at (it is not resumed)
        self.tracks.finish()
        for series in (self.energy, self.ejected):
            if series is not None:
                series.finish()
        sim.write_checkpoint(out_dir, path=Path(out_dir) / FINAL_NAME, series={})
        write_summary(out_dir, summary)

    def _rescue(self, fallback, summary):
        from ..io.output import atomic_write_text, csv_text, summary_json

        self._take_tracks()
        saved = []
        for name, write in (("summary.json", lambda p: atomic_write_text(p, summary_json(summary))),
                            (FINAL_NAME, lambda p: self.sim.write_checkpoint(fallback, path=p, series={})),
                            ("tracks.csv", lambda p: self._rescue_series(self.tracks, p, csv_text)),
                            ("energy.csv", lambda p: self._rescue_series(self.energy, p, csv_text)),
                            ("ejected_tracks.csv", lambda p: self._rescue_series(self.ejected, p, csv_text))):
            try:
                if write(fallback / name) is not False:
                    saved.append(name)
            except OSError:
                pass
        return saved

    @staticmethod
    def _rescue_series(series, path, csv_text):
        from ..io.output import atomic_write_text

        if series is None:
            return False
        head = b""
        if series.length is not None and series.part.is_file():
            with open(series.part, "rb") as f:
                head = f.read(series.length)
        text = head.decode() if head else csv_text([], series.columns)
        atomic_write_text(path, text + csv_text(series.pending))
        return True


def final_state_path(run_dir):
    return Path(run_dir) / FINAL_NAME

