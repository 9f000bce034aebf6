"""Checkpoints of a run: every persistent field plus the host-side bookkeeping, in one .npz.

Written atomically; `taichi-dem run --resume DIR` rebuilds the simulation from the scene stored
inside and continues bit-identically (same machine, precision and thread count).

A checkpoint is a file a user may be handed, so nothing in it is trusted: `load` checks the
format version, every metadata key and its type, and every array's presence, dtype and shape
(all per-particle arrays as long as `state.radius`, neighbour rows within range) before anything
is read into Taichi; `check_matches` then checks it against the scene it claims to continue (the
particle count, sizes, materials, walls, effects, precision and neighbour capacity the engine
will allocate, and a periodic bed's box). Any mismatch is a one-line `SceneError` (exit 2).

A run with periodic sides adds `periodic.image` (the periods each sphere has crossed, which its
path positions in tracks.csv need) and the metadata `period` (the box: origin and period in x, y).
"""

import io
import json
import math
import numbers
import re
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..engine.runtime import MAX_THREADS
from ..errors import SceneError
from .output import atomic_write_bytes

CHECKPOINT_NAME = "checkpoint.npz"
META_ENTRY = "__meta__"   # the archive entry holding the metadata (JSON): what marks an .npz as a checkpoint
FORMAT = 3            # 2: history as one struct per contact slot (walls after the pair rows);
                      # 3: the lengths of tracks.csv and energy.csv written so far, not their rows

# Arrays the engine writes (engine.Engine._persistent_fields), by kind. "real" is float64 for an
# f64 scene and float32 for an f32 one.
PARTICLE_VECTORS = ("state.position", "state.velocity", "state.force", "state.position_initial",
                    "neighbours.position_at_build")
PARTICLE_REALS = ("state.radius", "state.mass", "state.inverse_mass", "state.max_overlap", "state.max_overlap_ratio",
                  "state.dissipated_plastic", "state.dissipated_friction")
PARTICLE_INTS = ("state.material", "state.n_contacts", "state.first_contact_step", "state.last_contact_end_step",
                 "neighbours.partner_count", "neighbours.owned_count")
SCALAR_INTS = ("step", "neighbours.needs_rebuild", "neighbours.needed_capacity", "neighbours.builds")
SCALAR_REALS = ("dt", "damping")
GRAVITY = "gravity"                                       # (3,) m/s^2
FRICTION = "state.friction_force"                         # (n, 3), only with a tangential law
ROTATION_VECTORS = ("state.angular_velocity", "state.torque")   # (n, 3), only with rotation
ROTATION_REALS = ("state.inverse_inertia",)                      # (n,), only with rotation
PARTNER = "neighbours.partner"                            # (n, capacity) int32
HISTORY_PREFIX = "history."                               # one (n, capacity + walls) array per history field
GUARD = "guard.key"                                       # () int64
IMAGE = "periodic.image"                                  # (n, 2) int32, periodic beds only: periods crossed
REQUIRED = (*PARTICLE_VECTORS, *PARTICLE_REALS, *PARTICLE_INTS, *SCALAR_INTS, *SCALAR_REALS, GRAVITY, PARTNER,
            GUARD)
ENERGY_KEYS = ("kinetic", "elastic", "adhesion", "gravity", "dissipated_plastic", "dissipated_friction")


def save(path, arrays, meta):
    buffer = io.BytesIO()
    entries = {k.replace(".", "__"): v for k, v in arrays.items()}
    np.savez(buffer, **{META_ENTRY: np.array(json.dumps(meta))}, **entries)
    atomic_write_bytes(path, buffer.getvalue())


def _path(given):
    path = Path(given)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
        if not path.is_file():
            raise SceneError(f"{str(given)!r} has no {CHECKPOINT_NAME}; write one with "
                             f"taichi-dem run --checkpoint-every N")
    elif not path.exists():
        raise SceneError(f"{str(given)!r} does not exist; give a run folder written with "
                         f"taichi-dem run --checkpoint-every N, or its {CHECKPOINT_NAME}")
    elif not path.is_file():
        raise SceneError(f"{str(given)!r} is not a file; give a run folder or its {CHECKPOINT_NAME}")
    return path


