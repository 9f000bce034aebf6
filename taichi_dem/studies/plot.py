"""`taichi-dem plot`: the paper's figures from results (matplotlib, Agg).

    taichi-dem plot fig5 RUN_DIR [RUN_DIR ...] --out fig5.png [--label TEXT ...]
        vertical displacement of the incident against time (paper Fig. 5), one curve per run
    taichi-dem plot fig10 SWEEP_DIR --out fig10.png
        number ejected against impact speed (paper Fig. 10): mean and spread per speed over the
        sweep's other keys, over the experimental bands (mean +- SD of the speed per count); prints
        its numbers as a Markdown table (runs, mean (SD), range, incident stayed, undecided)
    taichi-dem plot sweep SWEEP_DIR --x bed.porosity [--y ejected_count] [--group KEY ...] --out sweep.png
        any results column against any grid key, mean +- SD over the other keys, one curve per
        combination of the values of the --group keys (--group may be given several times); prints
        the plotted numbers as a Markdown table
    taichi-dem plot energy RUN_DIR [--out RUN_DIR/energy.png]
        the thermo series energy.csv: energy parts and the drift against time

Every figure: --out .png (raster, --dpi, default 150), .pdf or .svg (vector, for papers).
"""

import csv
import json
import math
from collections import defaultdict
from pathlib import Path

from ..errors import SceneError
from ..io.output import atomic_write_with, write_output_file

# Paper Fig. 9a-d: number ejected (the rebounding incident counts as one) and the impact speed
# (m/s, mean and SD) at which it was observed.
EXPERIMENT_BANDS = ((0, 0.24, 0.07), (1, 0.52, 0.22), (2, 1.27, 0.23), (3, 1.73, 0.17))


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


DEFAULT_DPI = 150


def _save(fig, path, dpi=DEFAULT_DPI):
    import matplotlib.pyplot as plt

    try:
        write_output_file("--out", path, lambda out: atomic_write_with(
            out, lambda tmp: fig.savefig(tmp, dpi=dpi, bbox_inches="tight")))
    finally:
        plt.close(fig)


