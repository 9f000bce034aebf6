"""Bed preparation benchmark: coordination, bulk porosity and time of beds at several porosities.

Z and surface Z after generation and after the loaded preparation, bulk porosity, and the time each
took, for beds at several target porosities.

    python benchmarks/bench_prepare.py [--porosity 0.40 0.44 0.48 0.52] [--seed 1 ...] [--n 1000]
        [--threads 1] [--set bed.key=value ...] [--press OFFSET] [--dt-fraction F] [--json OUT.json]

--press OFFSET adds [bed.press] with porosity = target + OFFSET (the global porosity under the
plate) and speed 0.5 m/s, and the table gets the pressed columns. --dt-fraction F prepares at
dt = F t_R instead of the preparation's own PREP_DT_FRACTION (run/settle.py).

Each bed is the one of cases/random_bed_impact.toml with `bed.porosity`, `bed.seed` (and `bed.n`)
replaced, one row per porosity and seed;
a bed that fails acceptance is reported with what failed (the table shows it), not skipped.
Prints a Markdown table (the README's) and, with --json, writes every report."""

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def prepare(porosity, seed, n, threads, sets, press=None):
    import taichi_dem
    from taichi_dem.run.settle import BedNotAccepted
    from taichi_dem.run.simulation import Simulation

    overrides = [f"bed.porosity={porosity}", f"bed.seed={seed}", f"bed.n={n}", *sets]
    if press is not None:
        overrides += [f"bed.press.porosity={porosity + press}", "bed.press.speed=0.5"]
    scene = taichi_dem.load_scene(ROOT / "cases" / "random_bed_impact.toml", overrides)
    start = time.perf_counter()
    try:
        report = Simulation(scene, threads=threads).settle_report
    except BedNotAccepted as exc:
        report = exc.report
    report["total_wall_time_s"] = time.perf_counter() - start     # generation + preparation
    return report


def positive(text):
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number")
    return value


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--porosity", type=float, nargs="+", default=[0.40, 0.44, 0.48, 0.52])
    parser.add_argument("--seed", type=int, nargs="+", default=[1])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("--press", type=float, default=None, metavar="OFFSET")
    parser.add_argument("--dt-fraction", type=positive, default=None, metavar="F")
    parser.add_argument("--json")
    args = parser.parse_args()
    if args.dt_fraction is not None:
        from taichi_dem.run import settle
        settle.PREP_DT_FRACTION = args.dt_fraction
    rows = []
    for porosity in args.porosity:
        for seed in args.seed:
            r = prepare(porosity, seed, args.n, args.threads, args.set, args.press)
            rows.append({"porosity": porosity, "seed": seed, **r})
            print(f"porosity {porosity}, seed {seed}: done in {r['total_wall_time_s']:.1f} s", file=sys.stderr)
    print(f"{args.n} spheres, log-normal 55 +- 6 um, {platform.machine()}, {os.cpu_count()} cores, "
          f"{args.threads} thread(s); settings: {args.set or 'the case file'}")
    print("| target | seed | dt (ns) | generated bulk | Z gen | surface Z gen | load (us) | dropped | relaxations | "
          "settled bulk | Z | surface Z | contactless | max_force_ratio | KE check (J) | preparation (s) | "
          "total (s) | accepted |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        g, phases = r["generated"], r["phases"]
        failed = "yes" if r["accepted"] else "no: " + "; ".join(f.split(" (")[0] for f in r["failed"])
        print(f"| {r['porosity']:.2f} | {r['seed']} | {r['dt'] * 1e9:.2f} | {r['bulk_porosity_generated']:.4f} | "
              f"{g['coordination_mean']:.2f} | {g['surface_coordination_mean']:.2f} | "
              f"{phases['load']['time'] * 1e6:.0f} | "
              f"{phases['switch']['dropped']['count']} | {phases['relax']['tries']} | "
              f"{r['bulk_porosity_after']:.4f} | {r['coordination_mean']:.2f} | "
              f"{r['surface_coordination_mean']:.2f} | {r['contactless_count']} | {r['max_force_ratio']:.3g} | "
              f"{r['check_kinetic_max']:.2g} | {r['wall_time_s']:.1f} | {r['total_wall_time_s']:.1f} | {failed} |")
    if args.press is not None:
        print()
        print("| target | seed | plate porosity | peak plate pressure (MPa) | Z before | surface Z before | "
              "bulk before | Z pressed | surface Z pressed | bulk pressed | Z final | surface Z final | "
              "bulk final | press (s) |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            p = r["press"]
            b, q = p["before"], p["pressed"]
            print(f"| {r['porosity']:.2f} | {r['seed']} | {p['target_porosity']:.2f} | "
                  f"{p['peak_pressure'] / 1e6:.2f} | "
                  f"{b['coordination_mean']:.2f} | {b['surface_coordination_mean']:.2f} | {b['bulk_porosity']:.4f} | "
                  f"{q['coordination_mean']:.2f} | {q['surface_coordination_mean']:.2f} | {q['bulk_porosity']:.4f} | "
                  f"{r['coordination_mean']:.2f} | {r['surface_coordination_mean']:.2f} | "
                  f"{r['bulk_porosity_after']:.4f} | {p['wall_time_s']:.1f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1, default=str))


if __name__ == "__main__":
    main()
