"""`taichi-dem sweep`: run one scene over a grid of overrides, in parallel, resumable.

    taichi-dem sweep SWEEP.toml [--out DIR] [--workers N] [--threads-per-run 1]
                     [--scheduler tcp://host:port] [--quiet]

The sweep file names its scene (a path relative to the sweep file), optional fixed overrides for
every run, and the grid. Keys are the dotted paths of `taichi-dem run --set` (numeric parts index
arrays: `particles.0.velocity`):

    scene = "random_bed_impact.toml"
    [set]                                    # optional: the same for every run
    "simulation.end_time" = 2e-5
    [grid]                                   # each key: the list of values to sweep
    "impact.speed" = [0.2, 0.6, 1.2]
    "impact.offset" = [[0.0, 0.0], [1.3e-5, -7e-6]]
    "bed.seed" = [1, 2]
    "bed.mean,bed.std,impact.diameter" = [[40e-6, 4.36e-6, 40e-6], [55e-6, 6e-6, 55e-6]]

The runs are the Cartesian product of the grid, keys in file order, the last key varying fastest.
A linked key, dotted keys joined by commas, is one axis of the grid: its keys vary together, each
value a list of one value per key in the key's order (any other value is refused naming the key).
The spaces around its commas are dropped, and a dotted key may be in one grid key only.
Run number i has the id `<i zero-padded>-<8 hex digits of a hash of its overrides>` and writes into
`DIR/runs/<run id>/` (the `run` command's summary.json and tracks.csv, plus run.log with its
output). Every grid point is checked with the scene loader before anything runs: a point the
loader refuses is recorded as failed without running; when no point loads (a misspelt grid key,
say) the sweep is refused with exit 2.

Results: `DIR/results.csv`, one row per finished run in grid order, rewritten atomically after each
run. Columns: one per dotted key of the grid (a linked key's one by one), named by the dotted key
verbatim (strings as written, other values as TOML text, e.g. `[0.0, 1.3e-05]`), then `run_id`,
`status` (ok/failed), `ejected_count`, `stuck` (true/false), `rebound_speed` (m/s), `wall_time_s`
and `error` (the failed run's one-line message). The outcome columns are empty for failed runs and
for scenes without an `[impact]`.

Nothing lost: a run is finished exactly when its summary.json exists (the run writes it last,
atomically). Started again with the same command and `--out`, a sweep keeps the finished runs,
deletes the folders of runs that never finished and runs those again, so its results.csv equals
that of an uninterrupted sweep (apart from wall_time_s). Failed runs without a summary are run
again too, since their failure may have been the interruption. `DIR/sweep.json` holds the sweep's
definition (scene path and text hash, [set], [grid] with each linked key as one key, threads per
run); a DIR made by a different definition is refused.

Beds: before the runs, each distinct random bed (run/settle.bed_key) is prepared once into
`DIR/beds/<key>.npz` by `taichi-dem prepare` (its output in `DIR/beds/<key>.log`), up to `--workers`
beds side by side, each with --threads-per-run threads; its runs load it (`bed.prepared`). A bed
already there is reused. With --scheduler the beds are prepared the same way on this machine, not
on the cluster, before the runs are sent. The runs of a bed whose preparation failed are not run:
they are failed rows whose error is the preparation's `error:` line and where its log is, and they
get no run folder; a restarted sweep prepares that bed once more.

One sweep at a time per DIR: the sweep holds an `fcntl` lock on `DIR/.lock` (holding its pid) while
it runs; a second sweep on the same DIR is refused naming that pid. The kernel drops the lock of a
sweep that died, so a later sweep takes the folder over. Cleaning never follows a symbolic link: a
link at `DIR/runs/<run id>` (or a summary.json that is one) is not a finished run; the link itself
is removed and the run done again. A `DIR/runs` that is a link is refused.

Engines: by default `--workers` subprocesses on this machine (default: cores / threads per run);
with `--scheduler`, tasks on a Dask distributed cluster (`pip install -e '.[cluster]' in the clone`), where
DIR and the scene must be visible at the same paths on every worker. A run ends with the process
that started it (studies/lifeline.py): a sweep or a Dask worker killed outright leaves no run
writing into DIR. On a cluster a task whose workers died is run again by the scheduler (up to its
distributed.scheduler.allowed-failures), then recorded as failed like a task that raised; a lost
scheduler stops the sweep (exit 2), to be resumed like an interrupted one. Dask ships tasks and results
by pickle, so a scheduler and workers can run any code on this machine and the others: use only a
cluster you trust. `tls://` addresses take their certificates from Dask's own configuration
(`distributed.comm.tls.*`, or the `DASK_DISTRIBUTED__COMM__TLS__*` environment variables). Either way each run is
`python -m taichi_dem.cli run SCENE --out DIR/runs/<run id> --threads <threads-per-run> --set ...`
with a fixed thread count, so results do not depend on where or in what order runs are scheduled.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import fcntl
import hashlib
import io
import itertools
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import tomllib
from concurrent.futures import CancelledError, ThreadPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path

from ..errors import SceneError, did_you_mean
from ..io.output import atomic_write_text, check_writable_dir
from ..scene import load_scene
from ..scene.parse import read_text_file
from .lifeline import child_env

SWEEP_KEYS = ("scene", "set", "grid")
RESULT_COLUMNS = ("run_id", "status", "decided", "ejected_count", "stuck", "rebound_speed", "wall_time_s", "error")
RUNS = "runs"
BEDS = "beds"                # prepared beds, one per distinct bed (run/settle.bed_key)
SUMMARY = "summary.json"
RUN_LOG = "run.log"
DEFINITION = "sweep.json"
RESULTS = "results.csv"
LOCK = ".lock"
DASK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
# A spreadsheet reads a cell starting with one of these as a formula (CSV injection).
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


# ----------------------------------------------------------------------------- the sweep file

@dataclass(frozen=True)
class Sweep:
    source: Path          # the sweep file
    scene: Path           # the scene file, absolute
    scene_text: str
    fixed: tuple          # (dotted key, value) from [set], applied to every run
    grid: tuple           # (grid key, tuple of values) in file order; a linked key's values are lists

    @property
    def keys(self) -> list:
        """The dotted keys of the grid in file order, a linked key's one by one: the grid columns of results.csv."""
        return [key for name, _ in self.grid for key in linked_keys(name)]


