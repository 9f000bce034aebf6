"""When the threads that step a scene are bound to cores (engine/affinity.py), and when they are
left alone. The binding itself, on real threads, is checked in the team's own process
(tests/test_team.py); here the rules run with the system calls replaced, so that this test
process's threads are never touched."""

import os

import pytest

from taichi_dem.engine import affinity

bind = affinity.bind_threads.__wrapped__          # the rules, without the per-process cache


@pytest.fixture
def calls(monkeypatch):
    """A machine of 2 CPUs whose members are threads 101 and 102; records each binding."""
    made = []
    monkeypatch.delenv("TAICHI_DEM_BIND", raising=False)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    monkeypatch.setattr(os, "sched_setaffinity", lambda tid, cpus: made.append((tid, set(cpus))), raising=False)
    monkeypatch.setattr(os.path, "isdir", lambda path: True)
    monkeypatch.setattr(affinity, "members", lambda size, block: [101, 102][:size])
    monkeypatch.setattr(affinity, "pool_threads", lambda: 2)
    return made


def test_binds_one_member_per_core(calls):
    assert bind(2, 512) == (0, 1)
    assert calls == [(101, {0}), (102, {1})]


@pytest.mark.parametrize("why", ["one member", "opted out", "fewer members than CPUs", "members unknown",
                                 "more pool threads than CPUs"])
def test_binds_nothing(calls, monkeypatch, why):
    size = 2
    if why == "one member":
        size = 1
    elif why == "opted out":
        monkeypatch.setenv("TAICHI_DEM_BIND", "0")
    elif why == "fewer members than CPUs":          # e.g. one of a sweep's runs sharing the machine
        monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    elif why == "members unknown":
        monkeypatch.setattr(affinity, "members", lambda size, block: None)
    else:                                           # a cpuset smaller than the machine: Taichi's pool is larger
        monkeypatch.setattr(affinity, "pool_threads", lambda: 4)
    assert bind(size, 512) == ()
    assert calls == []


def test_refused_binding_leaves_every_thread_free(calls, monkeypatch):
    def refuse_second(tid, cpus):
        if tid == 102 and len(cpus) == 1:
            raise PermissionError("not allowed")
        calls.append((tid, set(cpus)))

    monkeypatch.setattr(os, "sched_setaffinity", refuse_second)
    assert bind(2, 512) == ()
    assert calls == [(101, {0}), (101, {0, 1}), (102, {0, 1})]    # 101 bound, then both set free


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="reads Linux's per-thread CPU times")
def test_members_unknown_when_no_thread_ran_the_probe():
    """A probe that runs nothing singles out no thread (this process's real threads are read,
    not changed)."""
    assert affinity.members(2, 512, probe=lambda size, block: None) is None
