"""`taichi-dem accuracy`: what each time step, integrator and precision costs and how wrong it is.

    taichi-dem accuracy SCENE.toml [--dt LIST] [--integrators LIST] [--precision f64,f32]
                        [--json] [--out DIR] [--plot PNG] [--threads N] [--set section.key=value ...]

Every combination runs as its own `taichi-dem run` process (the precision is fixed per process),
with a fixed thread count so that wall times compare. Each run is measured on one particle (named
"incident", else the first named one) and compared with a reference:
- a binary impact (`reference.binary_impact`) has closed forms: Hertz delta_max and t_c (e = 1),
  Thornton's (1997) restitution, or the constant-adhesion energy balance (docs/physics.md 1.1, 2.5, 3.4);
- any other scene is compared with its most accurate run: the smallest dt with velocity_verlet in
  f64 (else the smallest dt of any run).
Errors are signed and relative, (run - reference) / reference, except energy drift, which is the
run's own (E + dissipated - E_0) / energy scale (an exact integrator has none). The headline
`error` is the rebound-speed error where the reference rebounds, else the max-overlap error.

No combination is refused: each run gets simulation.allow_unstable = true (a dt above the
stability bound runs) and guards.energy_rise = 10 (forward Euler's energy gain at coarse dt is the
error being measured, not a reason to stop); --set can override both. The other guards stay on:
a run they stop is reported with tripped = true.

Wall times: `wall_time_s` is the run's own (scene set-up, kernel compile or cache load, stepping),
`step_time_s` the stepping alone; the figure plots stepping time, the cost that grows with the
number of steps.
"""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

from ..errors import SceneError
from ..io.output import atomic_write_bytes, check_output_file, check_writable_dir, write_output_file
from .lifeline import child_env
from .reference import binary_impact, measured_index
from ..scene import INTEGRATORS, PRECISIONS, load_scene

STUDY_DEFAULTS = ("simulation.allow_unstable=true", "guards.energy_rise=10")
PAPER_SETTING = ("explicit_euler", 1e-12)     # the paper's integrator (eq. 1-2) and dt, s
QUANTITIES = ("rebound_speed", "restitution", "max_overlap", "contact_duration")
RUN_OK, RUN_TRIPPED = 0, 3          # exit codes of `taichi-dem run`


# ----------------------------------------------------------------------------- flags

def _split(text):
    return [item.strip() for item in text.split(",") if item.strip()]


def _unique(items):
    return list(dict.fromkeys(items))


def parse_dts(text):
    """'1e-12,1e-9,auto' -> [1e-12, 1e-9, 'auto']; each a positive finite time step in s, or 'auto'."""
    dts = []
    for item in _split(text):
        if item == "auto":
            dts.append(item)
            continue
        try:
            value = float(item)
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or value <= 0.0:
            raise SceneError(f"--dt {item!r} is not a time step; give positive values in s or auto, "
                             f"comma-separated (e.g. --dt 1e-12,1e-9,auto)")
        dts.append(value)
    if not dts:
        raise SceneError(f"--dt {text!r} lists no time step; e.g. --dt 1e-12,1e-9,auto")
    return _unique(dts)


def parse_choices(text, flag, valid):
    items = _split(text)
    for item in items:
        if item not in valid:
            raise SceneError(f"{flag} {item!r} is not valid; valid: {', '.join(valid)}")
    if not items:
        raise SceneError(f"{flag} {text!r} lists nothing; valid: {', '.join(valid)}")
    return _unique(items)


def dt_label(dt):
    return dt if dt == "auto" else f"{dt:g}"


# ----------------------------------------------------------------------------- one run

def _run_env():
    env = child_env()
    env.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    return env


def run_one(scene_path, overrides, integrator, precision, dt, out_dir, threads):
    """Run one combination in its own process; return (status, summary or None, message)."""
    sets = [*STUDY_DEFAULTS, *overrides, f"simulation.integrator={json.dumps(integrator)}",
            f"simulation.precision={json.dumps(precision)}",
            f"simulation.dt={json.dumps(dt) if dt == 'auto' else repr(dt)}"]
    command = [sys.executable, "-m", "taichi_dem.cli", "run", str(scene_path), "--out", str(out_dir),
               "--json", "--quiet", "--threads", str(threads), "--overwrite"]     # the study's own folders
    for item in sets:
        command += ["--set", item]
    done = subprocess.run(command, capture_output=True, text=True, env=_run_env())
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    message = errors[-1][len("error:"):].strip() if errors else done.stderr.strip()[-300:]
    if done.returncode == SceneError.exit_code:
        raise SceneError(f"{integrator} {precision} dt={dt_label(dt)}: {message}")
    summary_path = Path(out_dir) / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    if done.returncode == RUN_OK:
        return "ok", summary, ""
    if done.returncode == RUN_TRIPPED:
        return "tripped", summary, message
    return "failed", summary, message


# ----------------------------------------------------------------------------- measurements

def _dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def _norm(a):
    return math.sqrt(_dot(a, a))


def _partner_velocity(scene, impact, summary, incident_velocity):
    """Final velocity of the partner: zero if fixed or a wall, tracked if named, else from momentum."""
    if impact.partner is None:
        return (0.0, 0.0, 0.0)
    partner = scene.particles[impact.partner]
    if partner.fixed:
        return (0.0, 0.0, 0.0)
    if partner.name is not None and partner.name in summary.get("tracked", {}):
        return tuple(summary["tracked"][partner.name]["final_velocity"])
    # No external force on the pair (gravity negligible): m_i dv_i = -m_p dv_p.
    incident = scene.particles[impact.incident]
    mass_ratio = (scene.materials[incident.material].density * incident.diameter ** 3
                  / (scene.materials[partner.material].density * partner.diameter ** 3))
    return tuple(vp - mass_ratio * (vf - vi)
                 for vp, vf, vi in zip(partner.velocity, incident_velocity, incident.velocity))


def measured_particle(scene):
    """(name, initial speed in m/s) of the particle to measure; [impact] scenes name theirs "incident"."""
    k = measured_index(scene)
    if k is not None:
        return scene.particles[k].name, _norm(scene.particles[k].velocity)
    if scene.impact is not None:
        return "incident", scene.impact.speed
    raise SceneError(f"scene '{scene.source}' names no particle to measure; give one particle "
                     f"name = \"incident\" in [[particles]]")


def measure(scene, impact, summary):
    """The run's quantities on the measured particle (None where the run cannot tell)."""
    name, initial_speed = measured_particle(scene)
    track = (summary.get("tracked") or {}).get(name) if summary else None
    if track is None:
        return {}
    outcome = summary.get("outcome") or {}
    outcome_incident = outcome.get("incident") or {}
    velocity = tuple(track["final_velocity"])
    if impact is not None:
        relative = tuple(a - b for a, b in zip(velocity, _partner_velocity(scene, impact, summary, velocity)))
        rebound_speed = _dot(relative, impact.normal)
        restitution = rebound_speed / impact.contact.speed
    else:
        rebound_speed = outcome_incident.get("rebound_speed", _norm(velocity))
        restitution = outcome_incident.get("restitution",
                                           rebound_speed / initial_speed if initial_speed > 0.0 else None)
    stuck = outcome_incident.get("stuck", track.get("n_contacts", 0) > 0)
    if track.get("first_contact_time") is None and not outcome:
        # Never touched (e.g. f32 cannot add v dt to the position at tiny dt): no rebound to measure.
        rebound_speed = restitution = stuck = None
    return {
        "rebound_speed": None if stuck else rebound_speed,
        "restitution": None if stuck else restitution,
        "max_overlap": track.get("max_overlap"),
        "contact_duration": track.get("contact_duration"),
        "stuck": stuck,
        "ejected_count": outcome.get("ejected_count"),
        "energy_drift": (summary.get("energy") or {}).get("drift"),
    }