def read_table(path, what, fix="run it again", required=()):
    """The rows of a CSV file the tool wrote, as dicts; a file that is not UTF-8, not CSV, lacks one of
    the `required` columns, or has a row with more or fewer cells than its header (truncated, edited,
    damaged) is a one-line SceneError."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows = list(reader)
    except (OSError, ValueError, csv.Error) as exc:
        raise SceneError(f"'{path}' is not a readable {what} ({' '.join(str(exc).split())}); {fix}") from None
    if not header:
        raise SceneError(f"'{path}' is not a readable {what} (it is empty); {fix}")
    missing = [column for column in required if column not in header]
    if missing:
        raise SceneError(f"'{path}' is not a {what} of taichi-dem (no column {', '.join(missing)}); {fix}")
    for number, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise SceneError(f"'{path}' is not a readable {what} (line {number} has {len(row)} cells, the header "
                             f"{len(header)}: truncated or damaged); {fix}")
    return [dict(zip(header, row)) for row in rows]


FIGURE_SUFFIXES = (".png", ".pdf", ".svg")

# Units of scene keys and results columns, for axis labels (a key not listed gets none).
UNITS = {
    "impact.speed": "m/s", "impact.diameter": "m", "impact.offset": "m", "impact.height": "m", "impact.angle": "°",
    "bed.diameter": "m", "bed.mean": "m", "bed.std": "m", "bed.porosity": "", "bed.n": "", "bed.seed": "",
    "bed.settle_quiet_speed": "m/s", "bed.settle_max_time": "s", "bed.settle_damping": "1/s",
    "simulation.dt": "s", "simulation.end_time": "s", "simulation.skin": "m",
    "density": "kg/m³", "youngs_modulus": "Pa", "poisson_ratio": "", "yield_stress": "Pa",
    "surface_energy": "J/m²", "friction": "", "rolling_friction": "",
    "ejected_count": "", "stuck": "", "rebound_speed": "m/s", "wall_time_s": "s",
}
COUNT_COLUMNS = ("ejected_count", "stuck", "bed.n", "bed.nx", "bed.ny", "bed.nz", "bed.seed")


def axis_label(key):
    """`key (unit)`: materials.NAME.PROPERTY by its property; a dimensionless key as it is."""
    unit = UNITS.get(key, UNITS.get(key.rsplit(".", 1)[-1]) if key.startswith("materials.") else None)
    return f"{key} ({unit})" if unit else key


def _integer_ticks(axis):
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True))


def read_results(sweep_dir):
    from .sweep import RESULTS

    path = Path(sweep_dir) / RESULTS
    if not path.is_file():
        raise SceneError(f"{str(sweep_dir)!r} has no results.csv; run taichi-dem sweep first")
    # the columns every sweep has written (a table of an older version lacks some of the others)
    return read_table(path, "results table", "run the sweep again to rewrite it", required=("run_id", "status"))


def _number(row, key, flag):
    """A results cell as a number; a missing column or a non-number is a one-line error."""
    if key not in row:
        raise SceneError(f"{flag} {key!r} is not a column of results.csv; columns: {', '.join(row)}")
    try:
        value = float(row[key])
    except (TypeError, ValueError):
        value = math.nan
    if not math.isfinite(value):
        raise SceneError(f"{flag} {key!r}: results.csv holds {row[key]!r} in run {row.get('run_id')}, not a "
                         f"finite number; plot a numeric column") from None
    return value


def read_summary(run_dir):
    path = Path(run_dir) / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except FileNotFoundError:
        raise SceneError(f"{str(run_dir)!r} has no summary.json; give run folders of a finished taichi-dem run") \
            from None
    except (OSError, ValueError, RecursionError) as exc:
        raise SceneError(f"'{path}' is not readable JSON ({' '.join(str(exc).split())}); run it again") from None
    from .sweep import well_formed

    if not well_formed(summary):
        raise SceneError(f"'{path}' is not a run summary (not a JSON table with a run's keys); run it again")
    return summary


def mean_sd(values):
    """The mean and the (population) standard deviation of a non-empty list."""
    mean = sum(values) / len(values)
    return mean, (sum((v - mean) ** 2 for v in values) / len(values)) ** 0.5


def speed_table(rows, speed_key="impact.speed"):
    """(speed, mean ejected, SD, min, max, n runs) per speed, from ok rows."""
    groups = defaultdict(list)
    for row in rows:
        if row.get("status") == "ok" and row.get("ejected_count") not in (None, ""):
            groups[_number(row, speed_key, "--speed-key")].append(int(_number(row, "ejected_count", "column")))
    return [(speed, *mean_sd(groups[speed]), min(groups[speed]), max(groups[speed]), len(groups[speed]))
            for speed in sorted(groups)]


def plot_fig5(run_dirs, out, labels=None, dpi=DEFAULT_DPI):
    plt = _figure()
    labels = list(labels or [])
    if labels and len(labels) != len(run_dirs):
        raise SceneError(f"--label is given {len(labels)} times for {len(run_dirs)} run folders; give one per run "
                         f"folder, in the same order")
    fig, ax = plt.subplots(figsize=(6, 4))
    for k, run_dir in enumerate(run_dirs):
        path = Path(run_dir) / "tracks.csv"
        if not path.is_file():
            raise SceneError(f"{str(run_dir)!r} has no tracks.csv; give run folders of taichi-dem run")
        summary = read_summary(run_dir)
        rows = [r for r in read_table(path, "tracks table", required=("time", "name", "z", "vz"))
                if r["name"] == "incident"]
        try:
            z0 = float(rows[0]["z"]) if rows else 0.0
            t = [float(r["time"]) * 1e6 for r in rows]
            dz = [(float(r["z"]) - z0) * 1e6 for r in rows]
            speed = abs(float(rows[0]["vz"])) if rows else 0.0
        except ValueError as exc:
            raise SceneError(f"'{path}' is not a readable tracks table ({' '.join(str(exc).split())}); "
                             f"run it again") from None
        if not rows:
            raise SceneError(f"{str(run_dir)!r} tracks no particle named 'incident'")
        outcome = summary.get("outcome") or {}
        stuck = (outcome.get("incident") or {}).get("stuck")
        verdict = "" if stuck is None else " (rebounds)" if not stuck else " (sticks)" if outcome.get("decided") \
            else " (undecided at end)"
        label = labels[k] if labels else f"{speed:.2g} m/s{verdict}"
        ax.plot(t, dz, label=label)
    ax.set_xlabel("time (µs)")
    ax.set_ylabel("vertical displacement of the incident (µm)")
    handles, names = ax.get_legend_handles_labels()
    if len(set(names)) < len(names) and not labels:
        ax.legend([f"{n} — {Path(d).name}" for n, d in zip(names, run_dirs)])    # same speed: tell them apart
    else:
        ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, out, dpi)


def fig10_table(rows, speed_key="impact.speed", table=None):
    """The numbers behind plot fig10, as Markdown: per speed the finished runs, ejected mean (SD) and
    range, how often the incident stayed, and how many runs were still undecided at end_time.
    `table`: speed_table(rows, speed_key), when the caller has it already."""
    stuck, undecided = defaultdict(int), defaultdict(int)
    for row in rows:
        if row.get("status") == "ok" and row.get("ejected_count") not in (None, ""):
            speed = _number(row, speed_key, "--speed-key")
            stuck[speed] += row.get("stuck") == "true"
            undecided[speed] += row.get("decided") == "false"
    lines = ["| speed (m/s) | runs | ejected, mean (SD) | min-max | incident stayed | undecided at end_time |",
             "|---|---|---|---|---|---|"]
    for speed, mean, sd, low, high, n in table if table is not None else speed_table(rows, speed_key):
        lines.append(f"| {speed:g} | {n} | {mean:.2f} ({sd:.2f}) | {low}-{high} | {stuck[speed]}/{n} | "
                     f"{undecided[speed]}/{n} |")
    return "\n".join(lines)


def plot_fig10(sweep_dir, out, speed_key="impact.speed", dpi=DEFAULT_DPI):
    """The figure; returns its table (fig10_table)."""
    plt = _figure()
    rows = read_results(sweep_dir)
    table = speed_table(rows, speed_key)
    fig, ax = plt.subplots(figsize=(6, 4))
    for count, mean, sd in EXPERIMENT_BANDS:
        ax.errorbar([mean], [count], xerr=[sd], fmt="s", color="gray", capsize=4,
                    label="experiment (Fig. 9)" if count == 0 else None)
    if table:
        speeds = [r[0] for r in table]
        ax.errorbar(speeds, [r[1] for r in table], yerr=[r[2] for r in table], fmt="o-", capsize=3,
                    label="simulation (mean ± SD over runs: bed seeds x landing points)")
    ax.set_xlabel("impact speed (m/s)")
    ax.set_ylabel("particles ejected (incident included)")
    _integer_ticks(ax.yaxis)
    ax.legend(loc="upper left", fontsize="small")
    ax.grid(alpha=0.3)
    _save(fig, out, dpi)
    return fig10_table(rows, speed_key, table)


def _value_order(text):
    """Sort key of a results cell: numbers by value, before any text."""
    try:
        return (0, float(text), "")
    except ValueError:
        return (1, 0.0, text)


def plot_sweep(sweep_dir, out, x, y="ejected_count", group=(), dpi=DEFAULT_DPI):
    """`y` against `x`, mean +- SD over the runs at each x; one curve per combination of the values of
    the `group` keys. Returns the plotted numbers as a Markdown table (one row per curve and x)."""
    plt = _figure()
    group = (group,) if isinstance(group, str) else tuple(group or ())
    everything = read_results(sweep_dir)
    columns = list(everything[0]) if everything else []
    for flag, key in (("--x", x), ("--y", y), *(("--group", key) for key in group)):
        if key not in columns:
            raise SceneError(f"{flag} {key!r} is not a column of results.csv; choose from {', '.join(columns)}")
    for key in group:
        if group.count(key) > 1:
            raise SceneError(f"--group {key!r} is given twice; give each key once")
    rows = [r for r in everything if r.get("status") == "ok"]
    if not any(r.get(y) not in (None, "") for r in rows):
        raise SceneError(f"--y {y!r} is empty in every finished run of results.csv; choose a column with values: "
                         f"{', '.join(c for c in columns if any(r.get(c) not in (None, '') for r in rows))}")
    curves = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r.get(y) in (None, ""):
            continue
        value = _number(r, y, "--y") if r[y] not in ("true", "false") else float(r[y] == "true")
        curves[tuple(r[key] for key in group)][_number(r, x, "--x")].append(value)
    fig, ax = plt.subplots(figsize=(6, 4))
    table = [f"| {' | '.join(group)}{' | ' if group else ''}{x} | runs | {y}, mean (SD) |",
             "|" + "---|" * (len(group) + 3)]
    for combination in sorted(curves, key=lambda values: [_value_order(v) for v in values]):
        points = curves[combination]
        xs = sorted(points)
        means, sds = zip(*(mean_sd(points[v]) for v in xs))
        label = ", ".join(f"{key} = {value}" for key, value in zip(group, combination))
        ax.errorbar(xs, means, yerr=sds, fmt="o-", capsize=3, label=label or None)
        for v, mean, sd in zip(xs, means, sds):
            table.append(f"| {' | '.join(combination)}{' | ' if group else ''}{v:g} | {len(points[v])} | "
                         f"{mean:.3g} ({sd:.3g}) |")
    ax.set_xlabel(axis_label(x))
    unit = UNITS.get(y)
    ax.set_ylabel(f"{y}, mean ± SD over runs" + (f" ({unit})" if unit else ""))
    if y in COUNT_COLUMNS:
        _integer_ticks(ax.yaxis)
    if x in COUNT_COLUMNS:
        _integer_ticks(ax.xaxis)
    if group:
        ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, out, dpi)
    return "\n".join(table)


ENERGY_CURVES = ("kinetic", "rotational", "elastic", "adhesion", "dissipated")


def plot_energy(run_dir, out, dpi=DEFAULT_DPI):
    """energy.csv: the energy parts (gravity as its change since t = 0) and the drift against time."""
    import numpy as np

    path = Path(run_dir) / "energy.csv"
    if not path.is_file():
        raise SceneError(f"{str(run_dir)!r} has no energy.csv; give the folder of a taichi-dem run with "
                         f"output.thermo_every above 0")
    rows = read_table(path, "thermo table", required=("time", "gravity", "drift", *ENERGY_CURVES))
    try:
        data = {key: np.array([float(r[key]) for r in rows]) for key in ("time", "gravity", "drift", *ENERGY_CURVES)}
    except ValueError as exc:
        raise SceneError(f"'{path}' is not a readable thermo table ({' '.join(str(exc).split())}); "
                         f"run it again") from None
    if not rows:
        raise SceneError(f"'{path}' has no rows; run it again")
    plt = _figure()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 5.5), sharex=True, gridspec_kw={"height_ratios": (3, 1)})
    t = data["time"] * 1e6
    for key in ENERGY_CURVES:
        if np.any(data[key] != 0.0):
            top.plot(t, data[key], marker="." if len(t) < 60 else None, label=key)
    gravity = data["gravity"] - data["gravity"][0]
    if np.any(gravity != 0.0):
        top.plot(t, gravity, label="gravity (change since t = 0)")
    top.set_ylabel("energy (J)")
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    bottom.plot(t, data["drift"], color="k")
    bottom.set_ylabel("drift")
    bottom.set_xlabel("time (µs)")
    bottom.grid(alpha=0.3)
    _save(fig, out, dpi)


def cmd_plot(args):
    from ..io.output import check_output_file

    out = args.out
    if out is None:                 # plot energy: beside the series
        out = str(Path(args.run_dir) / "energy.png")
    check_output_file("--out", out, FIGURE_SUFFIXES)
    if args.dpi is not None and args.dpi <= 0:
        raise SceneError(f"--dpi {args.dpi} must be positive (dots per inch of a .png; e.g. 300 for print)")
    dpi = args.dpi or DEFAULT_DPI
    if args.figure == "fig5":
        plot_fig5(args.run_dirs, out, args.label, dpi)
    elif args.figure == "fig10":
        print(plot_fig10(args.sweep_dir, out, args.speed_key, dpi))
    elif args.figure == "sweep":
        print(plot_sweep(args.sweep_dir, out, args.x, args.y, args.group, dpi))
    else:
        plot_energy(args.run_dir, out, dpi)
    print(f"wrote {out}")
    return 0


def add_parser(sub):
    p = sub.add_parser("plot", help="figures: fig5 (runs), fig10 and sweep (sweep results), energy (a run)",
                       description="Figures from results; --out .png (raster), .pdf or .svg (vector).")
    kinds = p.add_subparsers(dest="figure", required=True, metavar="{fig5,fig10,sweep,energy}")

    def figure(name, help_text):
        k = kinds.add_parser(name, help=help_text, description=help_text)
        k.add_argument("--dpi", type=float, default=None,
                       help=f"dots per inch of a .png (default {DEFAULT_DPI}; .pdf/.svg are vector)")
        k.set_defaults(func=cmd_plot)
        return k

    k = figure("fig5", "incident's vertical displacement (µm) against time (µs), one curve per run (paper Fig. 5)")
    k.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="folders of taichi-dem run")
    k.add_argument("--out", required=True, help="figure file: .png, .pdf or .svg")
    k.add_argument("--label", action="append", metavar="TEXT",
                   help="legend label of each run, in order (repeat once per RUN_DIR; default: speed and outcome)")
    k = figure("fig10", "particles ejected against impact speed (m/s) with the experimental bands (paper Fig. 10)")
    k.add_argument("sweep_dir", metavar="SWEEP_DIR", help="folder of taichi-dem sweep (its results.csv)")
    k.add_argument("--out", required=True, help="figure file: .png, .pdf or .svg")
    k.add_argument("--speed-key", default="impact.speed", help="grid key of the speed, in m/s (default impact.speed)")
    k = figure("sweep", "a results column (mean ± SD over runs) against a grid key, with units")
    k.add_argument("sweep_dir", metavar="SWEEP_DIR", help="folder of taichi-dem sweep (its results.csv)")
    k.add_argument("--out", required=True, help="figure file: .png, .pdf or .svg")
    k.add_argument("--x", required=True, metavar="KEY", help="grid key for the x axis, e.g. bed.porosity")
    k.add_argument("--y", default="ejected_count", metavar="COLUMN",
                   help="results column: ejected_count (default), stuck, rebound_speed (m/s), wall_time_s (s)")
    k.add_argument("--group", metavar="KEY", action="append", default=[],
                   help="grid key: one curve per value; give it several times for one curve per combination")
    k = figure("energy", "a run's thermo series energy.csv: energy parts (J) and drift against time (µs)")
    k.add_argument("run_dir", metavar="RUN_DIR", help="folder of taichi-dem run")
    k.add_argument("--out", default=None, help="figure file: .png, .pdf or .svg (default RUN_DIR/energy.png)")
