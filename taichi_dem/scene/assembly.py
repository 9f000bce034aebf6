"""From a validated scene to particle arrays (host side, NumPy; no Taichi).

Collects the explicit particles, the bed and the incident particle of an impact, the walls
(including the floor and container walls a bed brings), and refuses starting configurations
that no contact law can handle: overlaps above the guard bound between two particles, or of a
particle with a wall.

Before any array is built it also refuses what the machine cannot do:
- a scene whose estimated memory is above the memory available (MemAvailable of /proc/meminfo,
  or the TAICHI_DEM_MAX_MEMORY bytes that `--max-memory` sets). The estimate is an order of
  magnitude, measured on lattices of 1,000 to 125,000 spheres (2.3 KB each at 31 neighbour slots):
  BYTES_PER_PARTICLE plus BYTES_PER_SLOT per neighbour slot (the engine's state, cell grid,
  neighbour rows and contact history, and the host's arrays), plus the runtime;
- a run of more than MAX_STEPS steps (end_time / dt) unless simulation.allow_long = true, and
  never more than the engine's 32-bit step counter can count; the message says how long it would
  take at PARTICLE_STEPS_PER_S (the benchmark's throughput).
"""

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SceneError
from .parse import COORDINATE_LIMIT, DIAMETER_RANGE, LOAD_OVERTIME, Scene, WallSpec, loaded_preparation
from .periodic import LateralPeriod, near_pairs

PLATE_MATERIAL = "press plate"   # the [bed.press] plate: the bed's (or press.material's) elasticity, no adhesion or friction
PLATE_PARKED = 1.0               # m above the box: where the plate waits outside pressing

BYTES_PER_PARTICLE = 1000        # engine state ~240 B, grid and row bookkeeping, host arrays and lists
BYTES_PER_SLOT = 40              # a neighbour slot: partner (4 B), contact history and its copy (20 B), host
DEFAULT_SLOTS = 48               # slots when the sizes are not known yet (the rule gives 31 for equal spheres)
PACK_BYTES_PER_PARTICLE = 2000   # packing.random_bed (FIRE relaxation, pair lists), measured 1.75 KB
RUNTIME_BYTES = 300 * 2**20      # Python, NumPy, Taichi and its compiled kernels
MEMORY_ENV = "TAICHI_DEM_MAX_MEMORY"
MAX_STEPS = 1e10                 # more needs simulation.allow_long = true
ENGINE_MAX_STEPS = 2**31 - 1     # the engine counts steps in a 32-bit integer
PARTICLE_STEPS_PER_S = 5e6       # README benchmark (a): 1,001 spheres, all effects, one core


# ----------------------------------------------------------------------------- machine limits

def parse_memory_size(text, what="--max-memory"):
    """Bytes from '8G', '512MiB', '1.5e9' (K, M, G, T are powers of 1024; no suffix: bytes)."""
    import re

    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([kKmMgGtT]?)(?:i?[bB])?\s*", str(text))
    value = float(match.group(1)) * 1024 ** " KMGT".index(match.group(2).upper() or " ") if match else math.nan
    if not math.isfinite(value) or value <= 0:
        raise SceneError(f"{what} {str(text)!r} is not a memory size; give bytes or a number with K, M, G or T "
                         f"(e.g. {what} 8G)")
    return int(value)


def memory_limit():
    """(bytes, what it is) the run may use, or (None, None) when nothing says."""
    text = os.environ.get(MEMORY_ENV)
    if text:
        return parse_memory_size(text, MEMORY_ENV), f"limit of --max-memory ({MEMORY_ENV})"
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024, "memory available (MemAvailable)"
    except (OSError, ValueError, IndexError):
        pass
    return None, None


def format_bytes(value):
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if value >= size:
            return f"{value / size:.3g} {unit}"
    return f"{value:.0f} B"


def format_duration(seconds):
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("hours", 3600), ("minutes", 60)):
        if seconds >= size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def estimate_memory(n, slots=DEFAULT_SLOTS, per_particle=None):
    """Estimated bytes of a run (or bed) of n spheres; an order of magnitude."""
    per = per_particle if per_particle is not None else BYTES_PER_PARTICLE + BYTES_PER_SLOT * slots
    return RUNTIME_BYTES + n * per, per