def relative_error(value, reference):
    if value is None or reference is None or reference == 0.0:
        return None
    return (value - reference) / reference


# ----------------------------------------------------------------------------- rows

def _reference_run(rows):
    """Index of the most accurate run: smallest dt with velocity_verlet f64, else smallest dt."""
    usable = [k for k, r in enumerate(rows) if r["status"] == "ok" and r["dt"] is not None]
    if not usable:
        return None
    best = [k for k in usable if rows[k]["integrator"] == "velocity_verlet" and rows[k]["precision"] == "f64"]
    return min(best or usable, key=lambda k: rows[k]["dt"])


def add_errors(rows, measured, reference, reference_name):
    """Fill error_<quantity>, the headline `error` and its quantity into each row."""
    headline = "rebound_speed" if reference.get("rebound_speed") is not None else "max_overlap"
    for row, values in zip(rows, measured):
        for q in QUANTITIES:
            row[q] = values.get(q)
            row[f"error_{q}"] = relative_error(values.get(q), reference.get(q))
        row["stuck"] = values.get("stuck")
        row["error_stuck"] = (None if values.get("stuck") is None or reference.get("stuck") is None
                              else values["stuck"] != reference["stuck"])
        row["ejected_count"] = values.get("ejected_count")
        row["error_ejected_count"] = (None if values.get("ejected_count") is None
                                      or reference.get("ejected_count") is None
                                      else values["ejected_count"] - reference["ejected_count"])
        row["energy_drift"] = values.get("energy_drift")
        row["error_energy_drift"] = values.get("energy_drift")
        row["error"] = row[f"error_{headline}"]
        row["error_quantity"] = headline
        row["reference"] = reference_name


def new_row(integrator, precision, dt, status, summary, message, run_dir):
    summary = summary or {}
    return {
        "integrator": integrator,
        "precision": precision,
        "dt_requested": dt_label(dt),
        "dt": summary.get("dt"),
        "steps": summary.get("steps"),
        "wall_time_s": summary.get("wall_time_s"),
        "step_time_s": summary.get("step_time_s"),
        "status": status,
        "tripped": status == "tripped",
        "message": message or None,
        "run_dir": str(run_dir),
    }


def study(scene_path, overrides, integrators, precisions, dts, threads, out_dir, progress=sys.stderr):
    """Run every combination; return (rows, reference values, reference name)."""
    scene = load_scene(scene_path, overrides)
    measured_particle(scene)
    impact = binary_impact(scene)
    rows, summaries = [], []
    for integrator in integrators:
        for precision in precisions:
            for dt in dts:
                run_dir = Path(out_dir) / "runs" / f"{integrator}_{precision}_{dt_label(dt)}"
                print(f"running {integrator} {precision} dt={dt_label(dt)} ...", file=progress, flush=True)
                status, summary, message = run_one(scene_path, overrides, integrator, precision, dt, run_dir,
                                                   threads)
                rows.append(new_row(integrator, precision, dt, status, summary, message, run_dir))
                summaries.append(summary)
    measured = [measure(scene, impact, s) for s in summaries]
    if impact is not None:
        reference, name = impact.values(), "analytic"
    else:
        best = _reference_run(rows)
        reference = measured[best] if best is not None else {}
        name = (f"run {rows[best]['integrator']} {rows[best]['precision']} dt={rows[best]['dt']:g}"
                if best is not None else "none")
    add_errors(rows, measured, reference, name)
    return rows, reference, name


# ----------------------------------------------------------------------------- table and figure

def _fmt(value, spec=".3g"):
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return format(value, spec)


def _fmt_error(value):
    return "-" if value is None else f"{value:+.2e}"


def _outcome(row):
    if row["stuck"] is None:
        return "no contact" if row["max_overlap"] == 0.0 else "-"
    return "stuck" if row["stuck"] else "rebound"


