"""Test session setup: Taichi is initialised once per process (f64, 1 thread, cache in the repo)."""

import os
from pathlib import Path

import pytest

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
# Taichi's IR optimisations off: the same bits, kernels compile faster (engine/runtime.py); the
# command-line runs the tests start inherit it.
os.environ.setdefault("TAICHI_DEM_QUICK_COMPILE", "1")
# One Taichi cache per test worker (pytest-xdist runs two): processes sharing a cache contend for
# its lock and skip writing it. The controller fixes the root before it starts the workers, which
# inherit it; subprocesses started by the tests inherit their worker's cache.
os.environ.setdefault("TAICHI_DEM_TEST_CACHE_ROOT", os.environ.get(
    "TI_OFFLINE_CACHE_FILE_PATH", str(Path(__file__).resolve().parent.parent / ".ti_cache")))
os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = str(Path(os.environ["TAICHI_DEM_TEST_CACHE_ROOT"])
                                               / os.environ.get("PYTEST_XDIST_WORKER", "main"))

# One thread per worker process: the two workers (pytest-xdist) fill the 2 cores. More would share
# them, and a serial-mode team (engine/team.py) spins while a member waits for one that is not
# running; tests/test_team.py runs its team in a 2-thread process of its own.
THREADS = 1


@pytest.fixture(scope="session")
def taichi_runtime():
    from taichi_dem.engine import runtime

    runtime.init("f64", threads=THREADS)
    return runtime