def check_memory(n, what, slots=DEFAULT_SLOTS, per_particle=None):
    """Refuse n spheres whose estimated memory is above what the machine (or --max-memory) allows."""
    needed, per = estimate_memory(n, slots, per_particle)
    limit, source = memory_limit()
    if limit is not None and needed > limit:
        raise SceneError(f"{what}: {n:,.0f} spheres need an estimated {format_bytes(needed)} ({per:,.0f} bytes "
                         f"each, an order-of-magnitude estimate), above the {source} of {format_bytes(limit)}; "
                         f"use fewer spheres, or give --max-memory SIZE if the machine has more")
    return needed


def _bed_count(scene):
    """(spheres in the bed, the keys that set it) before building it; None for bed files."""
    import packing

    spec = scene.bed
    if spec.kind == "cubic_lattice":
        return spec.nx * spec.ny * spec.nz, f"bed.nx x bed.ny x bed.nz = {spec.nx} x {spec.ny} x {spec.nz}"
    if spec.kind == "random":
        try:
            distribution = packing.distribution_from_name(spec.distribution, spec.mean, spec.std)
            count = packing.random_bed_count(spec.porosity, spec.n, spec.footprint, distribution)
        except packing.PackingError as exc:
            raise SceneError(f"bed: {exc}") from None
        what = f"bed.n = {spec.n}" if spec.n is not None else \
            f"bed.footprint = {list(spec.footprint)}" if spec.footprint is not None else "bed (default n)"
        return count, what
    return None, None


def _known_radii(scene):
    """The sphere radii a scene fixes before its bed is built (a random bed: its mean +- 3 SD)."""
    radii = [0.5 * p.diameter for p in scene.particles]
    if scene.impact is not None:
        radii.append(0.5 * scene.impact.diameter)
    bed = scene.bed
    if bed is not None and bed.kind == "cubic_lattice":
        radii.append(0.5 * bed.diameter)
    elif bed is not None and bed.kind == "random":
        spread = 0.0 if bed.distribution == "monodisperse" else 3.0 * bed.std
        radii += [0.5 * max(bed.mean - spread, 0.25 * bed.mean), 0.5 * (bed.mean + spread)]
    return radii


def scene_slots(scene, radius=None):
    """Neighbour slots per sphere the run may allocate, for the memory estimate: the scene's capacity,
    else the engine's upper bound (engine.grid_layout.capacity_bound, restated here: scene/ imports
    nothing of the engine) for the sizes given or known before building. The run's rows start
    shorter, at the longest row of the first build with some room, and grow only as needed."""
    if scene.simulation.neighbour_capacity is not None:
        return scene.simulation.neighbour_capacity
    radius = _known_radii(scene) if radius is None else radius
    if len(radius) == 0:
        return DEFAULT_SLOTS
    r_min, r_max = float(np.min(radius)), float(np.max(radius))
    skin = scene.simulation.skin if scene.simulation.skin is not None else 0.5 * r_min
    reach = r_max + 2.0 * r_min + skin
    return max(8, math.ceil(0.74 * (reach ** 3 - r_max ** 3) / r_min ** 3))


def check_run_length(scene, n, dt, dt_label):
    """Refuse end_time / dt above MAX_STEPS (unless allow_long) or above the engine's step counter."""
    sim = scene.simulation
    steps = sim.end_time / dt
    took = format_duration(n * steps / PARTICLE_STEPS_PER_S)
    what = (f"simulation.end_time = {sim.end_time:g} s at {dt_label} is {steps:.3g} steps, about {took} for "
            f"{n:,} spheres at ~{PARTICLE_STEPS_PER_S:.0e} particle-steps/s")
    if steps > MAX_STEPS and not sim.allow_long:
        raise SceneError(f"{what}, above {MAX_STEPS:.0e} steps; shorten simulation.end_time or raise simulation.dt, "
                         f"or set simulation.allow_long = true to run it anyway")
    if steps > ENGINE_MAX_STEPS:
        raise SceneError(f"{what}, above the {ENGINE_MAX_STEPS:,} steps the engine can count (even with "
                         f"simulation.allow_long); shorten simulation.end_time or raise simulation.dt")