TABLE_COLUMNS = ("integrator", "precision", "dt (s)", "steps", "wall (s)", "stepping (s)", "err rebound speed",
                 "err restitution", "err max overlap", "err contact duration", "outcome", "ejected",
                 "energy drift", "status")


def table_lines(rows, reference, reference_name):
    """A markdown table (readable in a terminal, pastes into the README)."""
    lines = [f"reference: {reference_name}: " + ", ".join(
        f"{q} = {_fmt(reference.get(q), '.6g')}" for q in (*QUANTITIES, "stuck") if q in reference)]
    lines.append("| " + " | ".join(TABLE_COLUMNS) + " |")
    lines.append("|" + "---|" * len(TABLE_COLUMNS))
    for r in rows:
        cells = (r["integrator"], r["precision"], _fmt(r["dt"]), _fmt(r["steps"], "d"), _fmt(r["wall_time_s"]),
                 _fmt(r["step_time_s"]), _fmt_error(r["error_rebound_speed"]), _fmt_error(r["error_restitution"]),
                 _fmt_error(r["error_max_overlap"]), _fmt_error(r["error_contact_duration"]), _outcome(r),
                 _fmt(r["ejected_count"], "d"), _fmt_error(r["energy_drift"]),
                 r["status"] + (f": {r['message']}" if r["message"] else ""))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def is_paper_setting(row):
    return row["integrator"] == PAPER_SETTING[0] and row["dt"] is not None \
        and math.isclose(row["dt"], PAPER_SETTING[1], rel_tol=1e-9)


def speedup_lines(rows):
    """Per integrator and precision, the cheapest run at least as accurate as the paper's setting."""
    paper = next((r for r in rows if is_paper_setting(r) and r["step_time_s"] and r["error"] is not None), None)
    if paper is None:
        return []
    lines = [f"paper setting ({paper['integrator']} {paper['precision']} dt = {paper['dt']:g} s): "
             f"error {_fmt_error(paper['error'])}, stepping {paper['step_time_s']:.3g} s, "
             f"wall {paper['wall_time_s']:.3g} s"]
    for integrator in _unique(r["integrator"] for r in rows):
        for precision in _unique(r["precision"] for r in rows):
            good = [r for r in rows if r["integrator"] == integrator and r["precision"] == precision
                    and r is not paper and r["error"] is not None and r["step_time_s"]
                    and abs(r["error"]) <= abs(paper["error"])]
            if good:
                r = min(good, key=lambda row: row["step_time_s"])
                lines.append(f"  {integrator} {precision} dt = {r['dt']:g} s: error {_fmt_error(r['error'])}, "
                             f"stepping {paper['step_time_s'] / r['step_time_s']:.3g}x and wall "
                             f"{paper['wall_time_s'] / r['wall_time_s']:.3g}x faster than the paper's setting")
    return lines