@dataclass(frozen=True)
class GridPoint:
    run_id: str
    values: tuple         # (dotted key, value), one per grid key
    overrides: tuple      # `--set` texts: [set] first, then the grid values

    @property
    def label(self):
        return ", ".join(f"{key}={toml_text(value)}" for key, value in self.values)


def toml_text(value) -> str:
    """A value as TOML text that tomllib reads back equal: how --set carries it to a run."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)  # Python's float repr (1e-05, inf, nan) is also TOML
    if isinstance(value, str):
        return json.dumps(value)  # JSON's string escapes are a subset of TOML's
    if isinstance(value, list):
        return "[" + ", ".join(toml_text(item) for item in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(key)} = {toml_text(item)}" for key, item in value.items()) + "}"
    raise SceneError(f"value {value!r} of type {type(value).__name__} cannot be swept; "
                     "use numbers, strings, booleans, arrays or tables")


def _dotted_items(table, prefix=""):
    """Flatten nested tables, so `impact.speed = ...` (bare) reads like `"impact.speed" = ...`."""
    for key, value in table.items():
        if isinstance(value, dict):
            yield from _dotted_items(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def _table(raw, name, path):
    table = raw.get(name, {})
    if not isinstance(table, dict):
        raise SceneError(f"{name} = {table!r} in sweep file '{path}' must be a table; write [{name}]")
    items = list(_dotted_items(table))
    keys = [key for key, _ in items]
    for key in keys:
        if keys.count(key) > 1:
            raise SceneError(f"[{name}] '{key}' in sweep file '{path}' is given twice; keep one")
    return items


def linked_keys(name) -> tuple:
    """The dotted keys a grid key names: one, or several joined by commas (varied together)."""
    return tuple(name.split(","))


def _grid_key(name, path):
    """A grid key with the spaces around its commas dropped, so that they do not change the sweep."""
    keys = [key.strip() for key in name.split(",")]
    if "" in keys:
        raise SceneError(f"[grid] '{name}' in sweep file '{path}' names an empty key; join dotted keys by single "
                         f"commas, e.g. \"bed.mean,bed.std\" = [[40e-6, 4.36e-6], [55e-6, 6e-6]]")
    for key in keys:
        if keys.count(key) > 1:
            raise SceneError(f"[grid] '{name}' in sweep file '{path}' names '{key}' twice; keep one")
    return ",".join(keys)


def _grid_values(name, values, path):
    if not isinstance(values, list) or not values:
        raise SceneError(f"[grid] '{name}' = {values!r} in sweep file '{path}' must be a non-empty list of "
                         f"values to sweep; for one value write [{toml_text(values)}] or move it to [set]")
    keys = linked_keys(name)
    for value in values:
        if len(keys) > 1 and not (isinstance(value, list) and len(value) == len(keys)):
            raise SceneError(f"[grid] '{name}' value {toml_text(value)} in sweep file '{path}' must be a list of "
                             f"{len(keys)} values, one per key ({', '.join(keys)})")
        toml_text(value)
    return tuple(values)


def load_sweep(path) -> Sweep:
    """Read a sweep file; the scene path is taken relative to the sweep file."""
    path = Path(path)
    try:
        raw = tomllib.loads(read_text_file(path, "sweep file"))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"sweep file '{path}' is not valid TOML: {exc}") from None
    except RecursionError:
        raise SceneError(f"sweep file '{path}' nests arrays or tables too deeply to be a sweep") from None
    for key in raw:
        if key not in SWEEP_KEYS:
            raise SceneError(f"unknown key '{key}' in sweep file '{path}'{did_you_mean(key, SWEEP_KEYS)}; "
                             f"valid: {', '.join(SWEEP_KEYS)}")
    scene = raw.get("scene")
    if not isinstance(scene, str):
        raise SceneError(f"scene = {scene!r} in sweep file '{path}' must be the scene file's path "
                         "(relative to the sweep file), e.g. scene = \"impact.toml\"")
    scene_path = (path.parent / scene).resolve()
    try:
        scene_text = read_text_file(scene_path, "scene file")
    except SceneError as exc:
        raise SceneError(f"scene = {scene!r} in sweep file '{path}': {exc}") from None
    fixed = _table(raw, "set", path)
    grid = []
    for name, values in _table(raw, "grid", path):
        name = _grid_key(name, path)
        grid.append((name, _grid_values(name, values, path)))
    if not grid:
        raise SceneError(f"sweep file '{path}' has no [grid]; add one, e.g. [grid] \"impact.speed\" = [0.2, 0.6]")
    for name, _ in grid:
        for key in linked_keys(name):
            if any(key == fixed_key for fixed_key, _ in fixed):
                raise SceneError(f"'{key}' is in both [set] and [grid] of sweep file '{path}'; keep one")
            others = [other for other, _ in grid if key in linked_keys(other)]
            if len(others) > 1:
                raise SceneError(f"'{key}' is in two [grid] keys of sweep file '{path}' "
                                 f"({' and '.join(repr(other) for other in others)}); keep one")
    for _, value in fixed:
        toml_text(value)
    return Sweep(source=path, scene=scene_path, scene_text=scene_text, fixed=tuple(fixed), grid=tuple(grid))


def run_id(index, width, overrides) -> str:
    """Stable across restarts: the grid position, plus a hash that tells runs of edited grids apart."""
    digest = hashlib.sha256("\n".join(overrides).encode()).hexdigest()[:8]
    return f"{index:0{width}d}-{digest}"


def expand_grid(sweep: Sweep) -> list:
    """The Cartesian product of the grid in file order, the last key varying fastest; a linked key is
    one axis whose values are spread over its dotted keys."""
    names = [name for name, _ in sweep.grid]
    combinations = list(itertools.product(*(values for _, values in sweep.grid)))
    width = max(4, len(str(len(combinations) - 1)))
    fixed = tuple(f"{key}={toml_text(value)}" for key, value in sweep.fixed)
    points = []
    for index, combination in enumerate(combinations):
        values = tuple(item for name, value in zip(names, combination)
                       for item in (zip(linked_keys(name), value) if "," in name else [(name, value)]))
        overrides = fixed + tuple(f"{key}={toml_text(value)}" for key, value in values)
        points.append(GridPoint(run_id(index, width, overrides), values, overrides))
    return points


def refused_points(sweep: Sweep, points) -> dict:
    """run id -> the scene loader's message, for the points it refuses; refuse the sweep if it refuses all.

    Every point carries every grid key, so a key the scene does not have makes every point fail.
    """
    refused = {}
    for point in points:
        try:
            load_scene(sweep.scene, point.overrides)
        except SceneError as exc:
            refused[point.run_id] = str(exc)
    if len(refused) == len(points):
        first = points[0]
        raise SceneError(f"no grid point of sweep file '{sweep.source}' is a valid scene, so nothing was run; "
                         f"the first ({first.label}) gives: {refused[first.run_id]}")
    return refused


def definition(sweep: Sweep, threads_per_run: int) -> dict:
    """What fixes the runs' results; stored in DIR so a restart can check it resumes the same sweep."""
    return {
        "scene": str(sweep.scene),
        "scene_sha256": hashlib.sha256(sweep.scene_text.encode()).hexdigest(),
        "set": [[key, value] for key, value in sweep.fixed],
        "grid": [[key, list(values)] for key, values in sweep.grid],
        "threads_per_run": threads_per_run,
    }