def _check_auto_run_length(scene, asm):
    from ..physics.timestep import AUTO_FRACTION, critical_times

    t_r, t_c = critical_times(asm.radius, asm.mass, asm.material_index, asm.materials,
                              asm.wall_material_index, asm.velocity)
    dt_auto = AUTO_FRACTION * min(t_r, t_c)
    if not math.isfinite(dt_auto) or dt_auto <= 0.0:
        raise SceneError(f"simulation.dt = \"auto\" gives dt = {dt_auto:g} s for these sizes and materials; "
                         f"give simulation.dt in s")
    if scene.simulation.dt == "auto":
        check_run_length(scene, asm.n, dt_auto, f"dt = \"auto\" = {dt_auto:.3g} s")
    bed = scene.bed
    if bed is not None and bed.settle is not False and bed.kind != "file":
        loaded = loaded_preparation(scene)
        max_time = bed.max_settle_time(loaded, asm.bed_height)
        if loaded:
            load_time = bed.load_time(asm.bed_height)
            if bed.settle_max_time is not None and bed.settle_max_time < load_time:
                given = "" if bed.settle_load_time is not None else \
                    f" (its default for this bed, {asm.bed_height * 1e3:.3g} mm tall)"
                raise SceneError(f"bed.settle_max_time = {bed.settle_max_time:g} s is below bed.settle_load_time = "
                                 f"{load_time:.3g} s{given}; raise bed.settle_max_time to at least that (it defaults "
                                 f"to {LOAD_OVERTIME:g} x the load time, {LOAD_OVERTIME * load_time:.3g} s)")
            # load + hold, then a hold after the drop (within one more load time), release and every relaxation
            max_time += (load_time + bed.settle_release_time
                         + bed.settle_relax_tries * (bed.settle_relax_time + bed.settle_check_time))
        settle_steps = max_time / dt_auto
        if settle_steps > ENGINE_MAX_STEPS:
            key = "bed.settle_max_time" if not loaded else "bed.settle_max_time or bed.settle_relax_tries"
            raise SceneError(f"bed settling may last {max_time:g} s, {settle_steps:.3g} steps at dt {dt_auto:.3g} s, "
                             f"above the {ENGINE_MAX_STEPS:,} the engine can count; lower {key}")


def check_limits_before_building(scene):
    """Memory and run length from the sphere count alone, before any array or bed is built."""
    count = len(scene.particles) + (1 if scene.impact is not None else 0)
    what = "the scene"
    per_bed = None
    if scene.bed is not None:
        bed_count, what = _bed_count(scene)
        if bed_count is None:
            return
        count += bed_count
        if scene.bed.kind == "random":
            per_bed = max(PACK_BYTES_PER_PARTICLE, BYTES_PER_PARTICLE + BYTES_PER_SLOT * scene_slots(scene))
    check_memory(count, what, scene_slots(scene), per_bed)
    if scene.simulation.dt != "auto":
        check_run_length(scene, count, scene.simulation.dt, f"simulation.dt = {scene.simulation.dt:g} s")


@dataclass
class Assembly:
    position: np.ndarray        # (N, 3) m
    velocity: np.ndarray        # (N, 3) m/s
    radius: np.ndarray          # (N,) m
    mass: np.ndarray            # (N,) kg
    fixed: np.ndarray           # (N,) bool
    material_index: np.ndarray  # (N,) int
    materials: list             # Material by index
    walls: list                 # WallSpec
    wall_material_index: list
    names: dict                 # tracked name -> particle index
    bed_indices: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    angular_velocity: np.ndarray | None = None   # (N, 3) rad/s; the explicit particles' own, else 0
    bed_top: float | None = None
    bed_info: dict = field(default_factory=dict)

    @property
    def n(self):
        return len(self.radius)

    @property
    def bed_height(self):
        """m, the bed's top above its container's bottom as built (0 without a bed)."""
        if self.bed_top is None:
            return 0.0
        return self.bed_top - self.bed_info["box_min"][2]


