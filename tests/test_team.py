"""Serial mode on a team of threads (engine/team.py): every member steps its slice of particles in
one launch, with barriers between the phases; the result is the one-thread result, bit for bit.

The team runs in a process of its own on 2 threads (`python tests/test_team.py OUT CASE...`; the
session has one, conftest.THREADS), beside parallel mode in the same process: parallel mode
equals serial mode on one thread bit for bit (tests/test_contact_loop.py), except after a trip in
a drift (see CASES). Its own process also
lets a timeout turn a barrier that never opens into a failure. A scene of 8^3 + 1 = 513 spheres
is two slices of at least team.MIN_PER_MEMBER.
"""

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
_ALIVE = []
SIDE = 8
FIELDS = ("position", "velocity", "force", "angular_velocity", "torque", "n_contacts", "max_overlap")
# The drift case: dt 2e-9 s, the incident 10 um above the bed at 5 m/s, falling under gravity; it
# moves (5 m/s + g t) dt per step and trips the displacement guard in a step's drift after about
# 1 us (~500 steps), before it lands. Parallel mode's host loop goes on after such a trip where
# serial mode stops (a difference of the modes, not of the team), so that case is checked
# against serial mode on one thread in the same process.
DRIFT_RATIO = (5.0 + 9.81 * 1e-6) * 2e-9 / 27e-6

# case: (integrator, guards, reference mode, simulation and impact settings)
CASES = {"verlet": ("velocity_verlet", {}, "parallel", {}, {}),        # the guard is read after the forces
         "verlet_tripped": ("velocity_verlet", {"max_overlap_ratio": 2e-3}, "parallel", {}, {}),   # in the forces
         "verlet_drift_tripped": ("velocity_verlet", {"max_step_displacement": DRIFT_RATIO}, "serial_alone",
                                  {"dt": 2e-9}, {"height": 1e-5}),
         "euler": ("symplectic_euler", {}, "parallel", {}, {})}        # ... after the drift


def _run(execution, integrator, guards, reference, simulation, impact):
    from builders import lattice_impact
    from taichi_dem import Simulation, scene_from_dict
    from taichi_dem.engine import engine as engine_module
    from taichi_dem.engine import affinity
    from taichi_dem.errors import GuardTrip

    raw = lattice_impact(n=SIDE, speed=5.0, end_time=2.5e-6, offset=(0.0, 0.0),
                         effects=("hertz", "gravity", "tangential_spring", "rotation"),
                         simulation={"execution": "serial" if execution == "serial_alone" else execution,
                                     "integrator": integrator, "stop_when_decided": False,
                                     "skin": 1e-7, **simulation},          # a rebuild every 50 nm of travel
                         bed={"settle": False}, output={"track_every": 3}, guards=guards, impact=impact)
    team_size = engine_module.team_size
    if execution == "serial_alone":
        engine_module.team_size = lambda n: 1
    try:
        sim = Simulation(scene_from_dict(raw))
    finally:
        engine_module.team_size = team_size
    _ALIVE.append(sim)           # no engine goes back to the pool: the next run builds its own
    linux = os.path.isdir("/proc/self/task") and hasattr(os, "sched_getaffinity")
    cpu_before = affinity._cpu_time_ns() if linux else {}
    try:
        status = sim.run()["status"]
    except GuardTrip:
        status = "tripped"
    cpu_after = affinity._cpu_time_ns() if linux else {}
    engine = sim.engine
    arrays = {name: getattr(engine.state, name).to_numpy() for name in FIELDS}
    arrays.update({f"history.{f.name}": getattr(engine.history.value, f.name).to_numpy() for f in engine.history.fields})
    arrays["step"] = np.array(int(engine.step[None]))
    arrays["tracks"] = np.array([row[2:] for row in sim.track_rows], dtype=np.float64)
    report = {"team": engine.team.size, "status": status, "builds": int(engine.neighbours.builds[None]),
              "energy": engine.energy(), "trip": engine.guard.decode()}
    if execution == "serial" and linux:
        # the pool threads that worked hardest through the run (the main thread compiles and runs
        # the host loop), against those bound to one core each
        pool = [t for t in cpu_after if t != threading.get_native_id()]
        grown = sorted(pool, key=lambda t: cpu_after[t] - cpu_before.get(t, 0), reverse=True)
        bound = sorted(t for t in cpu_after if len(os.sched_getaffinity(t)) == 1)
        threads = {"bound_cpus": list(engine.bound_cpus), "allowed": sorted(os.sched_getaffinity(0)),
                   "busiest": sorted(grown[:engine.team.size]), "bound": bound,
                   "bound_to": sorted(next(iter(os.sched_getaffinity(t))) for t in bound)}
        return arrays, report, threads
    return arrays, report, None


