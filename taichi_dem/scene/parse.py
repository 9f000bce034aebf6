"""Scene files: TOML parsed and validated into frozen dataclasses.

Imports no Taichi, so every scene error is testable without a runtime. Every mistake raises
`SceneError` with one line naming the key, quoting the value and giving the fix or the valid
choices. Units are SI throughout (m, s, kg, Pa, J/m^2).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SceneError, did_you_mean
from ..physics.effects import EFFECTS, slot_laws
from .materials import BUILTIN_MATERIALS, MATERIAL_KEYS, POISSON_RANGE

INTEGRATORS = ("explicit_euler", "symplectic_euler", "velocity_verlet")
PRECISIONS = ("f64", "f32")
EXECUTIONS = ("auto", "serial", "parallel")
BED_KINDS = ("cubic_lattice", "random", "file")
PREP_KEYS = ("prep_surface_energy", "settle_gravity_factor", "settle_load_time", "settle_release_time",
             "settle_relax_time", "settle_relax_damping", "settle_relax_tries", "settle_check_time", "compaction",
             "max_contactless_fraction", "min_coordination", "min_surface_coordination", "max_force_ratio",
             "porosity_tolerance", "prepared", "press")
LOAD_OVERTIME = 1.5              # random beds: load + loaded hold last at most this many settle_load_time
# settle_load_time's default: LOAD_TIME for a generated bed up to LOAD_HEIGHT tall (the case's 1,000
# spheres: 0.57-0.60 mm), in proportion to the height above that. The load ends once the top has
# come down by the compaction, falling at the drag's terminal speed (about 0.1 m/s), so the time it
# takes grows with the bed's height: the 1,000-sphere beds at 0.48 reached the target after
# 0.24-0.29 ms, and a 1.25 mm bed (10,000 spheres) still had 12 % of its spheres falling after 0.4 ms.
LOAD_TIME = 4e-4                 # s
LOAD_HEIGHT = 0.6e-3             # m
DISTRIBUTIONS = ("lognormal", "monodisperse")
# m: sphere sizes the simulator accepts. Outside, the mass (r^3 rho) or the critical times under- or
# overflow (1e-300 gives a zero mass, 1e300 an infinite one); 1 nm to 10 m covers powders to boulders.
DIAMETER_RANGE = (1e-9, 10.0)
COORDINATE_LIMIT = 1e6           # m: positions and wall points (beyond, the cell grid's arithmetic overflows)
# upper bounds no solid reaches (diamond: E = 1.2e12 Pa; osmium: 22,600 kg/m^3), so that k = 4/3 E* sqrt(R*)
# and the critical times stay finite
MATERIAL_MAXIMUM = {"youngs_modulus": 1e15, "density": 1e6}
# steps between host-side checks: the engine buffers check_every / track_every track samples
MAX_CHECK_EVERY = 1_000_000
MAX_TRACK_SAMPLES = 100_000
MAX_STEP_INTERVAL = 2**31 - 1   # intervals in steps are 32-bit integers in the kernels
# materials in use always need these: the mass and the time-step rule read them
MATERIAL_ALWAYS_NEEDED = ("density", "youngs_modulus", "poisson_ratio")


@dataclass(frozen=True)
class Material:
    name: str
    density: float | None = None
    youngs_modulus: float | None = None
    poisson_ratio: float | None = None
    yield_stress: float | None = None
    surface_energy: float | None = None
    friction: float | None = None
    rolling_friction: float | None = None


@dataclass(frozen=True)
class ParticleSpec:
    position: tuple
    velocity: tuple
    diameter: float
    material: str
    fixed: bool = False
    name: str | None = None
    angular_velocity: tuple = (0.0, 0.0, 0.0)   # rad/s, used when "rotation" is an effect


@dataclass(frozen=True)
class WallSpec:
    point: tuple
    normal: tuple        # unit vector pointing from the wall into the particles' side
    material: str


@dataclass(frozen=True)
class SimulationSpec:
    dt: float | str = "auto"           # s, or "auto"
    end_time: float = 1e-6             # s
    integrator: str = "velocity_verlet"
    precision: str = "f64"
    effects: tuple = ("hertz",)
    gravity: tuple = (0.0, 0.0, -9.81)  # m/s^2
    allow_unstable: bool = False
    allow_long: bool = False            # accept more than MAX_STEPS (1e10) steps
    skin: float | None = None           # m, Verlet-list skin; default half the smallest radius
    neighbour_capacity: int | None = None
    execution: str = "auto"
    stop_when_decided: bool = True


@dataclass(frozen=True)
class GuardSpec:
    max_overlap_ratio: float = 0.5        # overlap / R* that stops the run
    warn_overlap_ratio: float = 0.1       # overlap / R* above which the laws leave their range
    max_step_displacement: float = 0.1    # largest move in one step, fraction of the radius
    energy_rise: float = 0.05             # allowed rise of total energy where nothing adds energy
    check_every: int = 1000               # steps between host-side checks


@dataclass(frozen=True)
class PressSpec:
    """[bed.press]: a plate (no adhesion, no friction) pressing the loaded bed like the paper's tablet."""
    porosity: float | None = None       # displacement control: down to this global porosity under the plate
    pressure: float | None = None       # force control: down until the plate pressure reaches this (Pa)
    speed: float = 0.2                  # m/s, the plate's speed down
    hold: float = 1e-5                  # s at the lowest position
    release_speed: float | None = None  # m/s back up (default: speed)
    material: str | None = None         # the plate's elastic properties (default: the bed material's)


