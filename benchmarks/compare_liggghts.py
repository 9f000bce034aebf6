"""taichi-dem against LIGGGHTS 3.8 on the same two scenes, on this machine, in one go.

    python benchmarks/compare_liggghts.py                 # full: best of 3, about a minute on 2 cores
    python benchmarks/compare_liggghts.py --quick         # smoke test: 1/10 of the steps, best of 1
    python benchmarks/compare_liggghts.py --repeats 5 --json

(a) benchmarks/scenes/lattice_impact.toml = benchmarks/liggghts/lattice_impact.in: the 10x10x10
    lattice of 54 um spheres on a floor + an incident at 0.6 m/s into the hollow, Hertz + gravity
    + friction, dt 1e-9 s, 20,000 steps; taichi-dem at its default thread count, LIGGGHTS at 1 and
    2 MPI ranks (its best counts).
(b) benchmarks/scenes/resting_lattice.toml = benchmarks/liggghts/resting_lattice.in: the 46^3 =
    97,336-sphere lattice resting on the floor, 500 steps; taichi-dem --threads 2, LIGGGHTS 2 ranks.

Speed is particle-steps per second of the stepping loop alone: taichi-dem's `particle_steps_per_s`
from summary.json, LIGGGHTS' N x S / X from "Loop time of X on P procs for S steps with N atoms";
the best of `--repeats` runs of each, interleaved so that load from elsewhere hits both codes alike.
Without LIGGGHTS (or mpirun for 2 ranks) it says so and prints taichi-dem's numbers alone.
The physics check compares the incident's final height and vertical velocity after (a), and the
kinetic energy after (b): the normal laws agree to round-off (`--tangential none`, the decks' `mu`
variable set to 0). By default taichi-dem runs the paper's sliding friction without rotation, which
LIGGGHTS does not have (it uses a history spring capped at mu F_n, with rotation): then they agree
only roughly. `--tangential spring` runs taichi-dem's tangential_spring + rotation, LIGGGHTS' model.
"""

import argparse
import csv
import dataclasses
import datetime
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DT_S = 1e-9                      # both codes' time step, fixed by the scenes and decks
QUICK_STEP_FRACTION = 10         # --quick runs 1/10 of the steps
TARGET_RATIO = {"a": 1.3, "b": 1.0}   # the targets, taichi-dem / LIGGGHTS
TARGET_COST_RATIO = 1.2          # cost per particle-step at 1e5 within 1.2x of 1e3
QUIET_SPREAD = 1.15              # fastest / slowest repeat of one configuration on a quiet machine, at most

LOOP_TIME = re.compile(r"Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms")
INCIDENT = re.compile(r"^INCIDENT z0 (\S+) z (\S+) vz (\S+)", re.MULTILINE)
VERSION = re.compile(r"LIGGGHTS \(Version (LIGGGHTS-\S+ [^,]+),")


@dataclasses.dataclass(frozen=True)
class Scene:
    key: str
    label: str
    toml: str                    # taichi-dem scene, relative to benchmarks/
    deck: str                    # LIGGGHTS deck, relative to benchmarks/
    steps: int
    taichi_threads: int | None   # None: taichi-dem's default (all cores; serial mode below 5,000)
    liggghts_ranks: tuple
    has_incident: bool


# taichi-dem's effects for each tangential model (None: the scene file's own list)
TANGENTIAL = {"friction": None, "spring": ["hertz", "gravity", "tangential_spring", "rotation"],
              "none": ["hertz", "gravity"]}

SCENES = (
    Scene("a", "(a) 10x10x10 lattice + incident at 0.6 m/s", "scenes/lattice_impact.toml",
          "liggghts/lattice_impact.in", 20000, None, (1, 2), True),
    Scene("b", "(b) 46^3 lattice resting on the floor", "scenes/resting_lattice.toml",
          "liggghts/resting_lattice.in", 500, 2, (2,), False),
)


class BadInput(Exception):
    """A command-line value the script cannot use: one line, exit 2."""


