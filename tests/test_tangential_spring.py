"""The tangential springs over a cycle of normal vibration, with the contact radius and the
tangential displacement prescribed (docs/physics.md sec. 10).

a = a0 (1 + eps sin wt), and the contact points slide so that a stuck xi would follow
xi0 + eta sin(wt + phi). The plain spring (k_t = 8 G* a, xi held) gives out, per cycle and to first
order in eps and eta, the integral of |xi|^2 / 2 dk_t = pi k0 eps xi0 eta sin(phi), computed here by
hand; the rescaled one scales xi by a / a_last while a shrinks and must take energy out at every
phase. The energy given out is the spring's stored energy at the end, less at the start, less the
work the sliding did on it (sum of -F . v dt), all from the forces the laws return."""

import math

import pytest

K0 = 8.0          # N/m at a0 (k_t = K0 a / A0): a unit-free check of the law's bookkeeping
A0 = 1.0          # contact radius scale, m
EPS = 0.05        # relative amplitude of the contact radius
XI0 = 1.0         # mean tangential displacement, m
ETA = 0.1         # tangential amplitude, m
STEPS = 20_000    # steps per cycle (period 1 s)
CYCLES = 2


@pytest.fixture(scope="module")
def cycle(taichi_runtime):
    import taichi as ti

    from taichi_dem.physics.effects.tangential_spring import rescaled_spring_force, tangential_spring_force

    last_force = ti.field(ti.f64, ())

    @ti.kernel
    def run(rescale: ti.i32, eps: ti.f64, eta: ti.f64, phi: ti.f64, first: ti.i32, count: ti.i32) -> ti.f64:
        omega = 2.0 * math.pi
        dt = 1.0 / STEPS
        normal = ti.math.vec3(0.0, 0.0, 1.0)
        xi = ti.math.vec3(XI0 + eta * ti.sin(omega * first * dt + phi), 0.0, 0.0)
        a_last = A0 * (1.0 + eps * ti.sin(omega * first * dt))
        stored_start = 0.5 * K0 * a_last / A0 * xi.dot(xi)
        work_in = 0.0
        stiffness = 0.0
        ti.loop_config(serialize=True)
        for n in range(first, first + count):
            a = A0 * (1.0 + eps * ti.sin(omega * (n + 1) * dt))
            stiffness = K0 * a / A0
            velocity = ti.math.vec3(eta * omega * ti.cos(omega * (n + 0.5) * dt + phi), 0.0, 0.0)
            force = ti.math.vec3(0.0, 0.0, 0.0)
            if rescale != 0:
                force, xi = rescaled_spring_force(xi, a_last, a, velocity, normal, stiffness, 1e30, dt)
            else:
                force, xi = tangential_spring_force(xi, velocity, normal, stiffness, 1e30, dt)
            a_last = a
            work_in -= force.dot(velocity) * dt
            last_force[None] = ti.sqrt(force.dot(force))
        return 0.5 * stiffness * xi.dot(xi) - stored_start - work_in

    def given_out(rescale, phi, eps=EPS, eta=ETA, first=0, count=STEPS * CYCLES):
        return run(int(rescale), eps, eta, phi, first, count)

    given_out.last_force = last_force
    return given_out


@pytest.mark.parametrize("phi", [math.pi / 2, -math.pi / 2, math.pi / 4])
def test_plain_spring_gives_out_the_first_order_energy_per_cycle(cycle, phi):
    expected = math.pi * K0 * EPS * XI0 * ETA * math.sin(phi)
    assert cycle(False, phi) / CYCLES == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("phi", [math.pi / 2, math.pi / 4, 0.0, -math.pi / 2, math.pi])
def test_rescaled_spring_takes_energy_out_at_every_phase(cycle, phi):
    # eta < xi0 / pi: 2 pi k0 eps xi0 eta sin(phi) - 2 k0 eps xi0^2 per cycle, to first order
    given_out = cycle(True, phi)
    assert given_out < 0.0
    assert given_out < cycle(False, phi) - K0 * EPS * XI0 ** 2 * CYCLES


def test_both_springs_are_the_same_while_the_contact_grows(cycle):
    # a quarter cycle from a0 to a0 (1 + eps): the radius only grows
    plain = cycle(False, 0.3, first=0, count=STEPS // 4)
    plain_force = cycle.last_force[None]
    rescaled = cycle(True, 0.3, first=0, count=STEPS // 4)
    assert rescaled == plain
    assert cycle.last_force[None] == plain_force


def test_unloading_lowers_the_held_force_as_the_radius_squared(cycle):
    # xi held (eta = 0) from a0 (1 + eps) down to a0 (1 - eps): k_t xi goes as a^2 / a_start
    cycle(True, 0.0, eta=0.0, first=STEPS // 4, count=STEPS // 2)
    a_start, a_end = A0 * (1 + EPS), A0 * (1 - EPS)
    assert cycle.last_force[None] == pytest.approx(K0 * a_end / A0 * XI0 * a_end / a_start, rel=1e-9)
    cycle(False, 0.0, eta=0.0, first=STEPS // 4, count=STEPS // 2)
    assert cycle.last_force[None] == pytest.approx(K0 * a_end / A0 * XI0, rel=1e-9)