def plot_png(rows, reference_name) -> bytes:
    """Error against stepping wall time, log-log, one curve per integrator and precision."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    styles = {"f64": "-", "f32": "--"}
    for integrator in _unique(r["integrator"] for r in rows):
        for precision in _unique(r["precision"] for r in rows):
            points = sorted((r["step_time_s"], abs(r["error"]), r["dt"]) for r in rows
                            if r["integrator"] == integrator and r["precision"] == precision
                            and r["error"] and r["step_time_s"])
            if points:
                xs, ys, dts = zip(*points)
                ax.loglog(xs, ys, styles.get(precision, "-"), marker="o", label=f"{integrator} {precision}")
                for x, y, dt in points:
                    ax.annotate(f"{dt:.2g} s", (x, y), textcoords="offset points", xytext=(4, 3), fontsize=6)
    # runs left off the log axes: no contact (no error to plot) or an exact zero error; marked on the top edge
    dropped = [r for r in rows if r["step_time_s"] and not r["error"]]
    if dropped:
        edge = ax.get_xaxis_transform()
        for k, r in enumerate(dropped):
            why = "no contact" if r.get("max_overlap") == 0.0 else "error 0" if r["error"] == 0 else "no value"
            ax.plot([r["step_time_s"]], [0.97], marker="x", color="tab:red", linestyle="none", transform=edge,
                    label="not on the axes (no contact, or no error)" if k == 0 else None)
            ax.annotate(f"{r['integrator']} {r['precision']} dt {r['dt']:.2g} s: {why}", (r["step_time_s"], 0.97),
                        xycoords=edge, textcoords="offset points", xytext=(4, -9), fontsize=6, color="tab:red")
    for r in rows:
        if is_paper_setting(r) and r["error"] and r["step_time_s"]:
            ax.loglog([r["step_time_s"]], [abs(r["error"])], marker="*", markersize=18, color="k", linestyle="none",
                      label=f"paper: explicit_euler, dt = 1e-12 s ({r['precision']})")
    headline = next((r["error_quantity"] for r in rows), "rebound_speed").replace("_", " ")
    ax.set_xlabel("stepping wall time (s)")
    ax.set_ylabel(f"|relative error in {headline}|")
    ax.set_title(f"accuracy against cost (reference: {reference_name})", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return buffer.getvalue()


# ----------------------------------------------------------------------------- command

def cmd_accuracy(args):
    integrators = parse_choices(args.integrators, "--integrators", INTEGRATORS)
    precisions = parse_choices(args.precision, "--precision", PRECISIONS)
    if args.threads < 1:
        raise SceneError(f"--threads {args.threads} must be at least 1")
    overrides = args.set or []
    scene = load_scene(args.scene, overrides)
    dts = parse_dts(args.dt) if args.dt is not None else [scene.simulation.dt]
    if args.out:
        check_writable_dir("--out", args.out)       # before the runs, not after them
    if args.plot:
        check_output_file("--plot", args.plot, (".png",))
    with tempfile.TemporaryDirectory(prefix="taichi-dem-accuracy-") as scratch:
        out_dir = Path(args.out) if args.out else Path(scratch)
        rows, reference, name = study(args.scene, overrides, integrators, precisions, dts, args.threads, out_dir)
        if not args.out:
            for row in rows:
                row["run_dir"] = None
    for line in table_lines(rows, reference, name) + speedup_lines(rows):
        print(line, file=sys.stderr)
    if args.out:
        text = (json.dumps(rows, indent=2) + "\n").encode()
        write_output_file("--out", Path(args.out) / "accuracy.json", lambda path: atomic_write_bytes(path, text))
    if args.plot:
        figure = plot_png(rows, name)
        write_output_file("--plot", args.plot, lambda path: atomic_write_bytes(path, figure))
    if args.json:
        print(json.dumps(rows))
    return 0


def add_parser(sub):
    p = sub.add_parser("accuracy", help="error and wall time of each dt x integrator x precision",
                       description=__doc__.splitlines()[0])
    p.add_argument("scene")
    p.add_argument("--dt", default=None, help="comma-separated time steps in s, or auto (default: the scene's dt)")
    p.add_argument("--integrators", default=",".join(INTEGRATORS),
                   help=f"comma-separated, from {', '.join(INTEGRATORS)} (default: all)")
    p.add_argument("--precision", default="f64", help="comma-separated, from f64, f32 (default: f64)")
    p.add_argument("--json", action="store_true", help="print only a JSON list of rows on stdout")
    p.add_argument("--out", help="folder for runs/<integrator>_<precision>_<dt>/ and accuracy.json")
    p.add_argument("--plot", metavar="PNG", help="figure of error against wall time")
    p.add_argument("--threads", type=int, default=1, help="CPU threads per run (default 1, for stable timings)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a scene key (repeatable)")
    p.set_defaults(func=cmd_accuracy)