class RunFailed(Exception):
    """A run of either code that did not finish: its last words, exit 1."""


class OneLineParser(argparse.ArgumentParser):
    def error(self, message):
        raise BadInput(message)


def parse_args(argv):
    p = OneLineParser(description="taichi-dem against LIGGGHTS on the same two scenes")
    p.add_argument("--quick", action="store_true", help=f"1/{QUICK_STEP_FRACTION} of the steps, best of 1")
    p.add_argument("--repeats", type=int, default=None, help="runs of each, best taken (default 3; 1 with --quick)")
    p.add_argument("--json", action="store_true", help="stdout is only the results as JSON")
    p.add_argument("--liggghts", default="liggghts", help="LIGGGHTS executable (default: liggghts on PATH)")
    p.add_argument("--only", choices=("a", "b"), default=None, help="one scene only")
    p.add_argument("--tangential", choices=tuple(TANGENTIAL), default="friction",
                   help="taichi-dem's tangential model: friction (the paper's sliding law, no rotation; default), "
                        "spring (tangential_spring + rotation: LIGGGHTS' own model), none (both codes without "
                        "friction: the physics check then agrees to round-off)")
    p.add_argument("--no-friction", action="store_true", help="the same as --tangential none")
    args = p.parse_args(argv)
    if args.no_friction:
        args.tangential = "none"
    if args.repeats is None:
        args.repeats = 1 if args.quick else 3
    if args.repeats < 1:
        raise BadInput(f"--repeats = {args.repeats} must be at least 1")
    return args


def log(message):
    print(message, file=sys.stderr, flush=True)


def last_line(text):
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "(no output)"


# ----------------------------------------------------------------------------- taichi-dem

def taichi_dem_command():
    """The `taichi-dem` of the interpreter running this script, so a venv's copy is the one timed."""
    beside = os.path.join(os.path.dirname(sys.executable), "taichi-dem")
    found = beside if os.path.exists(beside) else shutil.which("taichi-dem")
    if found is None:
        raise BadInput("taichi-dem is not installed for this Python; run pip install -e . first")
    return found


def run_taichi_dem(scene, steps, tangential):
    """One `taichi-dem run` of the scene; the numbers kept from its summary.json and tracks.csv."""
    cmd = [taichi_dem_command(), "run", os.path.join(HERE, scene.toml), "--quiet",
           "--set", f"simulation.end_time={steps * DT_S!r}"]
    if TANGENTIAL[tangential] is not None:
        cmd += ["--set", f"simulation.effects={json.dumps(TANGENTIAL[tangential])}"]
    if scene.taichi_threads is not None:
        cmd += ["--threads", str(scene.taichi_threads)]
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    with tempfile.TemporaryDirectory(prefix="bench_taichi_") as out_dir:
        done = subprocess.run(cmd + ["--out", out_dir], capture_output=True, text=True, cwd=ROOT, env=env)
        if done.returncode != 0:
            raise RunFailed(f"taichi-dem run {scene.toml} exited {done.returncode}: {last_line(done.stderr)}")
        with open(os.path.join(out_dir, "summary.json")) as f:
            summary = json.load(f)
        start_z_m = incident_start_z(os.path.join(out_dir, "tracks.csv")) if scene.has_incident else None
    if summary["steps"] != steps:
        raise RunFailed(f"taichi-dem ran {summary['steps']} steps of {scene.toml}, expected {steps}")
    return taichi_dem_result(summary, start_z_m)


def incident_start_z(tracks_csv):
    """The incident's height at t = 0, from the first of its rows in tracks.csv, m."""
    with open(tracks_csv) as f:
        rows = csv.DictReader(f)
        return next(float(row["z"]) for row in rows if row["name"] == "incident")