def load(path):
    """(arrays, meta) of a checkpoint, checked for format, keys, dtypes and shapes."""
    path = _path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise ValueError("a single array, not an .npz archive")
            if META_ENTRY not in data.files:
                raise ValueError(f"no {META_ENTRY} entry")
            meta_text = str(data[META_ENTRY])
            arrays = {k.replace("__", "."): data[k] for k in data.files if k != META_ENTRY}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        detail = "not an .npz archive" if "pickled" in str(exc) else _one_line(exc)
        raise SceneError(f"'{path}' is not a readable checkpoint (truncated, damaged, or not written by "
                         f"taichi-dem run): {detail}") from None
    try:
        meta = json.loads(meta_text)
    except (ValueError, RecursionError) as exc:      # RecursionError: nested too deeply to be ours
        raise SceneError(f"'{path}': the checkpoint's metadata is not valid JSON ({_one_line(exc)}); "
                         f"the file is damaged") from None
    if not isinstance(meta, dict):
        raise SceneError(f"'{path}': the checkpoint's metadata is not a table; the file is damaged")
    if meta.get("format") != FORMAT:
        raise SceneError(f"'{path}': checkpoint format {meta.get('format')!r} is not {FORMAT}; "
                         f"it was written by another version of taichi-dem")
    _check_meta(path, meta)
    _check_arrays(path, arrays)
    if (IMAGE in arrays) != (meta.get("period") is not None):
        raise SceneError(f"'{path}': the checkpoint {'has' if IMAGE in arrays else 'lacks'} '{IMAGE}' but its "
                         f"metadata {'lacks' if IMAGE in arrays else 'has'} a periodic box; the file is damaged "
                         f"or foreign")
    _check_outcome(path, meta, len(arrays["state.radius"]))
    return arrays, meta


def _one_line(exc):
    return " ".join(str(exc).split()) or type(exc).__name__


def _is_number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _check_meta(path, meta):
    def need(key, ok, what):
        if key not in meta:
            raise SceneError(f"'{path}': the checkpoint's metadata has no '{key}'; the file is damaged or foreign")
        if not ok(meta[key]):
            raise SceneError(f"'{path}': the checkpoint's metadata '{key}' = {_short(meta[key])} is not {what}; "
                             f"the file is damaged or foreign")

    need("scene_raw", lambda v: isinstance(v, dict), "a scene table")
    for key in ("scene_source", "scene_stem", "scene_base_dir"):
        need(key, lambda v: isinstance(v, str), "a string")
    need("threads", lambda v: v is None or (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_THREADS),
         f"a thread count (1 to {MAX_THREADS}) or null")
    need("series", lambda v: isinstance(v, dict) and set(v) <= {"tracks", "energy", "ejected", "frames"} and all(
        v.get(k) is None or (isinstance(v[k], int) and not isinstance(v[k], bool) and v[k] >= 0)
        for k in ("tracks", "energy", "ejected")) and _frame_list(v.get("frames")),
        "a table of the series' lengths (tracks, energy, ejected) and frames")
    need("energy_initial", lambda v: isinstance(v, dict) and all(
        k in v and _is_number(v[k]) for k in ENERGY_KEYS), f"a table of {', '.join(ENERGY_KEYS)}")
    need("warnings", lambda v: isinstance(v, list) and all(isinstance(w, str) for w in v), "a list of strings")
    need("settle", lambda v: v is None or isinstance(v, dict), "a table or null")
    need("bed_top", lambda v: v is None or (_is_number(v) and math.isfinite(v)), "a number or null")
    need("outcome", lambda v: v is None or (isinstance(v, dict) and isinstance(v.get("ejected"), dict)
                                            and (v.get("decided_time") is None or _is_number(v["decided_time"]))),
         "an outcome table or null")
    if "period" in meta:                  # written by runs with periodic sides (null otherwise)
        need("period", lambda v: v is None or (isinstance(v, dict) and set(v) == {"origin", "period"} and all(
            isinstance(v[k], list) and len(v[k]) == 2 and all(_is_number(c) and math.isfinite(c) for c in v[k])
            for k in ("origin", "period")) and min(v["period"]) > 0.0),
             "null or a table of the periodic box's origin and period (two numbers each, periods positive)")


def period_of(meta):
    """The checkpoint's periodic box as scene.periodic.LateralPeriod, or None (walled)."""
    from ..scene.periodic import LateralPeriod

    box = meta.get("period")
    return None if box is None else LateralPeriod(origin=tuple(box["origin"]), period=tuple(box["period"]))


def _frame_list(v):
    # names as frames.FrameWriter gives them: the index must not point outside frames/
    return v is None or (isinstance(v, list) and all(
        isinstance(e, list) and len(e) == 2 and _is_number(e[0]) and isinstance(e[1], str)
        and re.fullmatch(r"frame_\d{9,}\.vtu", e[1]) for e in v))


