"""Time to build random beds at porosity 0.48 with the default size distribution.

Targets (2-core machine): 4,000 spheres under 5 s, 100,000 spheres under
2 minutes.  Prints wall time, achieved bulk porosity, largest overlap and
the work done for each size.

    python benchmarks/bench_packing.py            # 4,000 and 100,000 spheres
    python benchmarks/bench_packing.py --quick    # 4,000 spheres only
"""

import argparse
import time

from packing import random_bed

POROSITY = 0.48
CASES = ((4_000, 5.0), (100_000, 120.0))


def run_case(n, target_seconds, seed):
    start = time.perf_counter()
    bed = random_bed(porosity=POROSITY, n=n, seed=seed)
    seconds = time.perf_counter() - start
    achieved = bed.params["achieved"]
    verdict = "ok" if seconds < target_seconds else "SLOW"
    print(
        f"n = {n:>7d}: {seconds:7.2f} s (target < {target_seconds:.0f} s, {verdict}), "
        f"bulk porosity {achieved['bulk_porosity']:.4f} (target {POROSITY}), "
        f"largest overlap {achieved['max_overlap_ratio']:.4f} d, "
        f"{achieved['relaxation_steps']} relaxation steps, {achieved['height_corrections']} height corrections"
    )
    return seconds < target_seconds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the 4,000-sphere bed")
    parser.add_argument("--seed", type=int, default=0, help="seed of the beds (default 0)")
    arguments = parser.parse_args(argv)
    cases = CASES[:1] if arguments.quick else CASES
    all_fast = all([run_case(n, target, arguments.seed) for n, target in cases])
    return 0 if all_fast else 1


if __name__ == "__main__":
    raise SystemExit(main())