@dataclass(frozen=True)
class BedSpec:
    kind: str
    material: str
    nx: int = 10
    ny: int = 10
    nz: int = 10
    diameter: float | None = None
    porosity: float = 0.48
    n: int | None = None
    footprint: tuple | None = None
    mean: float = 55e-6
    std: float = 6e-6
    distribution: str = "lognormal"
    seed: int = 0
    periodic: bool = False
    path: str | None = None
    settle: bool | None = None          # None: settle when gravity or adhesion is on
    settle_quiet_speed: float = 1e-3    # m/s, the bed is at rest when no bed particle is faster
    # s, longest settling (lattice: 5e-5, warning), or for random beds the longest load + loaded hold
    # (1.5 settle_load_time), before the hold after the drop
    settle_max_time: float | None = None
    settle_damping: float | None = None # 1/s, drag while settling; default 0.1 / t_R (lattice), 1e5 (random, loaded)
    # loaded preparation of random beds under gravity (run/settle.py)
    prep_surface_energy: float | None = None  # J/m^2, Gamma of the bed material while loaded; None: its own
    settle_gravity_factor: float = 1000.0     # gravity raised this many times while loaded
    settle_load_time: float | None = None     # s, longest load (it stops near `porosity`, no press); None: load_time()
    settle_release_time: float = 1e-5         # s, gravity ramped back to 1 g
    settle_relax_time: float = 1.5e-4         # s, drag ramped to zero at 1 g
    settle_relax_damping: float | None = None # 1/s, drag at the start of relaxation; None: 0.1 / t_R
    settle_relax_tries: int = 3               # relaxations + checks before a bed not at rest fails
    settle_check_time: float = 1e-5           # s, undamped acceptance check (at least 5e-6)
    compaction: float | None = None           # generated bed this much looser than `porosity`; None: COMPACTION
    max_contactless_fraction: float = 0.01    # acceptance: contactless spheres at most this fraction
    min_coordination: float = 3.0             # acceptance: mean Z
    min_surface_coordination: float = 2.0     # acceptance: mean Z of surface spheres
    max_force_ratio: float = 0.1              # acceptance: max |mean F_net| / (m g) over the undamped check
    porosity_tolerance: float = 0.01          # acceptance: settled bulk porosity within this of `porosity`
    prepared: str | None = None               # a prepared bed file of this very bed (sweeps): loaded, not made
    press: PressSpec | None = None            # [bed.press]

    def load_time(self, height):
        """The settle_load_time in force for a generated bed `height` m tall: given, else LOAD_TIME,
        in proportion to the height above LOAD_HEIGHT."""
        if self.settle_load_time is not None:
            return self.settle_load_time
        return LOAD_TIME * max(1.0, height / LOAD_HEIGHT)

    def max_settle_time(self, loaded, height):
        """The settle_max_time in force: given, else 1.5 load_time(height) loaded (random beds), 5e-5 s otherwise."""
        if self.settle_max_time is not None:
            return self.settle_max_time
        return LOAD_OVERTIME * self.load_time(height) if loaded else 5e-5
    floor: bool = True                  # a wall at z = 0 under the bed
    side_walls: bool | None = None      # None: the bed's container walls for random beds


@dataclass(frozen=True)
class ImpactSpec:
    speed: float
    diameter: float
    material: str
    offset: tuple = (0.0, 0.0)
    height: float = 1e-6
    angle: float = 0.0


@dataclass(frozen=True)
class OutputSpec:
    dir: str | None = None
    track_every: int = 10
    frames_every: int = 0
    checkpoint_every: int = 0
    thermo_every: int | None = None     # rows of energy.csv; None: every guards.check_every steps, 0: none


@dataclass(frozen=True)
class Scene:
    simulation: SimulationSpec
    guards: GuardSpec
    materials: dict
    particles: tuple
    walls: tuple
    bed: BedSpec | None
    impact: ImpactSpec | None
    output: OutputSpec
    source: str = "<scene>"
    stem: str = "scene"
    base_dir: str = "."
    raw: dict = field(default_factory=dict, compare=False, repr=False)


# ----------------------------------------------------------------------------- helpers

def _fmt(value) -> str:
    return repr(value) if isinstance(value, str) else str(value)


class _Table:
    """A TOML table being read: typed getters that name the full key in every error."""

    def __init__(self, data, prefix: str):
        if not isinstance(data, dict):
            raise SceneError(f"{prefix} = {_fmt(data)} must be a table")
        self.data = data
        self.prefix = prefix

    def key(self, name):
        return f"{self.prefix}.{name}" if self.prefix else name

    def check_keys(self, allowed):
        for name in self.data:
            if name not in allowed:
                raise SceneError(f"unknown key '{self.key(name)}'{did_you_mean(name, allowed)}; "
                                 f"valid: {', '.join(allowed)}")

    def has(self, name):
        return name in self.data

    def number(self, name, default=None, *, positive=False, nonnegative=False, required=False):
        if name not in self.data:
            if required:
                raise SceneError(f"missing key '{self.key(name)}' (a number)")
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SceneError(f"{self.key(name)} = {_fmt(value)} must be a finite number")
        fix = "" if default is None else f", or leave the key out for the default {_fmt(default)}"
        if positive and value <= 0:
            raise SceneError(f"{self.key(name)} = {_fmt(value)} must be positive: give a value above 0 (SI units){fix}")
        if nonnegative and value < 0:
            raise SceneError(f"{self.key(name)} = {_fmt(value)} must not be negative: give 0 or more (SI units){fix}")
        return float(value)

    def integer(self, name, default=None, *, minimum=None, maximum=None, required=False):
        if name not in self.data:
            if required:
                raise SceneError(f"missing key '{self.key(name)}' (an integer)")
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(f"{self.key(name)} = {_fmt(value)} must be an integer")
        if minimum is not None and value < minimum:
            raise SceneError(f"{self.key(name)} = {value} must be at least {minimum}")
        if maximum is not None and value > maximum:
            raise SceneError(f"{self.key(name)} = {value} must be at most {maximum:,}")
        return value

    def boolean(self, name, default=None):
        if name not in self.data:
            return default
        value = self.data[name]
        if not isinstance(value, bool):
            raise SceneError(f"{self.key(name)} = {_fmt(value)} must be true or false")
        return value

    def string(self, name, default=None, *, choices=None, required=False):
        if name not in self.data:
            if required:
                raise SceneError(f"missing key '{self.key(name)}' (a string)")
            return default
        value = self.data[name]
        if not isinstance(value, str):
            raise SceneError(f"{self.key(name)} = {_fmt(value)} must be a string")
        if choices is not None and value not in choices:
            raise SceneError(f"{self.key(name)} = {_fmt(value)} is not valid{did_you_mean(value, choices)}; "
                             f"valid: {', '.join(choices)}")
        return value

    def vector(self, name, length, default=None, *, required=False):
        if name not in self.data:
            if required:
                raise SceneError(f"missing key '{self.key(name)}' (a list of {length} numbers)")
            return default
        value = self.data[name]
        ok = isinstance(value, list) and len(value) == length and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
        if not ok:
            raise SceneError(f"{self.key(name)} = {_fmt(value)} must be a list of {length} finite numbers")
        return tuple(float(v) for v in value)

    def point(self, name, default=None, *, required=False):
        """A position in m, each coordinate within +-COORDINATE_LIMIT."""
        value = self.vector(name, 3, default, required=required)
        if value is not None and max(abs(c) for c in value) > COORDINATE_LIMIT:
            raise SceneError(f"{self.key(name)} = {list(value)} is farther than {COORDINATE_LIMIT:g} m from the origin; "
                             f"place the scene near the origin")
        return value

    def diameter(self, name, default=None, *, required=False):
        """A sphere size in m, within DIAMETER_RANGE."""
        value = self.number(name, default, positive=True, required=required)
        low, high = DIAMETER_RANGE
        if value is not None and not low <= value <= high:
            raise SceneError(f"{self.key(name)} = {_fmt(self.data[name])} m is outside the sizes the simulator "
                             f"accepts ({low:g} to {high:g} m); give a diameter in that range")
        return value


