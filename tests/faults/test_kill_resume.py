"""SIGKILL at seeded random points of a checkpointed run, then `run --resume`: the results are those
of an uninterrupted run, bit for bit (summary but its clocks, final state, tracks, thermo series,
frames), and no temporary file is left.

A kill is a real SIGKILL of a `taichi-dem` process (tests/faults/inject.py sends it to itself at
a chosen step or inside a chosen atomic write), so nothing is flushed and no handler runs.
"""

import random

import pytest

from fault_helpers import CHECKPOINT_EVERY, HOST_STOP, STEPS, assert_same_run, cli_process, hidden, run_args, write_scene
from robust_helpers import run_cli
from taichi_dem.io import checkpoint

SEED = 13
SIGKILLED = -9


def killed_state(run):
    """What a killed run leaves: no summary, a whole checkpoint whose series lengths the part files hold."""
    assert not (run / "summary.json").exists()
    arrays, meta = checkpoint.load(run)
    step = int(arrays["step"])
    assert step % CHECKPOINT_EVERY == 0 and 0 < step < STEPS
    for name, key in (("tracks.csv", "tracks"), ("energy.csv", "energy")):
        part = run / f".{name}.part"
        series = part if part.is_file() else run / name
        assert series.stat().st_size >= meta["series"][key], name
    return step


def test_killed_at_a_random_step_resumes_bit_identical(tmp_path, reference_run, capsys):
    step = random.Random(SEED).randrange(CHECKPOINT_EVERY + 1, STEPS - 10)
    run = tmp_path / "run"
    done = cli_process(run_args(write_scene(tmp_path), run), fault=f"step:{step}")
    assert done.returncode == SIGKILLED, done.stderr
    killed_at = -(-step // HOST_STOP) * HOST_STOP          # the first stop of the host loop at or after it
    assert killed_state(run) == (killed_at - 1) // CHECKPOINT_EVERY * CHECKPOINT_EVERY   # the last one before
    code, err = run_cli(["run", "--resume", run, "--quiet"], capsys)
    assert code == 0 and err == []
    assert_same_run(run, reference_run)


@pytest.mark.slow
def test_three_kills_one_inside_a_write_resume_bit_identical(tmp_path):
    """Killed between checkpoints, then inside an atomic checkpoint write (its temporary file written,
    not renamed), then inside the writes of the end; each resume starts from the last whole checkpoint.
    Both the uninterrupted reference and the last resume are the installed `taichi-dem`."""
    pick = random.Random(SEED)
    scene = write_scene(tmp_path)
    reference = tmp_path / "reference"
    assert cli_process(run_args(scene, reference)).returncode == 0
    run = tmp_path / "run"
    faults = [f"step:{pick.randrange(CHECKPOINT_EVERY + 1, STEPS // 2)}",
              f"rename:{checkpoint.CHECKPOINT_NAME}:{pick.randrange(1, 4)}",
              f"rename:{pick.choice(['tracks.csv', 'energy.csv', 'final.npz', 'summary.json'])}:1"]
    steps = []
    for k, fault in enumerate(faults):
        argv = run_args(scene, run) if k == 0 else ["run", "--resume", run, "--quiet"]
        done = cli_process(argv, fault=fault)
        assert done.returncode == SIGKILLED, (fault, done.stderr)
        steps.append(killed_state(run))
        if fault.startswith("rename:checkpoint"):
            assert hidden(run) and any(name.startswith(".checkpoint.") for name in hidden(run))
    assert steps == sorted(steps)                # no kill lost a checkpoint already written
    done = cli_process(["run", "--resume", run, "--quiet"])
    assert done.returncode == 0, done.stderr
    assert_same_run(run, reference)
