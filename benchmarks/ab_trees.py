"""Two source trees of taichi-dem side by side on one scene: which is faster, with this machine's
swings shared out. Before a change stays, it is measured this way against the commit before it.

    git worktree add /tmp/before HEAD~1
    python benchmarks/ab_trees.py /tmp/before .                       # scene (a), 1 thread, 6 runs each
    python benchmarks/ab_trees.py /tmp/before . --threads 2 --reps 12
    python benchmarks/ab_trees.py /tmp/before . --side 46 --steps 500 --threads 2
    python benchmarks/ab_trees.py /tmp/before . --threads 2 --block 500 --reps 3   # the engine alone, in blocks

`--block` needs both trees to have it (bench_engine.py's `--block`, from 2026-12-22).

Each run is `benchmarks/bench_engine.py --child` of its own tree (that tree first on the import
path), in its own process; the trees take turns (A B B A A B ...), so that load from elsewhere and
the machine's slow minutes fall on both alike. It prints each run's particle-steps/s (the run's
summary, or with `--block` the engine's median block) and the medians' ratio B / A.
"""

import argparse
import os
import statistics
import sys

from tree_runs import run_in_tree


def run(tree, args):
    command = [os.path.join(tree, "benchmarks", "bench_engine.py"), "--child", "--side", str(args.side),
               "--steps", str(args.steps), "--threads", str(args.threads), "--effects", args.effects]
    if args.block:
        command += ["--block", str(args.block)]
    return run_in_tree(tree, command)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("a", help="tree A (the reference), e.g. a git worktree of the commit before")
    p.add_argument("b", help="tree B (the change)")
    p.add_argument("--side", type=int, default=10, help="lattice side: 10 is scene (a), 46 scene (b)")
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--effects", default="hertz,gravity,friction")
    p.add_argument("--reps", type=int, default=6, help="runs of each tree")
    p.add_argument("--block", type=int, default=0, help="time the engine alone in blocks of this many steps")
    args = p.parse_args()
    for tree in (args.a, args.b):
        if not os.path.isfile(os.path.join(tree, "benchmarks", "bench_engine.py")):
            sys.exit(f"{tree}: not a taichi-dem tree (no benchmarks/bench_engine.py)")
    rates = {"A": [], "B": []}
    for k in range(args.reps):
        for side in (("A", "B") if k % 2 == 0 else ("B", "A")):
            r = run(args.a if side == "A" else args.b, args)
            rates[side].append(r["particle_steps_per_s"])
            extra = f"  best block {r['best_block']:.4g}" if "best_block" in r else ""
            print(f"{side} {r['particle_steps_per_s']:.4g} particle-steps/s{extra}", flush=True)
    a, b = statistics.median(rates["A"]), statistics.median(rates["B"])
    print(f"median A {a:.4g}  B {b:.4g}  B/A {b / a:.3f}  ({args.reps} runs each, {args.threads} thread(s), "
          f"{args.side}^3 lattice, {args.steps} steps)")


if __name__ == "__main__":
    main()