# ----------------------------------------------------------------------------- sections

def _simulation(raw) -> SimulationSpec:
    t = _Table(raw.get("simulation", {}), "simulation")
    t.check_keys(("dt", "end_time", "integrator", "precision", "effects", "gravity", "allow_unstable",
                  "allow_long", "skin", "neighbour_capacity", "execution", "stop_when_decided"))
    dt = t.data.get("dt", "auto")
    if dt != "auto":
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
            raise SceneError(f"simulation.dt = {_fmt(dt)} must be a time step above 0 s, or \"auto\" (a safe "
                             f"fraction of the stability bound)")
        dt = float(dt)
    effects = t.data.get("effects", ["hertz"])
    if not isinstance(effects, list) or not all(isinstance(e, str) for e in effects):
        raise SceneError(f"simulation.effects = {_fmt(effects)} must be a list of effect names; "
                         f"valid: {', '.join(EFFECTS)}")
    for name in effects:
        if name not in EFFECTS:
            raise SceneError(f"unknown effect {name!r} in simulation.effects{did_you_mean(name, EFFECTS)}; "
                             f"valid: {', '.join(EFFECTS)}")
    if len(set(effects)) != len(effects):
        raise SceneError(f"simulation.effects = {_fmt(effects)} lists an effect twice; list each once")
    for name in effects:
        for needed in EFFECTS[name].requires:
            if needed not in effects:
                raise SceneError(f"effect {name!r} in simulation.effects needs {needed!r}; "
                                 f"add {needed!r} to simulation.effects")
    try:
        slot_laws(effects)
    except ValueError as exc:
        raise SceneError(f"simulation.effects = {_fmt(effects)}: {exc}") from None
    return SimulationSpec(
        dt=dt,
        end_time=t.number("end_time", 1e-6, positive=True),
        integrator=t.string("integrator", "velocity_verlet", choices=INTEGRATORS),
        precision=t.string("precision", "f64", choices=PRECISIONS),
        effects=tuple(effects),
        gravity=t.vector("gravity", 3, (0.0, 0.0, -9.81)),
        allow_unstable=t.boolean("allow_unstable", False),
        allow_long=t.boolean("allow_long", False),
        skin=t.number("skin", None, positive=True),
        neighbour_capacity=t.integer("neighbour_capacity", None, minimum=1),
        execution=t.string("execution", "auto", choices=EXECUTIONS),
        stop_when_decided=t.boolean("stop_when_decided", True),
    )


def _guards(raw) -> GuardSpec:
    t = _Table(raw.get("guards", {}), "guards")
    t.check_keys(("max_overlap_ratio", "warn_overlap_ratio", "max_step_displacement", "energy_rise",
                  "check_every"))
    d = GuardSpec()
    return GuardSpec(
        max_overlap_ratio=t.number("max_overlap_ratio", d.max_overlap_ratio, positive=True),
        warn_overlap_ratio=t.number("warn_overlap_ratio", d.warn_overlap_ratio, positive=True),
        max_step_displacement=t.number("max_step_displacement", d.max_step_displacement, positive=True),
        energy_rise=t.number("energy_rise", d.energy_rise, positive=True),
        check_every=t.integer("check_every", d.check_every, minimum=1, maximum=MAX_CHECK_EVERY),
    )