def check_out_folder(out_dir: Path):
    """Refuse an --out that is a file, or under a file, before anything is done."""
    for folder in (out_dir, *out_dir.parents):
        if folder.exists() and not folder.is_dir():
            where = "is a file" if folder == out_dir else f"is under '{folder}', which is a file"
            raise SceneError(f"--out '{out_dir}' {where}; give a folder for the sweep's results")
    if (out_dir / RUNS).is_symlink():
        raise SceneError(f"--out '{out_dir}': '{out_dir / RUNS}' is a symbolic link; a sweep writes and deletes "
                         f"only inside its own folder, so replace the link by a folder")
    check_writable_dir("--out", out_dir)


@contextlib.contextmanager
def locked(out_dir: Path):
    """Hold an exclusive lock on DIR/.lock (fcntl.flock) for the sweep; refuse if another sweep holds it.

    The lock belongs to the open file, so the kernel releases it when the holder exits, however it
    ends: a lock left by a killed sweep is simply taken over. The file keeps the last holder's pid."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    except OSError as exc:
        why = "is a symbolic link" if exc.errno == errno.ELOOP else f"cannot be opened: {exc.strerror}"
        raise SceneError(f"--out '{out_dir}': the lock file '{path}' {why}; remove it") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            text = os.pread(fd, 64, 0).decode(errors="replace").strip()
            holder = text if text.isdigit() else "unknown"      # the file is anyone's to write: quote no more
            raise SceneError(f"--out '{out_dir}' is in use by another sweep (pid {holder}, lock '{path}'); "
                             f"wait for it to end, or use another --out folder") from None
        except OSError as exc:
            raise SceneError(f"--out '{out_dir}': cannot lock '{path}' ({exc.strerror}); the folder's file system "
                             f"has no locks, so use a folder on a local disk") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def remove_run_dir(run_dir: Path):
    """Delete a run's folder without following links: a link is removed itself, never its target
    (shutil.rmtree removes links inside the folder as links)."""
    try:
        if run_dir.is_symlink() or (run_dir.exists() and not run_dir.is_dir()):
            run_dir.unlink()
        elif run_dir.exists():
            shutil.rmtree(run_dir)
    except OSError as exc:
        raise SceneError(f"cannot clean the unfinished run folder '{run_dir}' ({exc.strerror}); remove it by hand "
                         f"and start the sweep again") from None


def finished_result(run_dir: Path, run_id: str):
    """The RunResult of a run that finished (a real folder with a summary.json that is a JSON table,
    neither of them a link), else None."""
    summary_path = run_dir / SUMMARY
    if run_dir.is_symlink() or not run_dir.is_dir() or summary_path.is_symlink() or not summary_path.is_file():
        return None
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError, RecursionError):       # RecursionError: nested too deeply to be a summary
        return None
    return result_from_summary(summary)


def grid_grew(stored, wanted) -> bool:
    """True when the grid has the same keys in the same order and every stored value is still in it."""
    try:
        if [key for key, _ in stored] != [key for key, _ in wanted]:
            return False
        return all(all(value in new for value in old) for (_, old), (_, new) in zip(stored, wanted))
    except (TypeError, ValueError):
        return False


def reuse_runs(runs: Path, points):
    """After the grid gained values the grid positions, and so the run ids, move; a run is known by the
    hash of its overrides (the id's tail), so each folder of this sweep is renamed to its new id.
    Only real folders are renamed (never a link); a name already taken is left alone."""
    if not runs.is_dir():
        return
    by_digest = {}
    for folder in runs.iterdir():
        if folder.is_dir() and not folder.is_symlink() and "-" in folder.name:
            by_digest.setdefault(folder.name.rsplit("-", 1)[1], []).append(folder)
    for point in points:
        target = runs / point.run_id
        if os.path.lexists(target):
            continue
        for folder in by_digest.get(point.run_id.rsplit("-", 1)[1], []):
            if folder.name != point.run_id and folder.exists():
                folder.rename(target)
                break


def check_out_dir(out_dir: Path, wanted: dict):
    """Refuse to mix two sweeps' runs in one folder."""
    stored_path = out_dir / DEFINITION
    if not stored_path.exists():
        if (out_dir / RUNS).exists() or (out_dir / RESULTS).exists():
            raise SceneError(f"--out '{out_dir}' holds results but no {DEFINITION}, so it cannot be resumed; "
                             "use a new --out folder")
        return
    try:
        stored = json.loads(stored_path.read_text())
    except (OSError, ValueError, RecursionError) as exc:
        stored = exc
    if not isinstance(stored, dict):
        raise SceneError(f"--out '{out_dir}': its {DEFINITION} is damaged (not a JSON table), so it cannot be told "
                         f"whether this sweep made it; use a new --out folder, or delete '{out_dir}' to start over")
    # A JSON round trip makes tuples lists, as they are in the stored file.
    wanted = json.loads(json.dumps(wanted))
    changed = [key for key in wanted if stored.get(key) != wanted[key]]
    if changed == ["grid"] and grid_grew(stored["grid"], wanted["grid"]):
        return                  # values were added: the runs already made are reused (see reuse_runs)
    if changed:
        raise SceneError(f"--out '{out_dir}' holds a different sweep ({', '.join(changed)} changed); "
                         f"use a new --out folder, or delete '{out_dir}' to start over")


# ----------------------------------------------------------------------------- one run

@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs to run one grid point (plain data, so Dask can ship it)."""
    run_id: str
    scene: str
    overrides: tuple
    run_dir: str
    threads: int

    def command(self):
        # Built where the run happens: a cluster worker's Python need not be at this machine's path.
        command = [sys.executable, "-m", "taichi_dem.cli", "run", self.scene, "--out", self.run_dir,
                   "--threads", str(self.threads), "--quiet", "--overwrite"]
        for override in self.overrides:
            command += ["--set", override]
        return command


@dataclass(frozen=True)
class RunResult:
    status: str                 # "ok" or "failed"
    ejected_count: int | None = None
    stuck: bool | None = None
    rebound_speed: float | None = None
    wall_time_s: float | None = None
    error: str = ""
    decided: bool | None = None  # false: the run ended before its outcome was decided (outcome.undecided_reason)


def _is(value, *types):
    """None, or one of `types` (a bool is not taken for a number)."""
    return value is None or (isinstance(value, types) and not (isinstance(value, bool) and bool not in types))


def well_formed(summary) -> bool:
    """A summary.json with the types a run writes where the sweep reads it (anything else is damaged)."""
    if not isinstance(summary, dict) or not isinstance(summary.get("status"), str):
        return False
    outcome, trip = summary.get("outcome"), summary.get("trip")
    if not (_is(outcome, dict) and _is(trip, dict) and _is(summary.get("wall_time_s"), int, float)):
        return False
    outcome = outcome or {}
    incident = outcome.get("incident")
    return (_is(incident, dict) and _is(outcome.get("decided"), bool) and _is(outcome.get("ejected_count"), int)
            and _is((incident or {}).get("stuck"), bool) and _is((incident or {}).get("rebound_speed"), int, float)
            and _is((trip or {}).get("message"), str))


def result_from_summary(summary) -> RunResult | None:
    """The result a run's summary.json tells; None for a damaged one."""
    if not well_formed(summary):
        return None
    if summary.get("status") != "ok":
        trip = summary.get("trip") or {}
        return RunResult("failed", wall_time_s=summary.get("wall_time_s"),
                         error=trip.get("message") or f"run ended with status {summary.get('status')!r}")
    # Only scenes with an [impact] have an outcome.
    outcome = summary.get("outcome") or {}
    incident = outcome.get("incident") or {}
    return RunResult("ok", decided=outcome.get("decided"), ejected_count=outcome.get("ejected_count"),
                     stuck=incident.get("stuck"),
                     rebound_speed=incident.get("rebound_speed"), wall_time_s=summary.get("wall_time_s"))


def error_line(log_text: str) -> str | None:
    """The process's own last `error:` line, without the prefix; None if it wrote none."""
    errors = [line.strip() for line in log_text.splitlines() if line.strip().startswith("error:")]
    return errors[-1][len("error:"):].strip() if errors else None


def how_it_ended(returncode: int | None) -> str:
    if returncode is not None and returncode < 0:
        return f"killed by signal {signal.Signals(-returncode).name}"
    return f"exit status {returncode}"


def error_from_log(log_text: str, returncode: int | None, run_id: str) -> str:
    """The run's own last `error:` line, else what is known about how it ended."""
    line = error_line(log_text)
    if line is not None:
        return line
    missing = "" if returncode is not None and returncode < 0 else f" and no {SUMMARY}"
    return f"{how_it_ended(returncode)}{missing}; see {RUNS}/{run_id}/{RUN_LOG}"


def read_result(run_dir: Path, run_id: str, returncode: int | None = None) -> RunResult:
    """A finished run's result from its summary.json, or a failed one's error from its log."""
    summary_path = run_dir / SUMMARY
    if summary_path.exists():
        result = finished_result(run_dir, run_id)
        if result is not None:
            return result
        return RunResult("failed", error=f"{SUMMARY} is damaged (not a run summary); see {RUNS}/{run_id}/{RUN_LOG}")
    log_path = run_dir / RUN_LOG
    log_text = log_path.read_text(errors="replace") if log_path.exists() else ""
    return RunResult("failed", error=error_from_log(log_text, returncode, run_id))


def run_logged(command, log_path: Path, live=None) -> int:
    """Run a subprocess with its output in `log_path`; returns its exit status."""
    with open(log_path, "wb") as log:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=child_env())
        with live.watch(process) if live is not None else contextlib.nullcontext():
            return process.wait()