def _bed_from_spec(scene: Scene):
    """The packing.Bed a [bed] table asks for."""
    import packing

    spec = scene.bed
    try:
        if spec.kind == "cubic_lattice":
            return packing.cubic_lattice(spec.nx, spec.ny, spec.nz, spec.diameter)
        if spec.kind == "file" or spec.prepared is not None:
            relative = spec.path if spec.kind == "file" else spec.prepared
            key = "bed.path" if spec.kind == "file" else "bed.prepared"
            full = Path(scene.base_dir) / relative
            if not full.is_file():
                raise SceneError(f"{key} = {relative!r}: no such file (paths are relative to the scene file)")
            return _checked_file_bed(packing.load_bed(full), key, relative)
        distribution = packing.distribution_from_name(spec.distribution, spec.mean, spec.std)
        # a bed that loading compacts starts looser, so that it ends at bed.porosity
        porosity = spec.porosity + (spec.compaction if loaded_preparation(scene) else 0.0)
        return packing.random_bed(porosity=porosity, n=spec.n, footprint=spec.footprint,
                                  distribution=distribution, seed=spec.seed, periodic=spec.periodic)
    except packing.PackingError as exc:
        raise SceneError(f"bed: {exc}") from None


def _checked_file_bed(bed, key, relative):
    """A bed file holds the sizes and places a scene file would be refused for as well: the same bounds."""
    low, high = DIAMETER_RANGE
    diameters = 2.0 * bed.radii
    if diameters.min() < low or diameters.max() > high:
        worst = diameters.min() if diameters.min() < low else diameters.max()
        raise SceneError(f"{key} = {relative!r} holds a sphere of diameter {worst:g} m, outside the sizes the simulator "
                         f"accepts ({low:g} to {high:g} m); scale the bed to sizes in that range")
    reach = float(np.max(np.abs(np.concatenate([bed.positions.ravel(), bed.box_min, bed.box_max]))))
    if reach > COORDINATE_LIMIT:
        raise SceneError(f"{key} = {relative!r} reaches {reach:g} m from the origin, farther than "
                         f"{COORDINATE_LIMIT:g} m; move the bed near the origin")
    return bed


def _container_walls(bed, material, floor, side_walls):
    walls = []
    if floor:
        walls.append(WallSpec(point=(0.0, 0.0, float(bed.box_min[2])), normal=(0.0, 0.0, 1.0), material=material))
    if side_walls:
        lo, hi = bed.box_min, bed.box_max
        for axis in (0, 1):
            n_lo = [0.0, 0.0, 0.0]
            n_lo[axis] = 1.0
            n_hi = [0.0, 0.0, 0.0]
            n_hi[axis] = -1.0
            p_lo = [0.0, 0.0, 0.0]
            p_lo[axis] = float(lo[axis])
            p_hi = [0.0, 0.0, 0.0]
            p_hi[axis] = float(hi[axis])
            walls.append(WallSpec(point=tuple(p_lo), normal=tuple(n_lo), material=material))
            walls.append(WallSpec(point=tuple(p_hi), normal=tuple(n_hi), material=material))
    return walls


def _first_hit_distance(start, direction, radius, centres, radii):
    """Distance along `direction` from `start` until a sphere of `radius` first touches a bed sphere."""
    reach = radii + radius
    rel = centres - start
    b = rel @ direction
    c = np.einsum("ij,ij->i", rel, rel) - reach ** 2
    disc = b * b - c
    hit = disc >= 0.0
    if not np.any(hit):
        return None
    s = b[hit] - np.sqrt(disc[hit])
    return float(np.min(s))


def incident_start(impact, bed_centre, bed_positions, bed_radii, floor_z, period=None):
    """Start position and velocity of the incident: aimed at `offset` from the centre of the bed's
    top face, `angle` degrees from the bed normal, `height` of free travel before first contact.

    With periodic sides (`period`) the aim and the start are wrapped into the box and the flight
    meets every lateral image of the bed, so an aim next to the boundary finds the spheres across it."""
    radius = 0.5 * impact.diameter
    angle = math.radians(impact.angle)
    direction = np.array([math.sin(angle), 0.0, -math.cos(angle)])
    top = float(np.max(bed_positions[:, 2] + bed_radii))
    aim = np.array([bed_centre[0] + impact.offset[0], bed_centre[1] + impact.offset[1], top])
    if period is not None:
        aim = period.wrap(aim)[0][0]
    start = aim - direction * (4.0 * radius + (top - floor_z))
    centres, radii = bed_positions, bed_radii
    if period is not None:
        # the flight from the start down to the floor, beyond the aim, and the spheres it can reach
        end = start + direction * (start[2] - floor_z + radius) / math.cos(angle)
        reach = radius + float(np.max(bed_radii))
        low = np.minimum(start[:2], end[:2]) - reach
        high = np.maximum(start[:2], end[:2]) + reach
        centres, index = period.images(bed_positions, low, high)
        radii = bed_radii[index]
    s_hit = _first_hit_distance(start, direction, radius, centres, radii)
    if s_hit is None:
        lo = bed_positions[:, :2].min(axis=0) - bed_centre
        hi = bed_positions[:, :2].max(axis=0) - bed_centre
        raise SceneError(f"impact.offset = {list(impact.offset)} misses the bed; aim within "
                         f"{[float(v) for v in lo]}..{[float(v) for v in hi]} of its centre")
    position = start + direction * (s_hit - impact.height)
    if period is not None:
        position = period.wrap(position)[0][0]
    return position, direction * impact.speed