def _materials(raw) -> dict:
    tables = raw.get("materials", {})
    if not isinstance(tables, dict):
        raise SceneError(f"materials = {_fmt(tables)} must be a table of [materials.NAME] tables")
    merged = {name: dict(values) for name, values in BUILTIN_MATERIALS.items()}
    for name, values in tables.items():
        t = _Table(values, f"materials.{name}")
        t.check_keys(MATERIAL_KEYS)
        entry = merged.setdefault(name, {})
        for key in MATERIAL_KEYS:
            if t.has(key):
                if key == "poisson_ratio":
                    entry[key] = t.number(key)
                    continue
                positive = key in ("density", "youngs_modulus", "yield_stress")
                entry[key] = t.number(key, positive=positive, nonnegative=not positive)
                if entry[key] > MATERIAL_MAXIMUM.get(key, math.inf):
                    raise SceneError(f"materials.{name}.{key} = {_fmt(t.data[key])} is above {MATERIAL_MAXIMUM[key]:g}, "
                                     f"more than any solid; give the value in SI units")
        low, high = POISSON_RANGE
        if t.has("poisson_ratio") and not low < entry["poisson_ratio"] < high:
            raise SceneError(f"materials.{name}.poisson_ratio = {entry['poisson_ratio']} must lie in the physical "
                             f"range ({low:g}, {high:g}) (exclusive)")
    return {name: Material(name=name, **values) for name, values in merged.items()}


def _particles(raw) -> tuple:
    items = raw.get("particles", [])
    if not isinstance(items, list):
        raise SceneError(f"particles = {_fmt(items)} must be an array of [[particles]] tables")
    specs, names = [], set()
    for k, item in enumerate(items):
        t = _Table(item, f"particles[{k}]")
        t.check_keys(("name", "position", "velocity", "angular_velocity", "diameter", "material", "fixed"))
        name = t.string("name", None)
        if name is not None:
            if name in names:
                raise SceneError(f"particles[{k}].name = {name!r} is used twice; names must be unique")
            names.add(name)
        specs.append(ParticleSpec(
            position=t.point("position", required=True),
            velocity=t.vector("velocity", 3, (0.0, 0.0, 0.0)),
            diameter=t.diameter("diameter", required=True),
            material=t.string("material", required=True),
            fixed=t.boolean("fixed", False),
            name=name,
            angular_velocity=t.vector("angular_velocity", 3, (0.0, 0.0, 0.0)),
        ))
    return tuple(specs)


def _walls(raw) -> tuple:
    items = raw.get("walls", [])
    if not isinstance(items, list):
        raise SceneError(f"walls = {_fmt(items)} must be an array of [[walls]] tables")
    walls = []
    for k, item in enumerate(items):
        t = _Table(item, f"walls[{k}]")
        t.check_keys(("point", "normal", "material"))
        normal = t.vector("normal", 3, required=True)
        length = math.sqrt(sum(c * c for c in normal))
        if length == 0.0:
            raise SceneError(f"walls[{k}].normal = {list(normal)} must not be zero")
        walls.append(WallSpec(point=t.point("point", required=True),
                              normal=tuple(c / length for c in normal),
                              material=t.string("material", required=True)))
    return tuple(walls)


