"""Serial mode on a team of threads (engine/team.py): every member steps its slice of particles in
one launch, with barriers between the phases; the result is the one-thread result, bit for bit.

The team runs in a process of its own on 2 threads (`python tests/test_team.py OUT`), beside
parallel mode in the same process: parallel mode equals serial mode on one thread bit for bit
(tests/test_contact_loop.py). The process's own start keeps a barrier that never opens from
hanging the session (a timeout), and the reference from depending on the session's thread count.
A scene of 8^3 + 1 = 513 spheres is two slices of at least team.MIN_PER_MEMBER.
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
CASES = {"verlet": ("velocity_verlet", {}),              # the guard is read after the forces
         "euler_tripped": ("symplectic_euler", {"max_overlap_ratio": 2e-3})}   # ... after the drift


def _run(execution, integrator, guards):
    from builders import lattice_impact
    from taichi_dem import Simulation, scene_from_dict
    from taichi_dem.errors import GuardTrip

    raw = lattice_impact(n=SIDE, speed=5.0, end_time=2.5e-6, offset=(0.0, 0.0),
                         effects=("hertz", "gravity", "plasticity", "adhesion", "tangential_spring", "rotation"),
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


def main(out):
    """In a 2-thread process: each case in serial mode (a team) and in parallel mode."""
    sys.path.insert(0, str(HERE))
    from taichi_dem.engine import runtime, team

    runtime.init("f64", threads=2)
    reports = {"team_size": {"large": team.team_size(2 * team.MIN_PER_MEMBER),
                             "small": team.team_size(2 * team.MIN_PER_MEMBER - 1)}}
    for case, (integrator, guards) in CASES.items():
        for execution in ("serial", "parallel"):
            arrays, reports[f"{case}.{execution}"] = _run(execution, integrator, guards)
            np.savez(Path(out) / f"{case}.{execution}.npz", **arrays)
    (Path(out) / "reports.json").write_text(json.dumps(reports))


@pytest.fixture(scope="module")
def team_runs(tmp_path_factory):
    if (os.cpu_count() or 1) < 2:
        pytest.skip("a team needs 2 cores")
    out = tmp_path_factory.mktemp("team")
    # a member that missed a barrier would wait for ever: the timeout turns that into a failure
    done = subprocess.run([sys.executable, __file__, str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return out, json.loads((out / "reports.json").read_text())


@pytest.mark.parametrize("case", CASES)
def test_team_steps_as_one_thread_bitwise(case, team_runs):
    """Rebuilds, track samples every 3 steps, a trip mid-chunk, both kinds of integrator."""
    out, reports = team_runs
    team, alone = reports[f"{case}.serial"], reports[f"{case}.parallel"]
    assert team["team"] == 2 and alone["team"] == 1
    assert team == {**alone, "team": 2}                           # status, trip, energies
    if case == "euler_tripped":
        assert team["status"] == "tripped" and team["trip"] is not None
    else:
        assert team["status"] == "ok" and team["builds"] >= 3     # rebuilds during a chunk
    a, b = np.load(out / f"{case}.serial.npz"), np.load(out / f"{case}.parallel.npz")
    assert len(a["tracks"]) > (100 if case == "verlet" else 3)    # samples taken inside the chunks
    for name in a.files:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_members_meet(team_runs):
    """The hand-shake finds the 2 threads taking part at once; a scene too small for two slices
    keeps one thread."""
    assert team_runs[1]["team_size"] == {"large": 2, "small": 1}


if __name__ == "__main__":
    main(sys.argv[1])
