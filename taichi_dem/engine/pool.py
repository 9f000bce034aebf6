"""Engines kept for reuse within one process, so that a configuration compiles once.

An engine's kernels, and Taichi's copy kernels for each of its fields, take 3-6 s to compile, and
Taichi's offline cache cannot serve a second engine of the same process (its fields are new).
A script or a test session that runs the same configuration again (a parameter study in one
process) gets back an engine whose Simulation is gone, reset to the start of a new one: every
field zeroed, as Taichi allocates them, and the new scene's walls and coefficients loaded. The
results are those of a new engine, bit for bit (tests/test_engine_pool.py).

Engines are never freed (Taichi keeps every field of a process until it ends), so reuse also
keeps a long process from growing with every run.
"""

import gc
import weakref

_engines = {}      # layout key -> engines built for it, each with the weak reference to its owner


def acquire(cfg, walls, wall_material, pair_tables, owner):
    """An engine for `cfg` owned by `owner` (a Simulation): a free one of the same layout, reset,
    else a new one. An engine is free once its owner has been garbage-collected."""
    from .engine import Engine

    if owner is None:                   # an engine made outside a Simulation is its caller's alone
        return Engine(cfg, walls, wall_material, pair_tables)
    key = (cfg, len(walls), tuple(pair_tables))
    built = _engines.setdefault(key, [])
    if built and all(engine.owner() is not None for engine in built):
        gc.collect()                    # a finished Simulation in a reference cycle waits for the collector
    for engine in built:
        if engine.owner() is None:
            engine.reset(walls, wall_material, pair_tables)
            engine.owner = weakref.ref(owner)
            return engine
    engine = Engine(cfg, walls, wall_material, pair_tables)
    engine.owner = weakref.ref(owner)
    built.append(engine)
    return engine