def _bed(raw) -> BedSpec | None:
    if "bed" not in raw:
        return None
    t = _Table(raw["bed"], "bed")
    kind = t.string("kind", required=True, choices=BED_KINDS)
    common = ("kind", "material", "settle", "settle_quiet_speed", "settle_max_time", "settle_damping", "floor",
              "side_walls")
    per_kind = {
        "cubic_lattice": ("nx", "ny", "nz", "diameter"),
        "random": ("porosity", "n", "footprint", "mean", "std", "distribution", "seed", "periodic") + PREP_KEYS,
        "file": ("path",),
    }
    t.check_keys(common + per_kind[kind])
    spec = BedSpec(
        kind=kind,
        material=t.string("material", required=True),
        nx=t.integer("nx", 10, minimum=1),
        ny=t.integer("ny", 10, minimum=1),
        nz=t.integer("nz", 10, minimum=1),
        diameter=t.diameter("diameter", None, required=(kind == "cubic_lattice")),
        porosity=t.number("porosity", 0.48, positive=True),
        n=t.integer("n", None, minimum=1),
        footprint=t.vector("footprint", 2, None),
        mean=t.diameter("mean", 55e-6),
        std=t.number("std", 6e-6, nonnegative=True),
        distribution=t.string("distribution", "lognormal", choices=DISTRIBUTIONS),
        seed=t.integer("seed", 0, minimum=0),
        periodic=t.boolean("periodic", False),
        path=t.string("path", None, required=(kind == "file")),
        settle=t.boolean("settle", None),
        settle_quiet_speed=t.number("settle_quiet_speed", 1e-3, positive=True),
        settle_max_time=t.number("settle_max_time", None, positive=True),
        settle_damping=t.number("settle_damping", None, positive=True),
        floor=t.boolean("floor", True),
        side_walls=t.boolean("side_walls", None),
        prep_surface_energy=t.number("prep_surface_energy", None, nonnegative=True),
        settle_gravity_factor=t.number("settle_gravity_factor", 1000.0, positive=True),
        settle_load_time=t.number("settle_load_time", None, positive=True),
        settle_release_time=t.number("settle_release_time", 1e-5, positive=True),
        settle_relax_time=t.number("settle_relax_time", 1.5e-4, positive=True),
        settle_relax_damping=t.number("settle_relax_damping", None, nonnegative=True),
        settle_relax_tries=t.integer("settle_relax_tries", 3, minimum=1),
        settle_check_time=t.number("settle_check_time", 1e-5, positive=True),
        compaction=t.number("compaction", None),
        max_contactless_fraction=t.number("max_contactless_fraction", 0.01, nonnegative=True),
        min_coordination=t.number("min_coordination", 3.0, nonnegative=True),
        min_surface_coordination=t.number("min_surface_coordination", 2.0, nonnegative=True),
        max_force_ratio=t.number("max_force_ratio", 0.1, positive=True),
        porosity_tolerance=t.number("porosity_tolerance", 0.01, positive=True),
        prepared=t.string("prepared", None),
        press=_press(t.data.get("press")) if kind == "random" else None,
    )
    if spec.settle_check_time < 5e-6:
        raise SceneError(f"bed.settle_check_time = {spec.settle_check_time:g} must be at least 5e-6 s "
                         f"(the acceptance check is >= 5 us undamped); raise it")
    if spec.compaction is None:
        spec = dataclasses.replace(spec, compaction=default_compaction(spec.porosity))
    if not -0.2 < spec.compaction < 0.2:
        raise SceneError(f"bed.compaction = {spec.compaction:g} must lie in (-0.2, 0.2): how much looser than "
                         f"bed.porosity the bed is generated, by default 0.010-0.045 (0.026 at 0.48)")
    if spec.max_contactless_fraction > 1.0:
        raise SceneError(f"bed.max_contactless_fraction = {spec.max_contactless_fraction:g} is a fraction of the "
                         f"bed's spheres: give it in [0, 1]")
    if spec.settle_gravity_factor < 1.0:
        raise SceneError(f"bed.settle_gravity_factor = {spec.settle_gravity_factor:g} must be at least 1")
    if spec.porosity >= 1.0:
        raise SceneError(f"bed.porosity = {spec.porosity} must be below 1")
    if spec.footprint is not None and min(spec.footprint) <= 0.0:
        raise SceneError(f"bed.footprint = {list(spec.footprint)} must be two positive lengths in m")
    return spec


# How much looser than the target a bed is generated (bed.compaction's default): the loaded
# preparation stops once the bulk is down to the target, so a start looser than it can remove in
# bed.settle_load_time leaves the bed too loose, and a start hardly looser has too little to fall.
# Measured on the 1,000-sphere bed of cases/random_bed_impact.toml with these values: the load
# reached the target after 0.20 ms at 0.44 and 0.24-0.29 ms at 0.48 (seeds 1-5) and 0.50 (seed 1);
# a 0.40 bed hardly compacts (0.0005 in 0.4 ms), and at 0.52 more than 5 % of the spheres were
# still falling when the load time was up.
COMPACTION = ((0.40, 0.010), (0.44, 0.014), (0.48, 0.026), (0.52, 0.045))


def default_compaction(porosity):
    """bed.compaction by default: COMPACTION interpolated (held constant beyond its ends)."""
    xs, ys = zip(*COMPACTION)
    if porosity <= xs[0]:
        return ys[0]
    for (x0, y0), (x1, y1) in zip(COMPACTION, COMPACTION[1:]):
        if porosity <= x1:
            return y0 + (y1 - y0) * (porosity - x0) / (x1 - x0)
    return ys[-1]