def taichi_dem_result(summary, incident_start_z_m):
    """The numbers kept from one taichi-dem summary (and the incident's start, if it has one)."""
    result = {"particles": summary["n_particles"], "steps": summary["steps"],
              "particle_steps_per_s": summary["particle_steps_per_s"], "step_time_s": summary["step_time_s"],
              "execution": summary["execution"], "threads": summary["threads"], "team": summary["team"],
              "kinetic_energy_final_J": summary["energy"]["parts_final"]["kinetic"]}
    if incident_start_z_m is not None:
        incident = summary["tracked"]["incident"]
        result["incident_dz_m"] = incident["final_position"][2] - incident_start_z_m
        result["incident_vz_m_per_s"] = incident["final_velocity"][2]
    return result


# ----------------------------------------------------------------------------- LIGGGHTS

def liggghts_available(executable):
    """(LIGGGHTS path or None, mpirun path or None, a note on what is missing)."""
    liggghts = shutil.which(executable)
    if liggghts is None:
        return None, None, (f"LIGGGHTS not found ({executable!r}); install Debian's package: "
                            "apt-get install -y --no-install-recommends liggghts")
    mpirun = shutil.which("mpirun")
    note = "" if mpirun else "mpirun not found: LIGGGHTS runs on 1 rank only"
    return liggghts, mpirun, note


def liggghts_env():
    # Open MPI refuses to start as root unless told twice; a container often runs as root.
    return dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")


def run_liggghts(liggghts, mpirun, scene, steps, ranks, tangential):
    """One LIGGGHTS run of the deck on `ranks` MPI ranks; its stdout."""
    cmd = [liggghts, "-in", os.path.join(HERE, scene.deck), "-var", "steps", str(steps), "-log", "none"]
    if tangential == "none":
        cmd += ["-var", "mu", "0.0"]
    if ranks > 1:
        cmd = [mpirun, "-np", str(ranks)] + cmd
    # Its own folder: LIGGGHTS may write files next to where it runs, never into the repository.
    with tempfile.TemporaryDirectory(prefix="bench_liggghts_") as work_dir:
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=work_dir, env=liggghts_env())
    errors = [ln for ln in done.stdout.splitlines() + done.stderr.splitlines() if "ERROR" in ln]
    if done.returncode != 0 or errors or not LOOP_TIME.search(done.stdout):
        why = errors[0] if errors else last_line(done.stderr or done.stdout)
        raise RunFailed(f"LIGGGHTS {scene.deck} on {ranks} rank(s) exited {done.returncode}: {why}")
    return done.stdout


def final_kinetic_energy(stdout):
    """KinEng of the last thermo row (LIGGGHTS always prints the last step), J."""
    rows = stdout[:LOOP_TIME.search(stdout).start()].splitlines()
    numeric = [ln.split() for ln in rows if re.fullmatch(r"\s*\d+\s+\d+\s+\S+\s*", ln)]
    return float(numeric[-1][2])


def liggghts_result(stdout, has_incident):
    """Particle-steps/s from the Loop time line, and the physics to compare."""
    loop = LOOP_TIME.search(stdout)
    loop_time_s, ranks, steps, atoms = float(loop[1]), int(loop[2]), int(loop[3]), int(loop[4])
    result = {"particles": atoms, "steps": steps, "ranks": ranks, "loop_time_s": loop_time_s,
              "particle_steps_per_s": atoms * steps / loop_time_s,
              "kinetic_energy_final_J": final_kinetic_energy(stdout)}
    incident = INCIDENT.search(stdout)
    if has_incident and incident:
        result["incident_dz_m"] = float(incident[2]) - float(incident[1])
        result["incident_vz_m_per_s"] = float(incident[3])
    return result


def liggghts_version(stdout):
    found = VERSION.search(stdout)
    return found[1] if found else "unknown"


# ----------------------------------------------------------------------------- measuring

def best(results):
    return max(results, key=lambda r: r["particle_steps_per_s"])


def spread(rates):
    """Fastest over slowest of one configuration's repeats (1.0 for a single run)."""
    return max(rates) / min(rates)


def measure_scene(scene, steps, repeats, liggghts, mpirun, tangential):
    """Best of `repeats` runs of each code and rank count, runs interleaved."""
    ranks_run = [r for r in scene.liggghts_ranks if r == 1 or mpirun] if liggghts else []
    taichi_runs, liggghts_runs, version = [], {r: [] for r in ranks_run}, None
    for repeat in range(1, repeats + 1):
        taichi_runs.append(run_taichi_dem(scene, steps, tangential))
        log(f"{scene.key} run {repeat}/{repeats}: taichi-dem {taichi_runs[-1]['particle_steps_per_s']:.3g} "
            "particle-steps/s")
        for ranks in ranks_run:
            stdout = run_liggghts(liggghts, mpirun, scene, steps, ranks, tangential)
            version = version or liggghts_version(stdout)
            liggghts_runs[ranks].append(liggghts_result(stdout, scene.has_incident))
            log(f"{scene.key} run {repeat}/{repeats}: LIGGGHTS {ranks} rank(s) "
                f"{liggghts_runs[ranks][-1]['particle_steps_per_s']:.3g} particle-steps/s")
    result = {"label": scene.label, "steps": steps, "taichi_dem": best(taichi_runs),
              "taichi_dem_all": [r["particle_steps_per_s"] for r in taichi_runs],
              "liggghts": {str(r): best(runs) for r, runs in liggghts_runs.items()},
              "liggghts_all": {str(r): [x["particle_steps_per_s"] for x in runs] for r, runs in liggghts_runs.items()},
              "liggghts_version": version, "target_ratio": TARGET_RATIO[scene.key]}
    result["spread"] = {"taichi_dem": spread(result["taichi_dem_all"]),
                        **{f"liggghts_{r}": spread(v) for r, v in result["liggghts_all"].items()}}
    if liggghts_runs:
        top = best(list(result["liggghts"].values()))
        result["liggghts_best_ranks"] = top["ranks"]
        result["ratio"] = result["taichi_dem"]["particle_steps_per_s"] / top["particle_steps_per_s"]
    return result


def cost_ratio(results):
    """taichi-dem's cost per particle-step at 97k over that at 1k (the issue's target: <= 1.2)."""
    if "a" not in results or "b" not in results:
        return None
    return results["a"]["taichi_dem"]["particle_steps_per_s"] / results["b"]["taichi_dem"]["particle_steps_per_s"]


def machine():
    return {"machine": platform.machine(), "cpus": os.cpu_count(), "python": platform.python_version(),
            "date": datetime.date.today().isoformat()}


# ----------------------------------------------------------------------------- report

def threads_label(taichi):
    threads = f"{taichi['threads']} threads" if taichi["threads"] else "default threads"
    mode = f"serial, team of {taichi['team']}" if taichi["execution"] == "serial" else taichi["execution"]
    return f"{threads} ({mode})"


