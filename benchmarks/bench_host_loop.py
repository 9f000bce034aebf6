"""What the host loop costs a run: the engine's stepping against the checks and records between
chunks (guards, energy check, outcome, track samples, thermo rows), which the stepping time of
summary.json includes. The issue's rule: outputs that are on by default must not cost
measurable stepping time.

    python benchmarks/bench_host_loop.py                                     # scene (a), default threads
    python benchmarks/bench_host_loop.py cases/paper_lattice_v0.6.toml --threads 1

The scene runs with its outputs written to a temporary folder, as `taichi-dem run` writes them.
Each part of the loop is timed around its call (after the engine has finished: `ti.sync`); the
first call of a part, which may compile a copy kernel, is counted with the rest.
"""

import argparse
import collections
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
PARTS = (("Simulation", "_advance_engine", "engine stepping"), ("Simulation", "_collect_tracks", "track samples"),
         ("Simulation", "_check_guards", "guards"), ("Simulation", "_check_energy", "energy check"),
         ("Simulation", "_update_outcome", "outcome"), ("Recorder", "after_steps", "recorder (thermo rows, files)"))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scene", nargs="?", default=os.path.join(HERE, "scenes", "lattice_impact.toml"))
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    args = p.parse_args()
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    import taichi as ti
    from taichi_dem.engine import runtime
    from taichi_dem.run import recorder, simulation
    from taichi_dem.scene import load_scene

    runtime.init("f64", threads=args.threads)
    owners = {"Simulation": simulation.Simulation, "Recorder": recorder.Recorder}
    spent, calls = collections.defaultdict(float), collections.Counter()

    def timed(cls, name):
        method = getattr(cls, name)

        def wrapper(self, *a, **k):
            t = time.perf_counter()
            try:
                return method(self, *a, **k)
            finally:
                ti.sync()
                spent[name] += time.perf_counter() - t
                calls[name] += 1
        setattr(cls, name, wrapper)

    for owner, name, _ in PARTS:
        timed(owners[owner], name)
    sim = simulation.Simulation(load_scene(args.scene))
    spent.clear()
    calls.clear()
    with tempfile.TemporaryDirectory() as out:
        summary = sim.run(out)
    stepping = summary["step_time_s"]
    print(f"{os.path.basename(args.scene)}: {summary['n_particles']:,} spheres, {summary['steps']:,} steps, "
          f"{summary['execution']} mode, stepping time {stepping:.3f} s "
          f"({summary['particle_steps_per_s']:.3g} particle-steps/s)")
    print("| part | calls | ms | ms a call | share of the stepping time |")
    print("|---|---|---|---|---|")
    host = 0.0
    for _, name, label in PARTS:
        ms = spent[name] * 1e3
        if name != "_advance_engine":
            host += ms
        print(f"| {label} | {calls[name]} | {ms:.1f} | {ms / max(calls[name], 1):.2f} | {ms / 1e3 / stepping:.1%} |")
    print(f"host loop besides the engine: {host:.1f} ms, {host / 1e3 / stepping:.1%} of the stepping time")


if __name__ == "__main__":
    sys.exit(main())
