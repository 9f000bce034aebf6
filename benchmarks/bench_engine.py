"""Engine throughput: particle-steps per second, and where the time goes.

    python benchmarks/bench_engine.py              # both scenes, 1 and 2 threads
    python benchmarks/bench_engine.py --quick      # fewer steps
    python benchmarks/bench_engine.py --effects-table   # cost of each effect on scene (a), 1 thread
    python benchmarks/bench_engine.py --crossover  # serial (1 thread, a team of 2) against parallel (2) by size
    python benchmarks/bench_engine.py --rows       # rows cut to their need against the packing bound
    python benchmarks/bench_engine.py --joined     # parallel mode: joined kicks against two passes

(a) the paper's 10x10x10 lattice of 54 um bronze spheres on a floor, hit by one sphere at
    0.6 m/s, Hertz + gravity + friction, dt = 1e-9 s, 20,000 steps;
(b) a 46^3 = 97,336-sphere lattice, same physics, 500 steps.
Each (scene, threads) runs in its own process (Taichi's thread count is fixed per process).
The phase profile times each phase kernel alone (parallel mode) or a serial chunk.
"""

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def scene_dict(n_side, effects, steps, dt=1e-9, execution="auto", capacity=None):
    simulation = {"dt": dt, "end_time": steps * dt, "integrator": "velocity_verlet",
                  "effects": effects, "stop_when_decided": False, "execution": execution}
    if capacity:
        simulation["neighbour_capacity"] = capacity
    return {
        "simulation": simulation,
        "bed": {"kind": "cubic_lattice", "nx": n_side, "ny": n_side, "nz": n_side, "diameter": 54e-6,
                "material": "bronze", "settle": False},
        "impact": {"speed": 0.6, "diameter": 54e-6, "material": "bronze", "offset": [27e-6, 27e-6],
                   "height": 1e-7},
        "output": {"track_every": 1000},
        "materials": {"bronze": {"rolling_friction": 0.05}},   # rolling_resistance needs it
        "guards": {"check_every": 2000},
    }


def child(args):
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    from taichi_dem.engine import runtime
    from taichi_dem.scene import scene_from_dict
    from taichi_dem.run.simulation import Simulation

    runtime.init("f64", threads=args.threads)
    raw = scene_dict(args.side, args.effects.split(","), args.steps, execution=args.execution,
                     capacity=args.capacity)
    t0 = time.perf_counter()
    sim = Simulation(scene_from_dict(raw))
    setup = time.perf_counter() - t0
    if args.block:
        block_rates(sim, args)
        return
    summary = sim.run()
    engine = sim.engine
    profile = {}
    reps = max(1, min(200, int(2e6 / sim.assembly.n)))
    if not sim.cfg.serial:
        import taichi as ti

        @ti.kernel
        def pair_index():
            engine.neighbours.index_pairs()

        kernels = [("integrate_before", engine.before_force_parallel), ("neighbour_build", engine.rebuild),
                   ("forces_and_integrate_after", engine.force_and_after_parallel)]
        if engine.neighbours.with_mirror:    # the build's lookup of each entry's place in the partner's row
            kernels.append(("of_it_pair_index", pair_index))
        for name, kernel in kernels:
            kernel()
            ti.sync()
            t = time.perf_counter()
            for _ in range(reps):
                kernel()
            ti.sync()
            profile[name] = (time.perf_counter() - t) / reps
    result = {"n": sim.assembly.n, "threads": args.threads, "steps": summary["steps"],
              "step_time_s": summary["step_time_s"], "particle_steps_per_s": summary["particle_steps_per_s"],
              "setup_and_compile_s": setup, "execution": summary["execution"],
              "neighbour_builds": summary["neighbours"]["builds"], "capacity": summary["neighbours"]["capacity"],
              "profile_s_per_call": profile}
    print("RESULT " + json.dumps(result))


