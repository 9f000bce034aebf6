"""`taichi-dem accuracy` and the closed-form binary-impact references it compares against.

The reference values are docs/physics.md's tables (Hertz 1.1, Thornton 2.5, constant-adhesion energy
balance 3.4), which were computed there independently of this package. The command tests run
the real CLI in subprocesses on the 0.2 m/s bronze case, with time steps taken from its
Rayleigh time t_R (docs/physics.md 1.2).
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from taichi_dem.studies import reference
from taichi_dem.cli import main
from taichi_dem.scene import load_scene

REPO = Path(__file__).resolve().parent.parent
CASE_V02 = REPO / "cases" / "binary_bronze_v0.2.toml"
BRONZE_E_STAR = reference.effective_modulus(110e9, 0.33, 110e9, 0.33)     # identical spheres
BRONZE_MASS = reference.sphere_mass(55e-6, 8800.0)
PAIR_RADIUS = 55e-6 / 4.0                                                 # R* = R/2
RAYLEIGH_TIME = 4.2834e-8                                                 # s, docs/physics.md 1.2 (TEST R1)


# ----------------------------------------------------------------------------- closed forms

@pytest.mark.parametrize("ratio, e", [(2, 0.93063), (5, 0.77334), (10, 0.65856), (20, 0.55711), (50, 0.44461)])
def test_thornton_restitution_table(ratio, e):
    assert reference.thornton_restitution(ratio, 1.0) == pytest.approx(e, abs=1e-5)


def test_thornton_elastic_below_yield():
    assert reference.thornton_restitution(0.5, 1.0) == 1.0
    assert reference.thornton_restitution(1.0, 1.0) == 1.0


def test_hertz_free_bronze_pair():
    args = (BRONZE_MASS / 2.0, PAIR_RADIUS, BRONZE_E_STAR, 0.2)
    assert reference.hertz_max_overlap(*args) == pytest.approx(2.0854e-8, rel=1e-4)
    assert reference.hertz_contact_time(*args) == pytest.approx(3.0690e-7, rel=1e-4)


def test_energy_balance_reproduces_hertz():
    contact = reference.NormalContact(BRONZE_MASS / 2.0, PAIR_RADIUS, BRONZE_E_STAR, 0.2)
    assert contact.max_overlap() == pytest.approx(2.0854184e-8, rel=1e-7)
    assert contact.contact_duration() == pytest.approx(3.0690e-7, rel=1e-4)
    assert contact.restitution() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("ratio", [2.0, 10.0, 50.0])
def test_energy_balance_reproduces_thornton(ratio):
    yield_pressure = 0.2e9
    yield_velocity = reference.thornton_yield_velocity(BRONZE_MASS, PAIR_RADIUS, BRONZE_E_STAR, yield_pressure)
    contact = reference.NormalContact(BRONZE_MASS, PAIR_RADIUS, BRONZE_E_STAR, ratio * yield_velocity,
                                      yield_pressure)
    assert contact.restitution() == pytest.approx(reference.thornton_restitution(ratio, 1.0), rel=1e-9)


@pytest.mark.parametrize("speed, e", [(0.3, 0.41123), (1.0, 0.30867)])
def test_constant_adhesion_regression(speed, e):
    # docs/physics.md 3.4: sphere on a fixed sphere (m* = m), p_y = 0.4 GPa, Gamma = 0.1 J/m^2.
    pulloff = reference.adhesion_pulloff_force(PAIR_RADIUS, 0.1)
    contact = reference.NormalContact(BRONZE_MASS, PAIR_RADIUS, BRONZE_E_STAR, speed, 0.4e9, pulloff)
    assert contact.restitution() == pytest.approx(e, abs=1e-5)


def test_constant_adhesion_elastic_is_conservative():
    # docs/physics.md 3.4 TEST P1: no yield, constant adhesion does equal work in and out.
    pulloff = reference.adhesion_pulloff_force(PAIR_RADIUS, 0.4)
    contact = reference.NormalContact(BRONZE_MASS, PAIR_RADIUS, BRONZE_E_STAR, 0.5, None, pulloff)
    assert contact.restitution() == pytest.approx(1.0, abs=1e-9)


def test_binary_case_is_recognised():
    impact = reference.binary_impact(load_scene(CASE_V02))
    assert impact is not None
    assert impact.contact.reduced_mass == pytest.approx(BRONZE_MASS)        # target fixed: m* = m
    assert impact.contact.reduced_radius == pytest.approx(PAIR_RADIUS)
    assert impact.contact.speed == pytest.approx(0.2)
    values = impact.values()
    assert values["stuck"] is False
    assert 0.0 < values["restitution"] < 1.0


def test_gravity_makes_it_no_longer_binary():
    scene = load_scene(CASE_V02, ["simulation.gravity=[0.0, 0.0, -9.81]", "simulation.end_time=1.0"])
    assert reference.binary_impact(scene) is None


# ----------------------------------------------------------------------------- the command

def _env():
    env = dict(os.environ)
    env["TI_SKIP_VERSION_CHECK"] = "ON"
    return env


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("accuracy")
    dts = f"{RAYLEIGH_TIME / 10:.4g},{RAYLEIGH_TIME / 40:.4g}"
    done = subprocess.run(
        [sys.executable, "-m", "taichi_dem.cli", "accuracy", str(CASE_V02), "--dt", dts,
         "--integrators", "explicit_euler,velocity_verlet", "--json", "--out", str(out),
         "--plot", str(out / "accuracy.png")],
        capture_output=True, text=True, env=_env(), cwd=REPO)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout), out


REQUIRED = ("integrator", "precision", "dt", "steps", "wall_time_s", "error", "tripped", "error_restitution",
            "error_max_overlap", "error_contact_duration", "error_energy_drift")


def test_rows_and_keys(study):
    rows, out = study
    assert len(rows) == 4
    for row in rows:
        assert set(REQUIRED) <= set(row)
        assert row["tripped"] is False
        assert row["error_quantity"] == "rebound_speed"
        assert math.isfinite(row["error"])
    assert (out / "accuracy.png").read_bytes()[:4] == b"\x89PNG"
    assert len(list((out / "runs").glob("*/summary.json"))) == 4


def _row(rows, integrator, dt):
    return next(r for r in rows if r["integrator"] == integrator and r["dt"] == pytest.approx(dt, rel=1e-3))


def test_errors_fall_with_dt_for_velocity_verlet(study):
    rows, _ = study
    coarse = _row(rows, "velocity_verlet", RAYLEIGH_TIME / 10)
    fine = _row(rows, "velocity_verlet", RAYLEIGH_TIME / 40)
    assert abs(fine["error"]) < abs(coarse["error"])
    assert abs(fine["error_max_overlap"]) < abs(coarse["error_max_overlap"])
    assert abs(fine["error"]) < 1e-4


def test_explicit_euler_gains_energy(study):
    rows, _ = study
    for dt in (RAYLEIGH_TIME / 10, RAYLEIGH_TIME / 40):
        euler, verlet = _row(rows, "explicit_euler", dt), _row(rows, "velocity_verlet", dt)
        assert euler["error"] > 0.0                       # forward Euler creates energy every step
        assert euler["error"] > abs(verlet["error"])


@pytest.mark.parametrize("flag, value", [("--integrators", "runge_kutta"), ("--dt", "-1e-9"),
                                         ("--dt", "fast"), ("--precision", "f16")])
def test_bad_flags_exit_2(flag, value, capsys):
    assert main(["accuracy", str(CASE_V02), f"{flag}={value}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and flag in err and value in err
