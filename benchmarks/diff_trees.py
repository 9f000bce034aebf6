"""How far two source trees of taichi-dem agree on one scene: every field of the engine's final state,
bit for bit or to what relative difference, and the run's outcome. For a change of arithmetic or
summation order, the rule is agreement to 1e-12 relative and the paper's outcomes unchanged.

    git worktree add /tmp/before HEAD~1
    python benchmarks/diff_trees.py /tmp/before . cases/paper_lattice_v0.6.toml
    python benchmarks/diff_trees.py /tmp/before . benchmarks/scenes/lattice_impact.toml --threads 1

Each tree runs the scene in its own process (that tree first on the import path) with no output
folder. Per field: `identical`, or the largest difference over the largest magnitude of the first
tree's values.
"""

import argparse
import json
import os
import tempfile

import numpy as np

from tree_runs import run_in_tree


def child(scene_path, out, threads):
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    from taichi_dem.engine import runtime
    from taichi_dem.run.simulation import Simulation
    from taichi_dem.scene import load_scene

    runtime.init("f64", threads=threads)
    sim = Simulation(load_scene(scene_path))
    summary = sim.run()
    np.savez(out, **{name.replace(".", "__"): value for name, value in sim.engine.snapshot().items()})
    outcome = summary.get("outcome") or {}
    incident = outcome.get("incident") or {}
    print("RESULT " + json.dumps({"steps": summary["steps"], "decided_time": outcome.get("decided_time"),
                                  "ejected": outcome.get("ejected_count"), "stuck": incident.get("stuck"),
                                  "rebound_speed": incident.get("rebound_speed")}))


def run(tree, scene_path, out, threads):
    return run_in_tree(tree, [os.path.abspath(__file__), "--child", os.path.abspath(scene_path), out,
                              "--threads", str(threads)])


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("a", nargs="?")
    p.add_argument("b", nargs="?")
    p.add_argument("scene", nargs="?")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--child", nargs=2, metavar=("SCENE", "OUT"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        child(args.child[0], args.child[1], args.threads)
        return
    if not (args.a and args.b and args.scene):
        p.error("give two trees and a scene file")
    with tempfile.TemporaryDirectory() as work:
        results, states = [], []
        for k, tree in enumerate((args.a, args.b)):
            out = os.path.join(work, f"{k}.npz")
            results.append(run(tree, args.scene, out, args.threads))
            states.append(np.load(out))
        a, b = states
        print(f"{os.path.basename(args.scene)}, {args.threads} thread(s): A = {args.a}, B = {args.b}")
        for key in ("steps", "decided_time", "ejected", "stuck", "rebound_speed"):
            x, y = results[0][key], results[1][key]
            same = "same" if x == y else "DIFFERENT"
            if x != y and isinstance(x, float) and isinstance(y, float):
                same = f"differ by {abs(y - x) / max(abs(x), 1e-300):.2g} relative"
            print(f"  {key:14s} A {results[0][key]!s:24s} B {results[1][key]!s:24s} {same}")
        for name in sorted(set(a.files) & set(b.files)):
            x, y = a[name], b[name]
            label = name.replace("__", ".")
            if x.shape != y.shape:
                print(f"  {label:40s} shapes differ: {x.shape} and {y.shape}")
            elif x.tobytes() == y.tobytes():
                print(f"  {label:40s} identical")
            elif x.dtype.kind == "f":
                scale = float(np.max(np.abs(x))) or 1.0
                print(f"  {label:40s} max |B - A| = {float(np.max(np.abs(x - y))):.3g}, "
                      f"{float(np.max(np.abs(x - y))) / scale:.3g} of the largest |A|")
            else:
                print(f"  {label:40s} differs in {int(np.count_nonzero(x != y))} entries")
        for name in sorted(set(a.files) ^ set(b.files)):
            print(f"  {name.replace('__', '.'):40s} in one tree only")


if __name__ == "__main__":
    main()
