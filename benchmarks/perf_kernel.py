"""Where the stepping kernel spends its time, instruction by instruction: a `perf` sampling profile
of the engine's generated machine code (Linux, `perf` installed: `apt-get install linux-perf` or
`linux-tools`; as root or with perf_event_paranoid <= 1).

    python benchmarks/perf_kernel.py                          # scene (a), 1 thread
    python benchmarks/perf_kernel.py --threads 2 --effects hertz,gravity,tangential_spring,rotation
    python benchmarks/perf_kernel.py --top 30 --context 12

Taichi compiles kernels in memory, so perf cannot name them: this script steps scene (a) (as
bench_engine.py builds it) under `perf record -p` of its own process, then copies its executable
anonymous memory (the generated code) and maps each sample onto it with objdump. It prints the
share of samples in the hottest 64-byte blocks and the hottest instructions with the code around
them. A long-latency instruction (a square root, a division, a load that misses) shows its
samples on the instruction after it.
"""

import argparse
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--effects", default="hertz,gravity,friction")
    p.add_argument("--steps", type=int, default=60000)
    p.add_argument("--top", type=int, default=12, help="hottest instructions shown")
    p.add_argument("--context", type=int, default=6, help="instructions shown before each")
    args = p.parse_args()
    for tool in ("perf", "objdump"):
        if shutil.which(tool) is None:
            sys.exit(f"{tool} not found: this profile needs Linux perf and binutils")
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    from taichi_dem.engine import runtime
    from taichi_dem.run.simulation import Simulation
    from taichi_dem.scene import scene_from_dict
    import bench_engine

    runtime.init("f64", threads=args.threads)
    effects = args.effects.split(",")
    Simulation(scene_from_dict(bench_engine.scene_dict(10, effects, 2000))).run()   # compiles
    sim = Simulation(scene_from_dict(bench_engine.scene_dict(10, effects, args.steps)))
    work = tempfile.mkdtemp(prefix="perf_kernel_")
    data = os.path.join(work, "perf.data")
    perf = subprocess.Popen(["perf", "record", "-o", data, "-F", "4000", "-p", str(os.getpid())],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    summary = sim.run()
    perf.send_signal(2)
    perf.wait()
    regions = []
    with open("/proc/self/maps") as maps, open("/proc/self/mem", "rb") as mem:
        for line in maps:
            fields = line.split()
            if "x" in fields[1] and len(fields) < 6:          # executable, anonymous: generated code
                lo, hi = (int(v, 16) for v in fields[0].split("-"))
                mem.seek(lo)
                path = os.path.join(work, f"{lo:x}.bin")
                with open(path, "wb") as f:
                    f.write(mem.read(hi - lo))
                regions.append((lo, hi, path))
    report = subprocess.run(["perf", "report", "-i", data, "--sort", "sym", "--stdio"], capture_output=True, text=True)
    samples = {}
    for m in re.finditer(r"^\s*([\d.]+)%\s+\[\.\]\s+0x([0-9a-f]+)", report.stdout, re.MULTILINE):
        samples[int(m.group(2), 16)] = float(m.group(1))
    inside = {a: v for a, v in samples.items() if any(lo <= a < hi for lo, hi, _ in regions)}
    print(f"scene (a), {args.threads} thread(s), {args.effects}: {summary['particle_steps_per_s']:.3g} "
          f"particle-steps/s; {sum(inside.values()):.1f} % of the samples in generated code")
    if not inside:
        sys.exit("no samples in generated code (perf may lack permission: perf_event_paranoid)")
    top_region = max(regions, key=lambda r: sum(v for a, v in inside.items() if r[0] <= a < r[1]))
    lo, _, path = top_region
    dis = subprocess.run(["objdump", "-D", "-b", "binary", "-m", "i386:x86-64", f"--adjust-vma={hex(lo)}", path],
                         capture_output=True, text=True).stdout
    code = [(int(l.split(":")[0], 16), l.split("\t", 2)[-1].strip()) for l in dis.splitlines() if ":\t" in l]
    blocks = collections.Counter()
    for a, v in inside.items():
        blocks[a >> 6] += v
    print("hottest 64-byte blocks: " + ", ".join(f"{b << 6:#x} {v:.1f} %" for b, v in blocks.most_common(8)))
    where = {a: k for k, (a, _) in enumerate(code)}
    for a, v in sorted(inside.items(), key=lambda kv: -kv[1])[:args.top]:
        if a not in where:
            continue
        k = where[a]
        print(f"\n{v:.2f} % at {a:#x}:")
        for b, text in code[max(0, k - args.context):k + 2]:
            print(f"  {inside.get(b, 0.0):5.2f}  {b:#x}  {text}")
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