def _press(data) -> PressSpec | None:
    if data is None:
        return None
    t = _Table(data, "bed.press")
    t.check_keys(("porosity", "pressure", "speed", "hold", "release_speed", "material"))
    spec = PressSpec(porosity=t.number("porosity", None, positive=True),
                     pressure=t.number("pressure", None, positive=True),
                     speed=t.number("speed", 0.2, positive=True),
                     hold=t.number("hold", 1e-5, nonnegative=True),
                     release_speed=t.number("release_speed", None, positive=True),
                     material=t.string("material", None))
    if (spec.porosity is None) == (spec.pressure is None):
        raise SceneError("bed.press needs exactly one of porosity (displacement control, the global porosity under "
                         "the plate) and pressure (Pa); give one")
    if spec.porosity is not None and spec.porosity >= 1.0:
        raise SceneError(f"bed.press.porosity = {spec.porosity} must be below 1")
    return spec


def loaded_preparation(scene) -> bool:
    """True when the scene's bed is prepared by loading (run/settle.py): a random bed that settles,
    under gravity."""
    bed = scene.bed
    if bed is None or bed.kind != "random" or bed.settle is False or bed.prepared is not None:
        return False
    return "gravity" in scene.simulation.effects


def _impact(raw) -> ImpactSpec | None:
    if "impact" not in raw:
        return None
    t = _Table(raw["impact"], "impact")
    t.check_keys(("speed", "diameter", "material", "offset", "height", "angle"))
    angle = t.number("angle", 0.0)
    if not -90.0 < angle < 90.0:
        raise SceneError(f"impact.angle = {angle} must lie in (-90, 90) degrees from the bed normal")
    return ImpactSpec(
        speed=t.number("speed", required=True, nonnegative=True),
        diameter=t.diameter("diameter", required=True),
        material=t.string("material", required=True),
        offset=t.vector("offset", 2, (0.0, 0.0)),
        height=t.number("height", 1e-6, nonnegative=True),
        angle=angle,
    )


def _output(raw) -> OutputSpec:
    t = _Table(raw.get("output", {}), "output")
    t.check_keys(("dir", "track_every", "frames_every", "checkpoint_every", "thermo_every"))
    return OutputSpec(
        dir=t.string("dir", None),
        track_every=t.integer("track_every", 10, minimum=1, maximum=MAX_STEP_INTERVAL),
        frames_every=t.integer("frames_every", 0, minimum=0, maximum=MAX_STEP_INTERVAL),
        checkpoint_every=t.integer("checkpoint_every", 0, minimum=0, maximum=MAX_STEP_INTERVAL),
        thermo_every=t.integer("thermo_every", None, minimum=0, maximum=MAX_STEP_INTERVAL),
    )


def _check_materials_used(scene: Scene):
    users = [(f"particles[{k}].material", p.material) for k, p in enumerate(scene.particles)]
    users += [(f"walls[{k}].material", w.material) for k, w in enumerate(scene.walls)]
    if scene.bed is not None:
        users.append(("bed.material", scene.bed.material))
    if scene.impact is not None:
        users.append(("impact.material", scene.impact.material))
    if scene.bed is not None and scene.bed.press is not None:
        if scene.bed.press.material is not None:
            users.append(("bed.press.material", scene.bed.press.material))
        if scene.bed.prepared is None and not loaded_preparation(scene):
            raise SceneError("bed.press presses the bed while it is loaded: it needs \"gravity\" in simulation.effects "
                             "and bed.settle not false; add gravity or remove [bed.press]")
    for key, name in users:
        if name not in scene.materials:
            raise SceneError(f"unknown material {name!r} in {key}{did_you_mean(name, scene.materials)}; "
                             f"valid: {', '.join(sorted(scene.materials))} (or define [materials.{name}])")
        material = scene.materials[name]
        for prop in MATERIAL_ALWAYS_NEEDED:
            if getattr(material, prop) is None:
                raise SceneError(f"materials.{name}.{prop} is missing (used by {key}); every material in use needs "
                                 f"{', '.join(MATERIAL_ALWAYS_NEEDED)} (the mass and the time step come from them); "
                                 f"add it to [materials.{name}]")
        for effect in scene.simulation.effects:
            for prop in EFFECTS[effect].material_keys:
                if getattr(material, prop) is None:
                    raise SceneError(f"materials.{name}.{prop} is missing but effect {effect!r} needs it "
                                     f"(used by {key}); add it to [materials.{name}]")


# ----------------------------------------------------------------------------- entry points

TOP_LEVEL = ("simulation", "guards", "materials", "particles", "walls", "bed", "impact", "output")


