"""Time integrators. Each is one force evaluation per step.

- `explicit_euler` (paper eq. 1-2): x_{n+1} = x_n + v_n dt, v_{n+1} = v_n + a_n dt. Position
  uses the OLD velocity; it gains energy at every step (restitution error ~ +5.6/N for N steps
  per contact, docs/physics.md sec. 1.1).
- `symplectic_euler`: v_{n+1} = v_n + a_n dt, x_{n+1} = x_n + v_{n+1} dt.
- `velocity_verlet`: v_{n+1/2} = v_n + a_n dt/2, x_{n+1} = x_n + v_{n+1/2} dt,
  v_{n+1} = v_{n+1/2} + a_{n+1} dt/2; velocity-dependent forces (friction) see v_{n+1/2}.
With rotation the angular velocity takes the same kicks from torque / I (spheres need no
orientation).

`before_force` runs before the force evaluation, `after_force` after it. Friction's share of each
velocity update is booked as dissipated work, -F_friction . (v_before + v_after)/2 h for a kick of
length h: the exact kinetic energy that part of the force removes in the integrator's own terms. Moves are checked here:
a non-finite position or a move above `max_step_displacement` x radius trips the guard, and a
move beyond half the skin marks the neighbour lists for a rebuild. `damping` (1/s) is a
numerical drag used only while a bed settles before t = 0; during a run it is exactly 0.
"""

import taichi as ti

TRIP_NONFINITE = 1
TRIP_OVERLAP = 2
TRIP_DISPLACEMENT = 3
TRIP_CAPACITY = 4
TRIP_NAMES = {TRIP_NONFINITE: "position", TRIP_OVERLAP: "overlap_ratio",
              TRIP_DISPLACEMENT: "step_displacement", TRIP_CAPACITY: "neighbour_capacity"}


@ti.data_oriented
class Integrator:
    def __init__(self, scheme, state, neighbours, guard, max_step_displacement, has_friction, has_rotation):
        self.has_friction = has_friction
        self.has_rotation = has_rotation
        self.scheme = scheme
        self.state = state
        self.neighbours = neighbours
        self.guard = guard
        self.max_step_displacement = max_step_displacement

    @ti.func
    def _drift(self, i, velocity, dt, step):
        move = velocity * dt
        x = self.state.position[i] + move
        self.state.position[i] = x
        if not (ti.abs(x).max() < 1e30):        # catches NaN and Inf
            self.guard.trip(step, i, TRIP_NONFINITE)
        elif move.dot(move) > (self.max_step_displacement * self.state.radius[i]) ** 2:
            self.guard.trip(step, i, TRIP_DISPLACEMENT)
        self.neighbours.mark_if_moved(i, x)

    @ti.func
    def _book_friction(self, i, v_before, v_after, h):
        if ti.static(self.has_friction):
            self.state.dissipated_friction[i] -= 0.5 * h * self.state.friction_force[i].dot(v_before + v_after)

    @ti.func
    def _book_torque(self, i, w_before, w_after, h):
        self.state.dissipated_friction[i] -= 0.5 * h * self.state.torque[i].dot(w_before + w_after)

    @ti.func
    def _spin(self, i, h, damping, dt):
        """Kick the angular velocity by torque / I over h; every torque is tangential, rolling or
        twisting, so its work is booked as friction work."""
        if ti.static(self.has_rotation):
            w_old = self.state.angular_velocity[i]
            w = w_old + h * self.state.inverse_inertia[i] * self.state.torque[i]
            self._book_torque(i, w_old, w, h)
            self.state.angular_velocity[i] = w - damping * dt * w

    @ti.func
    def _open(self, i, dt, step):
        """Velocity Verlet's first half-kick and drift of particle i."""
        inverse_mass = self.state.inverse_mass[i]
        if inverse_mass > 0.0:
            v_old = self.state.velocity[i]
            v = v_old + 0.5 * dt * inverse_mass * self.state.force[i]
            self.state.velocity[i] = v
            self._book_friction(i, v_old, v, 0.5 * dt)
            self._spin(i, 0.5 * dt, 0.0, dt)
            self._drift(i, v, dt, step)

    @ti.func
    def _close(self, i, dt, damping, step):
        """What follows the forces for particle i: Verlet's second half-kick, or an Euler step."""
        inverse_mass = self.state.inverse_mass[i]
        if inverse_mass > 0.0:
            v_old = self.state.velocity[i]
            if ti.static(self.scheme == "velocity_verlet"):
                v = v_old + 0.5 * dt * inverse_mass * self.state.force[i]
                self._book_friction(i, v_old, v, 0.5 * dt)
                self.state.velocity[i] = v - damping * dt * v
                self._spin(i, 0.5 * dt, damping, dt)
            else:
                v = v_old + dt * inverse_mass * self.state.force[i]
                self._book_friction(i, v_old, v, dt)
                v -= damping * dt * v
                self.state.velocity[i] = v
                self._spin(i, dt, damping, dt)
                self._drift(i, v_old if ti.static(self.scheme == "explicit_euler") else v, dt, step)

    @ti.func
    def before_force(self, dt, damping, step, first, end):
        """First half of a step for particles first..end-1."""
        if ti.static(self.scheme == "velocity_verlet"):
            for i in range(first, end):
                self._open(i, dt, step)

    @ti.func
    def _publish(self, i):
        self.state.n_contacts[i] = self.state.contacts_counted[i]

    @ti.func
    def publish_contacts(self, first, end):
        """The contact counts of the last force evaluation become the ones partners read (after
        every particle's forces; the passes after the forces do it on their way)."""
        for i in range(first, end):
            self._publish(i)

    @ti.func
    def after_force(self, dt, damping, step, first, end):
        """Second half of a step for particles first..end-1, and their contact counts published."""
        for i in range(first, end):
            self._publish(i)
            self._close(i, dt, damping, step)

    @ti.func
    def after_force_and_before_next(self, dt, damping, step, go_on, first, end):
        """Velocity Verlet: the second half of step `step` and, when go_on, the first half of the
        next, in one pass over the particles (each particle's numbers as in two passes)."""
        for i in range(first, end):
            self._publish(i)
            self._close(i, dt, damping, step)
            if go_on:
                self._open(i, dt, step + 1)
