"""Runs a study starts end with the process that started them.

A sweep (or an accuracy study) runs each grid point as a `taichi-dem run` subprocess. If the sweep
is killed outright (SIGKILL, the OOM killer, a Dask worker that dies), nothing stops its runs: they
would go on writing into run folders that the next sweep on the same folder cleans and runs
again, two processes writing one folder. So the study passes its pid in PARENT_ENV and the run asks
the kernel (Linux prctl PR_SET_PDEATHSIG) to be killed when that parent goes; a parent already gone
by then ends the run at once. Elsewhere (no prctl) runs live on as before.
"""

import os
import signal

PARENT_ENV = "TAICHI_DEM_PARENT_PID"
PR_SET_PDEATHSIG = 1          # <linux/prctl.h>


def child_env(env=None):
    """The environment for a run started by this process: its own, plus this process's pid."""
    return dict(os.environ if env is None else env, **{PARENT_ENV: str(os.getpid())})


def die_with_parent():
    """In a run started by a study: be killed when the study ends (no-op in any other process)."""
    parent = os.environ.pop(PARENT_ENV, None)     # not inherited further: a grandchild has another parent
    if parent is None or not parent.isdigit():
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            return
    except (OSError, AttributeError):
        return
    # The parent may have died between starting this process and the prctl call.
    if os.getppid() != int(parent):
        os.kill(os.getpid(), signal.SIGKILL)