def parse_override(text: str):
    """'section.key=value' -> (['section', 'key'], value); the value is read as TOML, else a string."""
    if "=" not in text:
        raise SceneError(f"--set {text!r} must look like section.key=value")
    path, value_text = text.split("=", 1)
    keys = [k for k in path.strip().split(".")]
    if not path.strip() or any(not k for k in keys):
        raise SceneError(f"--set {text!r} has an empty key; use section.key=value")
    try:
        value = tomllib.loads(f"v = {value_text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):      # RecursionError: arrays nested too deeply for TOML
        value = value_text
    return keys, value


def apply_overrides(raw: dict, overrides) -> dict:
    """Return a copy of a raw scene dict with dotted overrides applied (numeric parts index arrays)."""
    raw = copy.deepcopy(raw)
    for text in overrides:
        keys, value = parse_override(text) if isinstance(text, str) else text
        node = raw
        for depth, key in enumerate(keys[:-1]):
            if isinstance(node, list):
                node = _list_item(node, key, keys[:depth + 1])
            elif isinstance(node, dict):
                node = node.setdefault(key, {})
            else:
                _not_a_table(keys, depth, node)
        last = keys[-1]
        if isinstance(node, list):
            index = _list_index(node, last, keys)
            node[index] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            _not_a_table(keys, len(keys) - 1, node)
    return raw


def _not_a_table(keys, depth, node):
    parent = ".".join(keys[:depth])
    raise SceneError(f"--set {'.'.join(keys)}: {parent} = {_fmt(node)} is not a table, so it has no key "
                     f"{keys[depth]!r}; set {parent}=VALUE itself")


def _list_index(node, key, keys):
    if not key.isdigit() or int(key) >= len(node):
        raise SceneError(f"--set {'.'.join(keys)}: {key!r} is not an index of an array of {len(node)}")
    return int(key)


def _list_item(node, key, keys):
    return node[_list_index(node, key, keys)]


def scene_from_dict(raw: dict, *, source="<scene>", stem="scene", base_dir=".") -> Scene:
    if not isinstance(raw, dict):
        raise SceneError("a scene must be a TOML table")
    for key in raw:
        if key not in TOP_LEVEL:
            raise SceneError(f"unknown section '{key}'{did_you_mean(key, TOP_LEVEL)}; valid: {', '.join(TOP_LEVEL)}")
    scene = Scene(
        simulation=_simulation(raw),
        guards=_guards(raw),
        materials=_materials(raw),
        particles=_particles(raw),
        walls=_walls(raw),
        bed=_bed(raw),
        impact=_impact(raw),
        output=_output(raw),
        source=source,
        stem=stem,
        base_dir=str(base_dir),
        raw=raw,
    )
    samples = scene.guards.check_every / scene.output.track_every
    if samples > MAX_TRACK_SAMPLES:
        raise SceneError(f"guards.check_every = {scene.guards.check_every} with output.track_every = "
                         f"{scene.output.track_every} buffers {samples:.0f} track samples between checks, above "
                         f"{MAX_TRACK_SAMPLES:,}; lower guards.check_every or raise output.track_every")
    if not scene.particles and scene.bed is None and scene.impact is None:
        raise SceneError("the scene has no particles; add [[particles]], a [bed] or an [impact]")
    if scene.impact is not None and scene.bed is None:
        raise SceneError("[impact] needs a [bed] to aim at; add a [bed] table or use [[particles]]")
    _check_materials_used(scene)
    return scene


def read_text_file(path, what) -> str:
    """A UTF-8 text file's contents; an unreadable or non-UTF-8 file is a SceneError naming it."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        hint = ""
        if isinstance(exc, FileNotFoundError) and not path.is_absolute():
            hint = f" (paths are relative to the folder the command runs in, here '{Path.cwd()}')"
        raise SceneError(f"cannot read {what} '{path}': {exc.strerror}{hint}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{what} '{path}' is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                         f"save it as UTF-8") from None


def load_scene(path, overrides=()) -> Scene:
    """Read and validate a scene file; `overrides` are 'section.key=value' strings."""
    path = Path(path)
    text = read_text_file(path, "scene file")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene file '{path}' is not valid TOML: {exc}") from None
    except RecursionError:
        raise SceneError(f"scene file '{path}' nests arrays or tables too deeply to be a scene") from None
    raw = apply_overrides(raw, overrides)
    return scene_from_dict(raw, source=str(path), stem=path.stem, base_dir=path.parent)