def _sphere_mass(radius, density):
    return 4.0 / 3.0 * math.pi * radius ** 3 * density


def _angular_velocities(particles, n):
    """Explicit particles come first in the assembly; bed spheres and the incident start without spin."""
    spin = np.zeros((n, 3))
    if particles:
        spin[:len(particles)] = [p.angular_velocity for p in particles]
    return spin


def assemble(scene: Scene) -> Assembly:
    check_limits_before_building(scene)
    materials = list(scene.materials.values())
    index_of = {m.name: k for k, m in enumerate(materials)}
    positions, velocities, radii, fixed, mats, names = [], [], [], [], [], {}
    for p in scene.particles:
        if p.name is not None:
            names[p.name] = len(radii)
        positions.append(p.position)
        velocities.append(p.velocity)
        radii.append(0.5 * p.diameter)
        fixed.append(p.fixed)
        mats.append(index_of[p.material])
    walls = list(scene.walls)
    bed_indices = np.zeros(0, dtype=int)
    bed_top = None
    bed_info = {}
    if scene.bed is not None:
        bed = _bed_from_spec(scene)
        if scene.bed.kind == "file":
            n_file = int(bed.n) + len(radii) + (1 if scene.impact is not None else 0)
            check_memory(n_file, f"bed.path = {scene.bed.path!r}", scene_slots(scene, bed.radii))
            if scene.simulation.dt != "auto":
                check_run_length(scene, n_file, scene.simulation.dt, f"simulation.dt = {scene.simulation.dt:g} s")
        if bed.periodic:
            _check_periodic_scene(scene)
        start = len(radii)
        positions.extend(map(tuple, bed.positions))
        velocities.extend([(0.0, 0.0, 0.0)] * bed.n)
        radii.extend(bed.radii.tolist())
        fixed.extend([False] * bed.n)
        mats.extend([index_of[scene.bed.material]] * bed.n)
        bed_indices = np.arange(start, start + bed.n)
        bed_top = float(np.max(bed.positions[:, 2] + bed.radii))
        side = scene.bed.side_walls if scene.bed.side_walls is not None else \
            scene.bed.kind != "cubic_lattice" and not bed.periodic
        bed_walls = _container_walls(bed, scene.bed.material, scene.bed.floor, side)
        walls.extend(bed_walls)
        first_wall = len(walls) - len(bed_walls)
        plate = None
        if scene.bed.press is not None and loaded_preparation(scene):
            # the press plate: parked far above until the preparation moves it (run/settle.py)
            plate = len(walls)
            walls.append(WallSpec(point=(0.0, 0.0, float(bed.box_max[2]) + PLATE_PARKED), normal=(0.0, 0.0, -1.0),
                                  material=PLATE_MATERIAL))
            base = scene.materials[scene.bed.press.material or scene.bed.material]
            materials.append(dataclasses.replace(base, name=PLATE_MATERIAL, surface_energy=0.0, friction=0.0))
            index_of[PLATE_MATERIAL] = len(materials) - 1
        bed_info = {"kind": scene.bed.kind, "n": int(bed.n), "top": bed_top, "first_wall": first_wall,
                    "plate_wall": plate,
                    "box_min": [float(v) for v in bed.box_min], "box_max": [float(v) for v in bed.box_max],
                    "periodic": bool(bed.periodic), "params": getattr(bed, "params", {}),
                    "n_walls": len(bed_walls)}
        period = LateralPeriod.of_bed(bed_info)
        if scene.impact is not None:
            names["incident"] = len(radii)
            bed_centre = 0.5 * (np.asarray(bed.box_min[:2]) + np.asarray(bed.box_max[:2]))
            start, velocity = incident_start(scene.impact, bed_centre, bed.positions, bed.radii,
                                             float(bed.box_min[2]), period)
            positions.append(tuple(start))
            velocities.append(tuple(velocity))
            radii.append(0.5 * scene.impact.diameter)
            fixed.append(False)
            mats.append(index_of[scene.impact.material])
            bed_info["centre"] = [float(c) for c in bed_centre]
    position = np.array(positions, dtype=float).reshape(-1, 3)
    radius = np.array(radii, dtype=float)
    material_index = np.array(mats, dtype=np.int32)
    density = np.array([materials[m].density for m in material_index])
    asm = Assembly(
        position=position,
        velocity=np.array(velocities, dtype=float).reshape(-1, 3),
        radius=radius,
        mass=_sphere_mass(radius, density),
        fixed=np.array(fixed, dtype=bool),
        material_index=material_index,
        materials=materials,
        walls=walls,
        wall_material_index=[index_of[w.material] for w in walls],
        names=names,
        bed_indices=bed_indices,
        angular_velocity=_angular_velocities(scene.particles, len(radius)),
        bed_top=bed_top,
        bed_info=bed_info,
    )
    period = LateralPeriod.of_bed(bed_info)
    if period is not None:
        skin = scene.simulation.skin if scene.simulation.skin is not None else 0.5 * float(radius.min())
        spec = scene.bed
        key, value = ("bed.path", repr(spec.path)) if spec.kind == "file" else \
            ("bed.footprint", list(spec.footprint)) if spec.footprint is not None else ("bed.n", bed_info["n"])
        period.check_wide_enough(float(radius.max()), skin, key, value)
    check_initial_overlaps(asm, scene.guards.max_overlap_ratio, period)
    _check_auto_run_length(scene, asm)
    return asm


