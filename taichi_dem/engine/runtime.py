"""Taichi initialisation: once per process.

A second `ti.init` destroys every field of the first and can crash the process (TAICHI.md sec. 7),
so the precision and thread count of a process are fixed by the first scene it runs. Runs that
need another precision go through the command line, one process each.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

_initialised = None   # (arch, precision, threads) of this process
MAX_THREADS = 1024    # more CPU threads than any machine here has; Taichi would try to start them all


def init(precision="f64", threads=None, arch="cpu"):
    """Initialise Taichi, or check that the existing initialisation matches."""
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
    import taichi as ti

    kwargs = {"arch": getattr(ti, arch), "default_fp": ti.f64 if precision == "f64" else ti.f32,
              "default_ip": ti.i32, "log_level": ti.WARN, "fast_math": False}
    if threads is not None:
        kwargs["cpu_max_num_threads"] = int(threads)
    ti.init(**kwargs)
    _initialised = wanted