def main(out, cases):
    """In a 2-thread process: each case in serial mode (a team) and in parallel mode."""
    sys.path.insert(0, str(HERE))
    from taichi_dem.engine import runtime, team

    runtime.init("f64", threads=2)
    reports = {"team_size": {"large": team.team_size(2 * team.MIN_PER_MEMBER),
                             "small": team.team_size(2 * team.MIN_PER_MEMBER - 1)}}
    for case in cases:
        for execution, name in (("serial", "serial"), (CASES[case][2], "reference")):
            arrays, reports[f"{case}.{name}"], threads = _run(execution, *CASES[case])
            if threads is not None:
                reports["threads"] = threads
            np.savez(Path(out) / f"{case}.{name}.npz", **arrays)
    (Path(out) / "reports.json").write_text(json.dumps(reports))


def _team_runs(out, cases):
    if (os.cpu_count() or 1) < 2:
        pytest.skip("a team needs 2 cores")
    # a member that missed a barrier would wait for ever: the timeout turns that into a failure
    done = subprocess.run([sys.executable, __file__, str(out), *cases], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return out, json.loads((out / "reports.json").read_text())


@pytest.fixture(scope="module")
def team_runs(tmp_path_factory):
    return _team_runs(tmp_path_factory.mktemp("team"), ("verlet",))


def _check(case, out, reports):
    team, alone = reports[f"{case}.serial"], reports[f"{case}.reference"]
    assert team["team"] == 2 and alone["team"] == 1
    assert team == {**alone, "team": 2}                           # status, trip, energies
    a, b = np.load(out / f"{case}.serial.npz"), np.load(out / f"{case}.reference.npz")
    if case == "verlet_drift_tripped":
        assert team["trip"][2] == 3 and 100 < a["step"] < 1000    # the drift, mid-flight
    if case.endswith("tripped"):
        assert team["status"] == "tripped" and team["trip"][0] > 3 and len(a["tracks"]) > 3
    else:
        assert team["status"] == "ok" and team["builds"] >= 3     # rebuilds during a chunk
        assert len(a["tracks"]) > 100                             # samples taken inside the chunks
    for name in a.files:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_team_steps_as_one_thread_bitwise(team_runs):
    """Rebuilds inside a chunk, a track sample every 3 steps."""
    _check("verlet", *team_runs)


@pytest.mark.slow
def test_team_trips_and_drifts_as_one_thread_bitwise(tmp_path):
    """A guard that trips mid-chunk, in the forces or in a drift, stops every member at the same
    step (each case compiles its own engines, so they run with -m slow); the Euler schemes drift
    in the second kick, and the guard is read after it."""
    cases = ("verlet_tripped", "verlet_drift_tripped", "euler")
    out, reports = _team_runs(tmp_path, cases)
    for case in cases:
        _check(case, out, reports)


def test_team_threads_bound_to_their_cores(team_runs):
    """Where the team takes every CPU the process may use (2 threads on 2 CPUs), each member's
    thread is bound to a core of its own, and the bound threads are the ones that stepped the run
    (the two busiest); with more CPUs than members nothing is bound."""
    threads = team_runs[1].get("threads")
    if threads is None:
        pytest.skip("binding is Linux's (per-thread affinity and CPU times)")
    if len(threads["allowed"]) != 2:
        assert threads["bound_cpus"] == [] and threads["bound"] == []
        return
    assert threads["bound_cpus"] == threads["allowed"]
    assert threads["bound_to"] == threads["allowed"]
    assert threads["bound"] == threads["busiest"]


def test_members_meet(team_runs):
    """The hand-shake finds the 2 threads taking part at once; a scene too small for two slices
    keeps one thread."""
    assert team_runs[1]["team_size"] == {"large": 2, "small": 1}


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
