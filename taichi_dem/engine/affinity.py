"""The threads that step a scene on the CPU bound to cores, one each, as `mpirun` binds its ranks.

A serial-mode team's members wait for each other at spin barriers several times a step, so a
member that the operating system moves between cores, or wakes on a core that another member is
using, holds up the whole team; parallel mode's loops wait for their slowest thread too. LIGGGHTS' ranks
are bound by Open MPI's default. Measured effects: README, "Against LIGGGHTS".

Taichi does not say which of its pool's threads run a launch's tasks, so a probe launch finds
them: its tasks meet, then each runs a chain of a few milliseconds, and the threads whose CPU time
grew by far the most are the ones (Linux: /proc/self/task/<tid>/schedstat). Binding is done only
where it is safe:
- on Linux, where a thread's affinity can be set;
- when the threads take every CPU this process may run on (`os.sched_getaffinity`), and the pool
  has no other thread that takes part, so that processes sharing a machine with fewer threads
  each (a sweep's runs) are never bound;
- when the probe singles out one thread per task;
- unless TAICHI_DEM_BIND=0.
Otherwise nothing is bound. The results are the same bits either way; `summary.bound_cpus` lists
the cores (empty when nothing is bound).
"""

import functools
import os
import threading

import taichi as ti

from .team import meet, pool_threads, tasks_kernel

PROBE_SPINS = 1 << 21    # each member's spin in the probe: a few milliseconds of one core


def _cpu_time_ns():
    """CPU time of each thread of this process, ns."""
    times = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/schedstat") as f:
                times[int(tid)] = int(f.read().split()[0])
        except (OSError, ValueError, IndexError):       # a thread that ended meanwhile
            pass
    return times


@functools.cache
def _probe_kernel(size, block):
    """A launch of `size` tasks that meet (each waits, boundedly, for all: one thread could
    otherwise run them one after the other) and then each run a chain of PROBE_SPINS dependent
    floating-point steps (a few milliseconds of one core); and the meeting's counter."""
    arrived = ti.field(ti.i32, ())
    sink = ti.field(ti.f64, size)

    @ti.func
    def probe(k):
        meet(arrived, size, PROBE_SPINS * 64)
        x = 0.0
        for _ in range(PROBE_SPINS):
            x = x * 0.999999 + 1.0
        sink[k] = x

    return tasks_kernel(size, block, probe), arrived


def _probe(size, block):
    kernel, arrived = _probe_kernel(size, block)
    arrived[None] = 0
    kernel()
    ti.sync()


def members(size, block, probe=_probe):
    """Thread ids of the pool threads that run a launch's `size` tasks, or None when the probe
    does not single them out (CPU time of the busiest `size` threads against the rest)."""
    main = threading.get_native_id()
    probe(size, block)                     # compiles (on this thread)
    before = _cpu_time_ns()
    probe(size, block)
    after = _cpu_time_ns()
    grown = sorted(((after[t] - before.get(t, 0), t) for t in after if t != main), reverse=True)
    if len(grown) < size:
        return None
    busy, rest = grown[:size], grown[size:]
    quietest_member = busy[-1][0]
    busiest_other = rest[0][0] if rest else 0
    if quietest_member <= 0 or busiest_other * 4 > quietest_member:
        return None
    return sorted(t for _, t in busy)


@functools.cache
def bind_threads(size, block):
    """Bind the `size` threads that run a launch's tasks (of `block` iterations each), one per
    core of this process's CPUs; the cores bound, in order (an empty tuple when nothing is bound:
    see the module's rules)."""
    if size < 2 or os.environ.get("TAICHI_DEM_BIND", "1") == "0":
        return ()
    if not (hasattr(os, "sched_setaffinity") and os.path.isdir("/proc/self/task")):
        return ()
    cpus = sorted(os.sched_getaffinity(0))
    if size != len(cpus) or pool_threads() != len(cpus):   # every pool thread steps: none left free
        return ()
    threads = members(size, block)
    if threads is None:
        return ()
    try:
        for tid, cpu in zip(threads, cpus):
            os.sched_setaffinity(tid, {cpu})
    except OSError:                        # not allowed here: leave every thread as it was
        for tid in threads:
            try:
                os.sched_setaffinity(tid, cpus)
            except OSError:
                pass
        return ()
    return tuple(cpus)