def _short(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_arrays(path, arrays):
    def bad(key, problem):
        raise SceneError(f"'{path}': checkpoint array '{key}' {problem}; the file is damaged or foreign")

    for key in REQUIRED:
        if key not in arrays:
            bad(key, "is missing")
    radius = arrays["state.radius"]
    if radius.ndim != 1 or len(radius) < 1:
        bad("state.radius", f"has shape {radius.shape}, not (n,) with n >= 1")
    n = len(radius)
    real = radius.dtype
    if real not in (np.float64, np.float32):
        bad("state.radius", f"has dtype {real}, not float64 or float32")

    def check(key, shape, dtype):
        value = arrays[key]
        if value.dtype != dtype:
            bad(key, f"has dtype {value.dtype}, not {np.dtype(dtype)}")
        if value.shape != shape:
            bad(key, f"has shape {value.shape}, not {shape}" + (f" (n = {n} particles)" if n in shape else ""))

    for key in PARTICLE_VECTORS:
        check(key, (n, 3), real)
    for key in PARTICLE_REALS:
        check(key, (n,), real)
    for key in PARTICLE_INTS:
        check(key, (n,), np.int32)
    for key in SCALAR_INTS:
        check(key, (), np.int32)
    for key in SCALAR_REALS:
        check(key, (), real)
    check(GUARD, (), np.int64)
    partner = arrays[PARTNER]
    if partner.ndim != 2 or partner.shape[1] < 1:
        bad(PARTNER, f"has shape {partner.shape}, not (n, capacity)")
    capacity = partner.shape[1]
    check(PARTNER, (n, capacity), np.int32)
    check(GRAVITY, (3,), real)
    if FRICTION in arrays:
        check(FRICTION, (n, 3), real)
    if IMAGE in arrays:
        check(IMAGE, (n, 2), np.int32)
    present = [key in arrays for key in (*ROTATION_VECTORS, *ROTATION_REALS)]
    if any(present) and not all(present):
        bad((*ROTATION_VECTORS, *ROTATION_REALS)[present.index(False)], "is missing (the rotation state is partial)")
    if all(present):
        for key in ROTATION_VECTORS:
            check(key, (n, 3), real)
        for key in ROTATION_REALS:
            check(key, (n,), real)
    history = [key for key in arrays if key.startswith(HISTORY_PREFIX)]
    for key in history:
        value = arrays[key]
        if value.ndim not in (2, 3) or value.shape[1] < capacity:
            bad(key, f"has shape {value.shape}, not (n, capacity + walls[, 3]) with capacity {capacity}")
        check(key, (n, value.shape[1]) + ((3,) if value.ndim == 3 else ()), real)
    for key in (*PARTICLE_VECTORS, *PARTICLE_REALS, *SCALAR_REALS, GRAVITY, FRICTION, *ROTATION_VECTORS,
                *ROTATION_REALS, *history):
        if key in arrays and not np.all(np.isfinite(arrays[key])):
            bad(key, "holds NaN or infinite values")
    if not np.all(radius > 0.0):
        bad("state.radius", "holds a radius that is not positive")
    count = arrays["neighbours.partner_count"]
    if np.any(count < 0) or np.any(count > capacity):
        bad("neighbours.partner_count", f"holds a count outside 0..{capacity}")
    used = np.arange(capacity)[None, :] < count[:, None]
    if np.any((partner < 0)[used]) or np.any((partner >= n)[used]):
        bad(PARTNER, f"names a particle outside 0..{n - 1}")
    owned = arrays["neighbours.owned_count"]
    if np.any(owned < 0) or np.any(owned > count):
        bad("neighbours.owned_count", "holds a count outside 0..partner_count")
    if np.any(arrays["state.material"] < 0):
        bad("state.material", "holds a negative material index")
    if int(arrays["step"]) < 0:
        bad("step", f"= {int(arrays['step'])} is negative")


def _check_outcome(path, meta, n):
    outcome = meta.get("outcome")
    if outcome is None:
        return
    for key in outcome["ejected"]:
        if not str(key).isdigit() or int(key) >= n:
            raise SceneError(f"'{path}': the checkpoint's outcome names particle {key!r}, not one of 0..{n - 1}; "
                             f"the file is damaged or foreign")


def check_matches(path, arrays, scene, assembly, capacity, meta=None):
    """Refuse a checkpoint that is not a state of `scene` as the engine will allocate it (`assembly` from
    scene.assembly.assemble, `capacity` the least neighbour-row length the run starts with; rows may
    have grown since)."""
    from ..physics.effects import history_fields, slot_laws
    from ..scene.periodic import LateralPeriod

    def bad(problem, fix="resume only a run folder written by taichi-dem run from this scene"):
        raise SceneError(f"'{path}': {problem}; {fix}")

    n = len(arrays["state.radius"])
    if n != assembly.n:
        bad(f"the checkpoint holds {n} particles but its scene builds {assembly.n} (a bed file changed since?)")
    real = np.float64 if scene.simulation.precision == "f64" else np.float32
    if arrays["state.radius"].dtype != real:
        bad(f"the checkpoint's arrays are {arrays['state.radius'].dtype} but the scene's precision is "
            f"{scene.simulation.precision}")
    if not np.array_equal(arrays["state.radius"], assembly.radius.astype(real)):
        bad("the checkpoint's particle sizes differ from its scene's (a bed file changed since?)")
    if not np.array_equal(arrays["state.material"], assembly.material_index):
        bad("the checkpoint's particle materials differ from its scene's")
    rows = arrays[PARTNER].shape[1]
    if rows < min(capacity, n - 1):
        bad(f"the checkpoint's neighbour rows hold {rows} partners but the run needs at least {capacity}")
    effects = scene.simulation.effects
    tangential = "tangential" in slot_laws(effects)
    if tangential != (FRICTION in arrays):
        bad(f"the checkpoint {'lacks' if tangential else 'has'} the tangential force of a tangential law")
    rotation = "rotation" in slot_laws(effects)
    if rotation != (ROTATION_VECTORS[0] in arrays):
        bad(f"the checkpoint {'lacks' if rotation else 'has'} the rotation state of effect 'rotation'")
    vectors = {HISTORY_PREFIX + f.name for f in history_fields(effects) if f.vector}
    for key in vectors & set(arrays):
        if arrays[key].ndim != 3:
            bad(f"the checkpoint's '{key}' is not a vector per contact")
    wanted = {HISTORY_PREFIX + f.name for f in history_fields(effects)}
    stored = {key for key in arrays if key.startswith(HISTORY_PREFIX)}
    if wanted != stored:
        bad(f"the checkpoint's contact history ({', '.join(sorted(stored)) or 'none'}) is not that of the scene's "
            f"effects ({', '.join(sorted(wanted)) or 'none'})")
    for key in stored:
        if arrays[key].shape[1] != rows + len(assembly.walls):
            bad(f"the checkpoint's '{key}' has {arrays[key].shape[1] - rows} wall columns but the scene has "
                f"{len(assembly.walls)} walls")
    period = LateralPeriod.of_bed(assembly.bed_info)
    if (period is not None) != (IMAGE in arrays):
        bad(f"the checkpoint {'lacks' if period is not None else 'has'} the periodic images of a bed with "
            f"periodic sides")
    if meta is not None and period_of(meta) != period:
        bad(f"the checkpoint's periodic box {meta.get('period')} is not its scene's bed box")


def resume_hint(out_dir):
    """'the last checkpoint (step N) is in DIR: continue with taichi-dem run --resume DIR' for a run
    folder holding a readable checkpoint, else None."""
    path = Path(out_dir) / CHECKPOINT_NAME
    if not path.is_file():
        return None
    try:
        step = int(load(path)[0]["step"])
    except SceneError:
        return None
    return f"the last checkpoint (step {step:,}) is in {out_dir}: continue with taichi-dem run --resume {out_dir}"


def load_for_resume(path):
    """(arrays, meta, scene) of a checkpoint to resume, checked against the scene it stores.

    Builds the scene's particle arrays on the host (no Taichi) to know what the engine will
    allocate; the neighbour-row length follows the run's rule (grid_layout.skin_and_capacity)."""
    from ..engine.grid_layout import skin_and_capacity
    from ..scene.periodic import LateralPeriod
    from ..scene import scene_from_dict
    from ..scene.assembly import assemble

    arrays, meta = load(path)
    where = _path(path)
    try:
        scene = scene_from_dict(meta["scene_raw"], source=meta["scene_source"], stem=meta["scene_stem"],
                                base_dir=meta["scene_base_dir"])
        assembly = assemble(scene)
    except SceneError as exc:
        raise SceneError(f"'{where}': the checkpoint's scene is refused: {exc}") from None
    _, capacity = skin_and_capacity(scene.simulation, assembly.position, assembly.radius,
                                    LateralPeriod.of_bed(assembly.bed_info))
    check_matches(where, arrays, scene, assembly, capacity, meta)
    return arrays, meta, scene
