"""Serial mode on a team of threads (engine/team.py): every member steps its slice of particles in
one launch, with barriers between the phases; the result is the one-thread result, bit for bit.

The team runs in a process of its own on 2 threads (`python tests/test_team.py OUT CASE...`; the
session has one, conftest.THREADS), beside parallel mode in the same process: parallel mode
equals serial mode on one thread bit for bit (tests/test_contact_loop.py). Its own process also
lets a timeout turn a barrier that never opens into a failure. A scene of 8^3 + 1 = 513 spheres
is two slices of at least team.MIN_PER_MEMBER.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
SIDE = 8
FIELDS = ("position", "velocity", "force", "angular_velocity", "torque", "n_contacts", "max_overlap")
# case: (integrator, guards). The tripped case's overlap guard trips in the force evaluation,
# mid-chunk, where both modes stop alike (after a trip in the first half-kick's drift, parallel
# mode's host loop still rebuilds the rows where serial mode does not: a difference of the modes,
# not of the team).
CASES = {"verlet": ("velocity_verlet", {}),                      # the guard is read after the forces
         "verlet_tripped": ("velocity_verlet", {"max_overlap_ratio": 2e-3}),
         "euler": ("symplectic_euler", {})}                      # ... after the drift (slow)


def _run(execution, integrator, guards):
    from builders import lattice_impact
    from taichi_dem import Simulation, scene_from_dict
    from taichi_dem.errors import GuardTrip

    raw = lattice_impact(n=SIDE, speed=5.0, end_time=2.5e-6, offset=(0.0, 0.0),
                         effects=("hertz", "gravity", "tangential_spring", "rotation"),
                         simulation={"execution": execution, "integrator": integrator, "stop_when_decided": False,
                                     "skin": 1e-7},          # a rebuild every 50 nm of travel
                         bed={"settle": False}, output={"track_every": 3}, guards=guards)
    sim = Simulation(scene_from_dict(raw))
    try:
        status = sim.run()["status"]
    except GuardTrip:
        status = "tripped"
    engine = sim.engine
    arrays = {name: getattr(engine.state, name).to_numpy() for name in FIELDS}
    arrays.update({f"history.{f.name}": getattr(engine.history.value, f.name).to_numpy() for f in engine.history.fields})
    arrays["step"] = np.array(int(engine.step[None]))
    arrays["tracks"] = np.array([row[2:] for row in sim.track_rows], dtype=np.float64)
    report = {"team": engine.team.size, "status": status, "builds": int(engine.neighbours.builds[None]),
              "energy": engine.energy(), "trip": engine.guard.decode()}
    return arrays, report


def main(out, cases):
    """In a 2-thread process: each case in serial mode (a team) and in parallel mode."""
    sys.path.insert(0, str(HERE))
    from taichi_dem.engine import runtime, team

    runtime.init("f64", threads=2)
    reports = {"team_size": {"large": team.team_size(2 * team.MIN_PER_MEMBER),
                             "small": team.team_size(2 * team.MIN_PER_MEMBER - 1)}}
    for case in cases:
        for execution in ("serial", "parallel"):
            arrays, reports[f"{case}.{execution}"] = _run(execution, *CASES[case])
            np.savez(Path(out) / f"{case}.{execution}.npz", **arrays)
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
    team, alone = reports[f"{case}.serial"], reports[f"{case}.parallel"]
    assert team["team"] == 2 and alone["team"] == 1
    assert team == {**alone, "team": 2}                           # status, trip, energies
    a, b = np.load(out / f"{case}.serial.npz"), np.load(out / f"{case}.parallel.npz")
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
    """A guard that trips mid-chunk stops every member at the same step (each case compiles its
    own engines, so they run with -m slow); the Euler schemes drift in the second kick, and the
    guard is read after it."""
    out, reports = _team_runs(tmp_path, ("verlet_tripped", "euler"))
    for case in ("verlet_tripped", "euler"):
        _check(case, out, reports)


def test_members_meet(team_runs):
    """The hand-shake finds the 2 threads taking part at once; a scene too small for two slices
    keeps one thread."""
    assert team_runs[1]["team_size"] == {"large": 2, "small": 1}


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