def block_rates(sim, args):
    """The engine alone in blocks of `--block` steps (no host loop): the median and the best
    block, which sees past the machine's swings of a few seconds."""
    import taichi as ti

    engine = sim.engine
    engine.advance(10)                   # compiles
    ti.sync()
    rates = []
    for _ in range(max(1, args.steps // args.block)):
        t = time.perf_counter()
        engine.advance(args.block)
        ti.sync()
        rates.append(engine.n * args.block / (time.perf_counter() - t))
    rates.sort()
    print("RESULT " + json.dumps({"n": engine.n, "threads": args.threads, "blocks": len(rates), "block": args.block,
                                  "particle_steps_per_s": rates[len(rates) // 2], "best_block": rates[-1]}))


def joined(side, block, repeats, threads):
    """Parallel mode, velocity Verlet: steps whose kicks are joined in one pass (the default) against
    two passes, alternating blocks of `block` steps on one engine (the same process, the same
    state), so that the machine's drift over minutes hits both alike."""
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    import taichi as ti
    from taichi_dem.engine import runtime
    from taichi_dem.scene import scene_from_dict
    from taichi_dem.run.simulation import Simulation

    runtime.init("f64", threads=threads)
    raw = scene_dict(side, ["hertz", "gravity", "friction"], 2 * block * repeats + 10, execution="parallel")
    engine = Simulation(scene_from_dict(raw)).engine
    engine.start()
    engine.advance(3)                    # compiles both ways of stepping
    rates = {True: [], False: []}
    for k in range(repeats):
        for join in ((True, False) if k % 2 == 0 else (False, True)):
            engine.join_steps = join
            ti.sync()
            t = time.perf_counter()
            engine.advance(block)
            ti.sync()
            rates[join].append(engine.n * block / (time.perf_counter() - t))
    print(f"{engine.n:,} spheres, {threads} threads, {repeats} blocks of {block} steps each way")
    for join, label in ((True, "joined kicks"), (False, "two passes")):
        values = sorted(rates[join])
        print(f"{label:12s} median {values[len(values) // 2]:.3g}  best {values[-1]:.3g}  particle-steps/s")
    print(f"median joined / two passes: {sorted(rates[True])[repeats // 2] / sorted(rates[False])[repeats // 2]:.3f}")


EFFECT_LISTS = ("hertz", "hertz,gravity", "hertz,gravity,friction", "hertz,gravity,friction,plasticity",
                "hertz,gravity,friction,plasticity,adhesion", "hertz,gravity,friction,rotation",
                "hertz,gravity,tangential_spring,rotation", "hertz,gravity,tangential_spring,rotation,rolling_resistance")


def _child_result(side, steps, threads, effects, execution="auto", capacity=0):
    out = subprocess.run([sys.executable, __file__, "--child", "--side", str(side), "--steps", str(steps),
                          "--threads", str(threads), "--effects", effects, "--execution", execution,
                          "--capacity", str(capacity)],
                         capture_output=True, text=True, cwd=ROOT)
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
    if not line:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(line[0][7:])


def effects_table(steps):
    print("| effects | particle-steps/s (1 thread, best of 3) |")
    print("|---|---|")
    for effects in EFFECT_LISTS:
        best = max(_child_result(10, steps, 1, effects)["particle_steps_per_s"] for _ in range(3))
        print(f"| {effects.replace(',', ', ')} | {best:.3g} |")


CROSSOVER_SIDES = (10, 13, 16, 19, 22)        # 1,000 to 10,648 spheres (+ the incident)


def crossover(effects, quick):
    """Particle-steps/s of scene (a)'s lattice at growing sizes, serial mode (a team of 2 threads,
    and 1 thread) against parallel mode on 2: where the automatic choice
    (`simulation.execution = "auto"`) should switch."""
    print(f"effects: {effects}; best of 2")
    print("| spheres | serial, 1 thread | serial, team of 2 | parallel, 2 threads | parallel / team |")
    print("|---|---|---|---|---|")
    for side in CROSSOVER_SIDES:
        steps = max(200, int((2e6 if quick else 2e7) / side ** 3))
        alone = max(_child_result(side, steps, 1, effects, "serial")["particle_steps_per_s"] for _ in range(2))
        team = max(_child_result(side, steps, 2, effects, "serial")["particle_steps_per_s"] for _ in range(2))
        parallel = max(_child_result(side, steps, 2, effects, "parallel")["particle_steps_per_s"] for _ in range(2))
        print(f"| {side ** 3 + 1:,} | {alone:.3g} | {team:.3g} | {parallel:.3g} | {parallel / team:.2f} |")


CASE_EFFECTS = "hertz,gravity,plasticity,adhesion,rotation,tangential_spring,rolling_resistance,twisting_resistance"


def rows(quick):
    """Particle-steps/s with the rows' default length (the longest first row, x1.25 + 2) against
    rows as long as the packing bound (31 here), with the random-bed case's effects, whose
    per-contact records and history take a row's full length."""
    from taichi_dem.engine.grid_layout import capacity_bound

    bound = capacity_bound([27e-6] * 1001, 13.5e-6)     # scene (a): 54 um spheres, skin half a radius
    print(f"effects: {CASE_EFFECTS}; best of 2")
    print(f"| spheres | mode | rows of {bound} | default rows | default / {bound} |")
    print("|---|---|---|---|---|")
    for side in (10, 22):
        steps = max(200, int((2e6 if quick else 2e7) / side ** 3))
        for execution, threads in (("serial", 1), ("parallel", 2)):
            runs = {cap: max((_child_result(side, steps, threads, CASE_EFFECTS, execution, cap) for _ in range(2)),
                             key=lambda r: r["particle_steps_per_s"]) for cap in (bound, 0)}
            long_, short = runs[bound]["particle_steps_per_s"], runs[0]["particle_steps_per_s"]
            print(f"| {side ** 3 + 1:,} | {execution}, {threads} thread(s) | {long_:.3g} | {short:.3g} "
                  f"(rows of {runs[0]['capacity']}) | {short / long_:.2f} |")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--quick", action="store_true")
    p.add_argument("--child", action="store_true")
    p.add_argument("--side", type=int, default=10)
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--effects", default="hertz,gravity,friction")
    p.add_argument("--only", choices=("small", "large"), default=None)
    p.add_argument("--execution", choices=("auto", "serial", "parallel"), default="auto")
    p.add_argument("--crossover", action="store_true",
                   help="serial (1 thread, a team of 2) against parallel (2 threads) particle-steps/s by size")
    p.add_argument("--capacity", type=int, default=0, help="neighbour rows' first length (0: the default)")
    p.add_argument("--block", type=int, default=0,
                   help="--child: time the engine alone in blocks of this many steps (0: one whole run)")
    p.add_argument("--rows", action="store_true",
                   help="the rows' default length against the packing bound, with the random-bed case's effects")
    p.add_argument("--joined", action="store_true",
                   help="parallel mode: joined kicks against two passes per step, on scene (b) (--side)")
    p.add_argument("--effects-table", action="store_true",
                   help="particle-steps/s of scene (a) for growing effect lists")
    args = p.parse_args()
    if args.child:
        child(args)
        return
    if args.joined:
        joined(46 if args.side == 10 else args.side, 20 if args.quick else 100, 3 if args.quick else 8, 2)
        return
    if args.effects_table:
        effects_table(2000 if args.quick else 20000)
        return
    if args.crossover:
        crossover(args.effects, args.quick)
        return
    if args.rows:
        rows(args.quick)
        return
    cases = [("a: 10x10x10 lattice + incident", 10, 2000 if args.quick else 20000),
             ("b: 46^3 lattice + incident", 46, 50 if args.quick else 500)]
    if args.only == "small":
        cases = cases[:1]
    elif args.only == "large":
        cases = cases[1:]
    print(f"{'scene':34s} {'threads':>7s} {'N':>7s} {'steps':>6s} {'step s':>8s} {'p-steps/s':>10s}  profile")
    for label, side, steps in cases:
        for threads in (1, 2):
            r = _child_result(side, steps, threads, args.effects)
            prof = ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in r["profile_s_per_call"].items())
            print(f"{label:34s} {threads:7d} {r['n']:7d} {r['steps']:6d} {r['step_time_s']:8.3f} "
                  f"{r['particle_steps_per_s']:10.3g}  {r['execution']}; {r['neighbour_builds']} builds; {prof}")


if __name__ == "__main__":
    main()