def speed_table(results):
    lines = ["| scene | particles | steps | taichi-dem | particle-steps/s | LIGGGHTS 1 rank | LIGGGHTS 2 ranks "
             "| taichi-dem / LIGGGHTS best | target |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results.values():
        taichi = r["taichi_dem"]
        ranks = [rate(r["liggghts"][k]["particle_steps_per_s"]) if k in r["liggghts"] else "-" for k in ("1", "2")]
        ratio = f"**{r['ratio']:.2f}x**" if "ratio" in r else "-"
        lines.append(f"| {r['label']} | {taichi['particles']:,} | {r['steps']:,} | {threads_label(taichi)} "
                     f"| {rate(taichi['particle_steps_per_s'])} | {ranks[0]} | {ranks[1]} | {ratio} "
                     f"| >= {r['target_ratio']}x |")
    return lines


def spread_lines(results):
    """Each configuration's slowest and fastest repeat, and a warning where the machine's speed
    moved more than a quiet machine's between them."""
    lines = ["", "| scene | runs | slowest | fastest | fastest / slowest |", "|---|---|---|---|---|"]
    moved = False
    for r in results.values():
        configs = [("taichi-dem", r["taichi_dem_all"])] + [(f"LIGGGHTS {k} rank{'s' if k != '1' else ''}", v)
                                                         for k, v in r["liggghts_all"].items()]
        for name, rates in configs:
            moved = moved or spread(rates) > QUIET_SPREAD
            lines.append(f"| {r['label'][:3]} | {name} | {rate(min(rates))} | {rate(max(rates))} "
                         f"| {spread(rates):.2f} |")
    if moved:
        lines.append(f"\nThe machine's speed moved by more than {QUIET_SPREAD:.2f}x between repeats of one "
                     "configuration: the ratios above carry that uncertainty (rerun when the machine is quiet).")
    return lines


QUANTITY = {"incident_dz_m": "incident's height change (m)", "incident_vz_m_per_s": "incident's v_z (m/s)",
            "kinetic_energy_final_J": "kinetic energy (J)"}


def relative(a, b):
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


def rate(x):
    """1.23e7 rather than 1.23e+07."""
    mantissa, exponent = f"{x:.2e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def physics_table(results):
    """The same quantities from both codes (LIGGGHTS: its run on the fewest ranks)."""
    rows = []
    for r in results.values():
        if not r["liggghts"]:
            continue
        ligg = r["liggghts"][min(r["liggghts"], key=int)]
        keys = ["incident_dz_m", "incident_vz_m_per_s"] if "incident_dz_m" in r["taichi_dem"] else []
        for key in keys + ["kinetic_energy_final_J"]:
            if key in ligg:
                a, b = r["taichi_dem"][key], ligg[key]
                rows.append(f"| {r['label'][:3]} | {QUANTITY[key]} | {a:.6g} | {b:.6g} | {relative(a, b):.1e} |")
    if not rows:
        return []
    return ["| scene | at the end | taichi-dem | LIGGGHTS | relative difference |", "|---|---|---|---|---|"] + rows


def print_report(report):
    print(f"taichi-dem against {report['liggghts_version'] or 'LIGGGHTS (not run)'}; "
          f"{report['machine']['cpus']}-core {report['machine']['machine']}, {report['machine']['date']}; "
          f"best of {report['repeats']}{' (--quick)' if report['quick'] else ''}"
          f"; taichi-dem's tangential model: {report['tangential']}")
    if report["note"]:
        print(report["note"])
    print()
    print("\n".join(speed_table(report["scenes"])))
    if report["quick"]:
        print("\n--quick: short runs (1/10 of the steps), a smoke test; the targets are judged on the full runs "
              "(no --quick, best of 3)")
    if report["repeats"] > 1:
        print("\n".join(spread_lines(report["scenes"])))
    if report["cost_ratio_1e5_vs_1e3"] is not None:
        print(f"\ntaichi-dem cost per particle-step at 1e5 / at 1e3: {report['cost_ratio_1e5_vs_1e3']:.2f} "
              f"(target <= {TARGET_COST_RATIO})")
    physics = physics_table(report["scenes"])
    if physics:
        print("\nSame physics? The normal laws agree to round-off (--tangential none); with --tangential spring "
              "both codes run the same tangential model and rotation; with the paper's friction only roughly.\n")
        print("\n".join(physics))


def main(argv=None):
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
        taichi_dem_command()
        liggghts, mpirun, note = liggghts_available(args.liggghts)
        if note and args.json:
            log(note)
        scenes = [s for s in SCENES if args.only in (None, s.key)]
        results = {}
        for scene in scenes:
            steps = scene.steps // QUICK_STEP_FRACTION if args.quick else scene.steps
            results[scene.key] = measure_scene(scene, steps, args.repeats, liggghts, mpirun, args.tangential)
    except BadInput as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except RunFailed as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    versions = [r["liggghts_version"] for r in results.values() if r["liggghts_version"]]
    report = {"machine": machine(), "quick": args.quick, "repeats": args.repeats, "note": note,
              "tangential": args.tangential,
              "liggghts_version": versions[0] if versions else None, "scenes": results,
              "cost_ratio_1e5_vs_1e3": cost_ratio(results)}
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print_report(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
