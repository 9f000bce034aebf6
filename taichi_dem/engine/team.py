"""A team of CPU threads stepping a serial-mode scene inside one kernel launch.

Serial mode keeps every loop of many steps in one launch, because each parallel loop costs a
wake-up of the thread pool and a small scene's step is short (README, "Execution modes").
A team keeps that one launch and still uses T threads: the launch's one parallel loop has exactly
T tasks, each runs the whole chunk of steps on its own slice of particles, and the phases of a
step are separated by a spin barrier on an integer atomic. Each particle is computed by the same
code in the same order as on one thread, so the results are the same, bit for bit, on any team
size.

Every branch that decides whether a thread reaches the next barrier must come out the same on
all threads: the engine reads such a value (the guard) only between two barriers with nothing
written to it in between, or asks only for trips up to the present step, which a member already
in the next step cannot add to.

Two facts of Taichi 1.7.4's CPU runtime shape this. A parallel range-for of 512 iterations or
fewer ran on one thread in every block size tried (1 to 256; 2-core AMD EPYC, 2026-12-22), so the
loop has 512 iterations per member and only the first of each block works. And a spin barrier
with more members than threads taking part would wait for ever, so `team_size` runs a bounded
hand-shake once per process and steps on fewer members (at the last, one) when it fails.
"""

import functools
import os

import taichi as ti

BLOCK = 512               # iterations of the launch loop per member (one pool task each)
MIN_PER_MEMBER = 250      # particles per member below which another member costs more than it saves
PROBE_SPINS = 1 << 28     # how long the hand-shake waits for the other members, at most


@ti.data_oriented
class Team:
    """Members 0..size-1 of one launch, each with its slice of the particles; `sync` is the
    barrier (parallel mode uses the slices alone, with barrier=False: no member waits)."""

    def __init__(self, n, size, barrier=True):
        self.n = n
        self.size = size
        if size > 1 and barrier:
            self.arrived = ti.field(ti.i64, ())           # barrier arrivals since the engine was made
            self.generation = ti.field(ti.i64, size)      # barriers each member has passed

    @property
    def launch_size(self):
        return self.size * BLOCK

    @ti.func
    def member(self, g):
        """Member number of the launch loop's iteration g, or -1 for an idle iteration."""
        m = -1
        if g % BLOCK == 0:
            m = g // BLOCK
        return m

    @ti.func
    def span(self, m):
        """(first, one past the last) particle of member m's slice."""
        return m * self.n // self.size, (m + 1) * self.n // self.size

    @ti.func
    def leads(self, m):
        return m == 0

    @ti.func
    def sync(self, m):
        """Wait until every member has reached this barrier."""
        if ti.static(self.size > 1):
            passed = self.generation[m] + 1
            self.generation[m] = passed
            ti.atomic_add(self.arrived[None], 1)
            while ti.atomic_add(self.arrived[None], 0) < passed * self.size:
                pass


@ti.func
def meet(arrived: ti.template(), size: ti.template(), max_spins: ti.template()):
    """One task's arrival at a bounded meeting of `size` tasks (`arrived`: a 0-d i32 field at 0
    before it): waits until all have arrived or max_spins have passed; whether all arrived."""
    ti.atomic_add(arrived[None], 1)
    spins = 0
    while ti.atomic_add(arrived[None], 0) < size and spins < max_spins:
        spins += 1
    return ti.atomic_add(arrived[None], 0) >= size


def tasks_kernel(size, block, task):
    """A kernel whose launch runs `task(k)` for k = 0..size-1 as `size` pool tasks of `block`
    iterations each (only the first of each works; see the module's note on 512)."""

    @ti.kernel
    def launch():
        ti.loop_config(block_dim=block)
        for g in range(size * block):
            if g % block == 0:
                task(g // block)

    return launch


@functools.cache
def _members_meet(size):
    """True when `size` tasks of one launch run at the same time (each waits, boundedly, for all)."""
    arrived = ti.field(ti.i32, ())
    met = ti.field(ti.i32, size)

    @ti.func
    def hand_shake(k):
        met[k] = ti.cast(meet(arrived, size, PROBE_SPINS), ti.i32)

    tasks_kernel(size, BLOCK, hand_shake)()
    return bool(met.to_numpy().all())


def usable_cpus():
    """CPUs this process may run on (its affinity mask where the system has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def pool_threads():
    """Threads that take part in a parallel loop: the process's CPU threads (Taichi's
    `cpu_max_num_threads`), at most one per usable CPU; 1 off the CPU."""
    from taichi.lang import impl

    cfg = impl.current_cfg()
    if str(cfg.arch).rsplit(".", 1)[-1] not in ("x64", "arm64"):
        return 1
    return min(int(cfg.cpu_max_num_threads), usable_cpus())


def team_size(n):
    """Members for a serial-mode scene of n particles: the pool's threads, at most one per
    MIN_PER_MEMBER particles, and 1 when the members do not run at the same time."""
    size = min(pool_threads(), max(1, n // MIN_PER_MEMBER))
    while size > 1 and not _members_meet(size):
        size -= 1
    return size


SLICES_PER_THREAD = 2     # parallel mode's pair-once slices per CPU thread (engine/interactions.py)
# Pair-once records kept per slice (a power of 2). In a 46^3 lattice a partner comes up to ~6,300
# records after its owner: 2^13 records of 72 bytes (590 kB per slice) were faster there than
# 2^14 or a ring as long as all pairs (in-process A/B, 2-core AMD EPYC, 2026-12-22).
PAIR_RING = 1 << 13


def parallel_slices(n):
    """Pair-once slices of a parallel-mode scene on the CPU: a few per thread, so that a thread
    slowed by other load does not hold up the rest (a pair across two slices is evaluated by
    both of its particles, so fewer slices mean less work)."""
    from taichi.lang import impl

    return max(1, min(n, SLICES_PER_THREAD * int(impl.current_cfg().cpu_max_num_threads)))
