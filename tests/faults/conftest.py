"""The fault-injection suite: shared fixtures. It reuses the robustness suite's helpers
(tests/robustness/robust_helpers.py), put on the path here."""

import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "robustness"))

from fault_helpers import run_args, write_scene  # noqa: E402  (needs the path above)


@pytest.fixture(scope="session")
def reference_run(tmp_path_factory, taichi_runtime):
    """The fault scene run once without a fault, in this process (f64, 1 thread): the folder every
    interrupted and resumed run must match bit for bit."""
    from taichi_dem import cli

    folder = tmp_path_factory.mktemp("reference")
    assert cli.main(run_args(write_scene(folder), folder / "run")) == 0
    return folder / "run"


@pytest.fixture
def own_tempdir(tmp_path, monkeypatch):
    """The system's temporary directory, for this test, is a folder of its own (where a run whose
    folder failed puts its results), so that nothing is left in /tmp."""
    folder = tmp_path / "system-tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder
