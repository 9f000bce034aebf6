"""Taichi initialisation: once per process.

A second `ti.init` destroys every field of the first and can crash the process (TAICHI.md sec. 7),
so the precision and thread count of a process are fixed by the first scene it runs. Runs that
need another precision go through the command line, one process each.

Taichi prints its banner when it is imported (`[Taichi] version ...`) and when it starts
(`[Taichi] Starting on arch=...`); callers check their input on the host before calling `init`,
so that a refusal is the only line printed.

`TAICHI_DEM_QUICK_COMPILE=1` turns off Taichi's own IR optimisations (`advanced_optimization`;
LLVM still optimises the code it is given): kernels compile faster, and without fast-math nothing
reorders floating-point arithmetic, so the bits are the same (the golden digests of
tests/periodic/test_walled_unchanged.py, recorded without it, pass with it). It also shortens the
source positions Taichi records while it reads a kernel (`_short_source_positions`). The tests set
it; a run of minutes gains nothing from it (README, "Quick start").
"""

import contextlib
import os
import sys
import tempfile

from ..errors import SceneError

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

_initialised = None   # (arch, precision, threads) of this process
MAX_THREADS = 1024    # more CPU threads than any machine here has; Taichi would try to start them all
CPU_ARCHS = ("x64", "arm64")   # what Taichi runs on when it falls back from a missing device


def host_real(real):
    """The numpy dtype of a run's reals, from its precision ("f64", "f32") or its Taichi type:
    arrays loaded into fields in their own precision raise no precision warning, and copies
    handed back to the host come in the fields' precision."""
    import numpy as np

    return np.float32 if str(real) == "f32" else np.float64


def init(precision="f64", threads=None, arch="cpu"):
    """Initialise Taichi, or check that the existing initialisation matches.

    An `arch` other than cpu whose device this machine lacks is refused (SceneError), where Taichi
    would fall back to the CPU with only a warning."""
    global _initialised
    wanted = (arch, precision, threads)
    if _initialised is not None:
        if _initialised[1] != precision or (threads is not None and _initialised[2] not in (None, threads)) \
                or _initialised[0] != arch:
            raise RuntimeError(
                f"Taichi is already initialised with arch={_initialised[0]}, precision={_initialised[1]}, "
                f"threads={_initialised[2]} in this process; run the scene with precision={precision!r} "
                f"in its own process (taichi-dem run)")
        return
    if arch == "cpu":
        _start(precision, threads, arch)
    else:
        # only a started Taichi knows whether the device is there: what it prints meanwhile (banner,
        # fallback warning) is held back, so a refusal is the only line
        with _output_held_unless_raised():
            actual = _start(precision, threads, arch)
            if actual in CPU_ARCHS:
                raise SceneError(f"--arch {arch}: Taichi finds no {arch} device on this machine and would run on "
                                 f"the CPU ({actual}); run with --arch cpu, or on a machine with that device")
    _initialised = wanted


def _start(precision, threads, arch):
    """ti.init; returns the name of the arch Taichi started on."""
    import taichi as ti
    from taichi.lang import impl

    kwargs = {"arch": getattr(ti, arch), "default_fp": ti.f64 if precision == "f64" else ti.f32,
              "default_ip": ti.i32, "log_level": ti.WARN, "fast_math": False}
    if os.environ.get("TAICHI_DEM_QUICK_COMPILE") == "1":
        kwargs["advanced_optimization"] = False
        _short_source_positions()
    if threads is not None:
        kwargs["cpu_max_num_threads"] = int(threads)
    ti.init(**kwargs)
    return str(impl.current_cfg().arch).rsplit(".", 1)[-1]


def _short_source_positions():
    """Taichi (1.7) reads a kernel's Python source into its IR and, for every name in it, writes a
    message that underlines the name with carets, line by line through a TextWrapper: about 1.3 s
    of the ~4.6 s a new engine takes to compile (cProfile, 2-core AMD EPYC). Here the message keeps
    the file, line, function and source line, which is what a compile error needs to be found."""
    try:
        from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    except ImportError:            # another Taichi layout: keep its own messages
        return
    if not hasattr(ASTTransformerContext, "get_pos_info"):
        return

    def get_pos_info(self, node):
        return (f'File "{self.file}", line {node.lineno + self.lineno_offset}, in {self.func.func.__name__}:\n'
                f"{self.src[node.lineno - 1]}\n")

    ASTTransformerContext.get_pos_info = get_pos_info


@contextlib.contextmanager
def _output_held_unless_raised():
    """Hold what file descriptors 1 and 2 receive (Taichi's C++ logger writes to them directly) and
    pass it on when the block ends normally; drop it when the block raises."""
    held = []
    passed = False
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        for fd in (1, 2):
            spool = tempfile.TemporaryFile()
            held.append((fd, os.dup(fd), spool))
            os.dup2(spool.fileno(), fd)
        yield
        passed = True
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, saved, spool in held:
            os.dup2(saved, fd)
            os.close(saved)
            if passed:
                spool.seek(0)
                os.write(fd, spool.read())
            spool.close()