def execute_run(task: RunTask, live=None) -> RunResult:
    """Run one grid point as a `taichi-dem run` subprocess; on a Dask worker this is the task."""
    run_dir = Path(task.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    returncode = run_logged(task.command(), run_dir / RUN_LOG, live)
    return read_result(run_dir, task.run_id, returncode)


@dataclass(frozen=True)
class BedTask:
    """One distinct bed to prepare, from the scene and overrides of the first run that has it."""
    key: str                    # run/settle.bed_key
    scene: str
    overrides: tuple
    path: str                   # DIR/beds/<key>.npz; its log beside it, <key>.log
    threads: int

    def command(self):
        command = [sys.executable, "-m", "taichi_dem.cli", "prepare", self.scene, "--out", self.path,
                   "--threads", str(self.threads), "--quiet"]
        for override in self.overrides:
            command += ["--set", override]
        return command


def execute_prepare(task: BedTask, live=None) -> str:
    """Prepare one bed as a `taichi-dem prepare` subprocess; returns "" when its file was written, else
    the preparation's one-line error and where its log is."""
    log_path = Path(task.path).with_suffix(".log")
    returncode = run_logged(task.command(), log_path, live)
    if returncode == 0 and Path(task.path).is_file():
        return ""
    why = error_line(log_path.read_text(errors="replace")) or how_it_ended(returncode)
    return f"bed not prepared: {why}; see {BEDS}/{log_path.name}"


# ----------------------------------------------------------------------------- engines

class LiveProcesses:
    """The runs this sweep has started, so an interrupted sweep stops them instead of orphaning them."""

    def __init__(self):
        self.lock = threading.Lock()
        self.running = set()
        self.stopping = False

    @contextlib.contextmanager
    def watch(self, process):
        with self.lock:
            if self.stopping:
                process.terminate()
            self.running.add(process)
        try:
            yield
        finally:
            with self.lock:
                self.running.discard(process)

    def stop_all(self):
        with self.lock:
            self.stopping = True
            for process in self.running:
                process.terminate()


class LocalPool:
    """Runs as subprocesses on this machine, `workers` at a time."""

    def __init__(self, workers: int):
        self.executor = ThreadPoolExecutor(max_workers=workers)
        self.live = LiveProcesses()

    def results(self, tasks):
        """Yield (task, result) as runs finish."""
        return self.completed(execute_run, tasks)

    def completed(self, work, items):
        """Yield (item, work(item, live)) as the items finish, `workers` at a time."""
        futures = {self.executor.submit(work, item, self.live): item for item in items}
        for future in as_completed(futures):
            yield futures[future], future.result()

    def close(self):
        self.live.stop_all()
        self.executor.shutdown(wait=True, cancel_futures=True)


class DaskPool:
    """Runs as tasks on a Dask distributed cluster; each task runs the same subprocess on its worker.

    Start the workers with as many threads as runs they should hold at once (cores / threads per run).
    """

    def __init__(self, scheduler: str):
        scheme = check_scheduler_address(scheduler)
        try:
            import distributed
        except ImportError:
            raise SceneError(f"--scheduler {scheduler!r} needs Dask distributed, which is not installed; "
                             "pip install -e '.[cluster]' in the clone, or leave out --scheduler to run here") from None
        self.distributed = distributed
        self.address = scheduler
        security = dask_security(distributed, scheduler, scheme)
        try:
            self.client = distributed.Client(scheduler, **({"security": security} if security is not None else {}))
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise SceneError(f"--scheduler {scheduler!r}: cannot reach the Dask scheduler "
                             f"({' '.join(str(exc).split())}); check the address, or leave out --scheduler to run "
                             f"here") from None
        self.futures = {}
        self.lost = False           # the connection to the scheduler was lost
        quiet_dask_client_logs()

    def results(self, tasks):
        """Yield (task, result) as runs finish. A task the cluster could not run (its workers died
        running it, as many times as the scheduler's distributed.scheduler.allowed-failures allows,
        or it raised on the worker) is a failed run; a task the scheduler dropped (the connection to
        it was lost) stops the sweep."""
        # pure=False: a rerun of the same point must run again, not come from Dask's cache.
        self.futures = {self.client.submit(execute_run, task, pure=False): task for task in tasks}
        for future in self.distributed.as_completed(self.futures):
            task = self.futures[future]
            try:
                result = future.result()
            except CancelledError as exc:
                self.lost = True
                raise SceneError(f"--scheduler {self.address!r}: the Dask scheduler dropped the sweep's runs "
                                 f"({getattr(exc, 'reason', None) or _one_line(exc)}); the runs finished so far are "
                                 f"kept: run the same command again to resume (runs already started on the workers "
                                 f"go on there until the workers stop)") from None
            except Exception as exc:     # whatever the worker raised, shipped back by Dask
                result = RunResult("failed", error=f"on the Dask cluster: {type(exc).__name__}: {_one_line(exc)}")
            yield task, result

    def close(self):
        # Runs already started on a worker finish there; their folders are cleaned on the next start.
        if not self.lost:
            self.client.cancel(list(self.futures))
        self.client.close()


def quiet_dask_client_logs():
    """The Dask client logs a lost scheduler as errors with tracebacks on stderr before the sweep learns
    of it; the sweep reports every failure itself in one line (and the scheduler's and workers' own
    logs keep the details), so the client's loggers in this process say nothing below CRITICAL."""
    names = ["distributed", *(name for name in logging.root.manager.loggerDict if name.startswith("distributed."))]
    for name in names:
        logging.getLogger(name).setLevel(logging.CRITICAL)


def _one_line(exc) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def check_scheduler_address(address: str) -> str:
    """Refuse a malformed Dask address (SCHEME://HOST:PORT; no scheme means tcp); returns the scheme."""
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    if scheme not in DASK_SCHEMES:
        raise SceneError(f"--scheduler {address!r}: unknown scheme {scheme!r}{did_you_mean(scheme, DASK_SCHEMES)}; "
                         f"give SCHEME://HOST:PORT with SCHEME one of {', '.join(DASK_SCHEMES)}")
    host, colon, port = rest.rpartition(":")
    if not colon or not host.strip("[]") or not port.isdigit() or not 0 < int(port) < 65536 or "/" in host:
        raise SceneError(f"--scheduler {address!r} is not a Dask address; give SCHEME://HOST:PORT, "
                         f"e.g. tcp://10.0.0.5:8786 or tls://scheduler.example:8786")
    return scheme


TLS_ENV = ("DASK_DISTRIBUTED__COMM__TLS__CA_FILE", "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT",
           "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY")


def dask_security(distributed, address: str, scheme: str):
    """Dask's security settings from its own configuration (distributed.comm.tls.*, which the
    DASK_DISTRIBUTED__COMM__TLS__* variables set); a tls:// scheduler needs a CA and a client
    certificate there. None where the installed Dask has no Security (a stand-in)."""
    security_class = getattr(distributed, "Security", None)
    if security_class is None:
        return None
    try:
        security = security_class()
    except (OSError, ValueError, TypeError) as exc:
        raise SceneError(f"--scheduler {address!r}: Dask's TLS settings are not usable ({exc}); check "
                         f"{', '.join(TLS_ENV)}") from None
    if scheme == "tls" and not (security.tls_ca_file and security.tls_client_cert):
        raise SceneError(f"--scheduler {address!r} is a TLS address but Dask has no certificates configured; set "
                         f"{', '.join(TLS_ENV)} (or distributed.comm.tls in Dask's configuration)")
    return security


@contextlib.contextmanager
def sigterm_as_interrupt():
    """SIGTERM stops the sweep like Ctrl-C does, so the pool's clean-up runs and stops its runs."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# ----------------------------------------------------------------------------- results

def safe_text(text: str) -> str:
    """A text cell a spreadsheet will not run: one starting like a formula gets a leading quote."""
    return "'" + text if text.startswith(FORMULA_STARTS) else text


def grid_cell(value) -> str:
    # Numbers (also negative ones) and arrays are TOML text, read as values; only strings can be formulas.
    return safe_text(value) if isinstance(value, str) else toml_text(value)


def result_cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return safe_text(value)
    return str(value)


def results_csv(grid_keys, points, results: dict) -> str:
    """The results table: the finished runs (those in `results`) in grid order."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*grid_keys, *RESULT_COLUMNS])
    for point in points:
        result = results.get(point.run_id)
        if result is None:
            continue
        writer.writerow([*(grid_cell(value) for _, value in point.values), point.run_id, result.status,
                         *(result_cell(getattr(result, column)) for column in RESULT_COLUMNS[2:])])
    return buffer.getvalue()


class SweepProgress:
    """One line on stderr over the runs: a bar, runs finished of all, failures, time left."""

    def __init__(self, total: int, known: dict, enabled: bool):
        self.total = max(total, 1)
        self.done_at_start = len(known)
        self.done = len(known)
        self.failed = sum(result.status != "ok" for result in known.values())
        self.enabled = enabled
        self.start = time.perf_counter()
        self.draw()

    def advance(self, result: RunResult):
        self.done += 1
        self.failed += result.status != "ok"
        self.draw()

    def draw(self):
        if not self.enabled:
            return
        share = self.done / self.total
        elapsed = time.perf_counter() - self.start
        ran = self.done - self.done_at_start
        left = f", ~{elapsed / ran * (self.total - self.done):.0f} s left" if ran else ""
        sys.stderr.write(f"\rsweep [{'#' * int(share * 24):<24}] {self.done}/{self.total} runs, "
                         f"{self.failed} failed, {elapsed:.0f} s{left} ")
        sys.stderr.flush()

    def close(self):
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


# ----------------------------------------------------------------------------- the command

def run_sweep(sweep: Sweep, points, refused: dict, out_dir: Path, pool, *, threads: int, progress: bool,
              bed_workers: int = 1):
    """Run the grid points not finished yet, after preparing their beds `bed_workers` at a time;
    returns {run id: RunResult} for every point."""
    write_sweep_file(out_dir / DEFINITION, json.dumps(definition(sweep, threads), indent=2) + "\n")
    results, pending = {}, []
    runs = out_dir.resolve() / RUNS      # DIR itself may be a link; nothing below it is followed
    reuse_runs(runs, points)
    for point in points:
        run_dir = runs / point.run_id
        finished = None if point.run_id in refused else finished_result(run_dir, point.run_id)
        if point.run_id in refused:
            results[point.run_id] = RunResult("failed", error=refused[point.run_id])
        elif finished is not None:
            results[point.run_id] = finished
        else:
            # Started by an interrupted sweep, or failed (or a link): its files may be partial, so start afresh.
            remove_run_dir(run_dir)
            pending.append(RunTask(point.run_id, str(sweep.scene), point.overrides, str(run_dir), threads))
    pending, bed_failures = prepare_beds(pending, out_dir, threads, bed_workers, progress)
    results.update(bed_failures)
    grid_keys = sweep.keys
    write_sweep_file(out_dir / RESULTS, results_csv(grid_keys, points, results))
    bar = SweepProgress(len(points), results, enabled=progress)
    for task, result in pool.results(pending):
        results[task.run_id] = result
        write_sweep_file(out_dir / RESULTS, results_csv(grid_keys, points, results))
        bar.advance(result)
    bar.close()
    return results


def write_sweep_file(path: Path, text: str):
    """sweep.json or results.csv, atomically; a full disk or a folder gone read-only stops the sweep with
    one line (the finished runs stay in DIR/runs, and a rerun of the same command resumes)."""
    try:
        atomic_write_text(path, text)
    except OSError as exc:
        raise SceneError(f"cannot write '{path}' ({exc.strerror or exc}); the runs finished so far are kept in "
                         f"'{path.parent / RUNS}': make room, then run the same command again to resume") from None


def prepare_beds(pending, out_dir: Path, threads: int, workers: int, progress: bool):
    """Prepare each distinct bed of the pending runs once, into DIR/beds/<key>.npz (key: a hash of
    the bed, materials, effects and preparation), up to `workers` at a time on this machine, and point
    its runs at it (`bed.prepared`). A bed prepared by an earlier (interrupted) sweep is reused.
    Returns (the tasks to run, {run id: failed RunResult}): the runs of a bed whose preparation failed
    are not run but failed with its error, so a later sweep tries that bed again."""
    from ..run.settle import bed_key
    from ..scene.parse import load_scene, loaded_preparation

    beds = out_dir.resolve() / BEDS
    keys, to_prepare = {}, {}
    for task in pending:
        try:
            scene = load_scene(task.scene, task.overrides)
        except SceneError:
            continue                    # the run reports the error
        if not loaded_preparation(scene):
            continue
        key = keys[task.run_id] = bed_key(scene)
        path = beds / f"{key}.npz"
        if not path.is_file() and key not in to_prepare:
            to_prepare[key] = BedTask(key, task.scene, task.overrides, str(path), threads)
            if progress:
                sys.stderr.write(f"preparing bed {key} (for run {task.run_id})\n")
    errors = {}
    if to_prepare:
        beds.mkdir(parents=True, exist_ok=True)
        with contextlib.closing(LocalPool(min(workers, len(to_prepare)))) as preparer:
            for bed, error in preparer.completed(execute_prepare, to_prepare.values()):
                if error:
                    errors[bed.key] = error
    tasks, failed = [], {}
    for task in pending:
        key = keys.get(task.run_id)
        if key in errors:
            failed[task.run_id] = RunResult("failed", error=errors[key])
        elif key is not None:
            prepared = f"bed.prepared={toml_text(str(beds / f'{key}.npz'))}"
            tasks.append(replace(task, overrides=tuple(task.overrides) + (prepared,)))
        else:
            tasks.append(task)
    return tasks, failed


def _positive(name, value):
    if value < 1:
        raise SceneError(f"{name} = {value} must be at least 1")
    return value


def cmd_sweep(args):
    threads = _positive("--threads-per-run", args.threads_per_run)
    sweep = load_sweep(args.sweep)
    points = expand_grid(sweep)
    refused = refused_points(sweep, points)
    out_dir = Path(args.out) if args.out else Path("results") / sweep.source.stem
    check_out_folder(out_dir)
    check_out_dir(out_dir, definition(sweep, threads))
    default_workers = max(1, (os.cpu_count() or 1) // threads)
    workers = _positive("--workers", args.workers if args.workers is not None else default_workers)
    pool = DaskPool(args.scheduler) if args.scheduler else LocalPool(workers)
    with contextlib.closing(pool), locked(out_dir), sigterm_as_interrupt():
        check_out_dir(out_dir, definition(sweep, threads))     # again, now that no other sweep can write it
        results = run_sweep(sweep, points, refused, out_dir, pool, threads=threads, progress=not args.quiet,
                            bed_workers=workers)
    failed = sum(result.status != "ok" for result in results.values())
    print(f"{len(points)} runs: {len(points) - failed} ok, {failed} failed; results in {out_dir / RESULTS}")
    if failed:
        # after the complete results.csv: exit 1 so that scripts and schedulers notice
        print(f"error: {failed} of {len(points)} runs failed; their errors are in the error column of "
              f"{out_dir / RESULTS} (and runs/<run id>/run.log)", file=sys.stderr)
        return 1
    return 0


def add_parser(sub):
    sweep = sub.add_parser("sweep", help="run a scene over a grid of overrides (resumable)",
                           description=__doc__.splitlines()[0])
    sweep.add_argument("sweep", metavar="SWEEP.toml")
    sweep.add_argument("--out", help="output folder (default: results/<sweep stem>); rerun into it to resume")
    sweep.add_argument("--workers", type=int, default=None,
                       help="runs (and beds being prepared) at once on this machine (default: cores / threads "
                            "per run)")
    sweep.add_argument("--threads-per-run", type=int, default=1,
                       help="CPU threads of each run, fixed so results do not depend on scheduling (default 1)")
    sweep.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                       help="run on a trusted Dask distributed cluster (pip install -e '.[cluster]' in the clone); "
                            "tls://HOST:PORT takes its certificates from Dask's configuration")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=cmd_sweep)