def _check_periodic_scene(scene):
    """A periodic bed has no side walls, and a scene's own walls must be floors or lids (normal +-z)."""
    where = "the bed file is periodic" if scene.bed.kind == "file" else "bed.periodic = true"
    if scene.bed.side_walls:
        raise SceneError(f"bed.side_walls = true: a periodic bed has no side walls ({where}); remove "
                         f"bed.side_walls or set it to false")
    for k, wall in enumerate(scene.walls):
        if wall.normal[0] != 0.0 or wall.normal[1] != 0.0:
            raise SceneError(f"walls[{k}].normal = {list(wall.normal)} is not vertical, which periodic sides "
                             f"cannot repeat ({where}); give walls with normal [0, 0, 1] or [0, 0, -1] only")


def _label(asm, i):
    for name, k in asm.names.items():
        if k == i:
            return f"particle {i} ('{name}')"
    return f"particle {i}"


def check_initial_overlaps(asm: Assembly, max_ratio, period=None):
    """Refuse overlaps above the guard bound (overlap / R* > max_ratio) at t = 0 (the minimum image
    across periodic sides)."""
    if asm.n > 1:
        i, j, delta = near_pairs(asm.position, 2.0 * float(asm.radius.max()), period)
        if len(i):
            distance = np.linalg.norm(delta, axis=1)
            ri, rj = asm.radius[i], asm.radius[j]
            ratio = (ri + rj - distance) / (ri * rj / (ri + rj))
            worst = int(np.argmax(ratio))
            if ratio[worst] > max_ratio:
                a, b = int(i[worst]), int(j[worst])
                raise SceneError(
                    f"{_label(asm, a)} and {_label(asm, b)} start overlapping by {ratio[worst]:.3g} x R* "
                    f"(centre distance {distance[worst]:.4g} m), above guards.max_overlap_ratio = {max_ratio}; "
                    f"move them apart")
    for w, wall in enumerate(asm.walls):
        distance = (asm.position - np.asarray(wall.point)) @ np.asarray(wall.normal)
        ratio = (asm.radius - distance) / asm.radius
        worst = int(np.argmax(ratio))
        if ratio[worst] > max_ratio:
            raise SceneError(
                f"{_label(asm, worst)} starts {ratio[worst]:.3g} x R into walls[{w}] "
                f"(distance {distance[worst]:.4g} m from its plane), above guards.max_overlap_ratio = {max_ratio}; "
                f"move it to the wall's side (normal {list(wall.normal)})")
