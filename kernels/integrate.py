"""Velocity-Verlet integration of spheres (translation and rotation) with run-time guards.

Velocity Verlet (second order, symplectic for conservative forces), as LIGGGHTS does:
    v += dt/2 a;  x += dt v;   (forces)   v += dt/2 a
Rotation of a sphere needs no orientation: omega += dt/2 (T / I), I = 2/5 m r^2.
Rolling resistance (EDEM type A, constant directional torque) of total magnitude
M_r = sum mu_r F_n R_i opposes the particle's own spin; applied implicitly in each half kick
as |omega| -> max(|omega| - (dt/2) M_r / I, 0), it can stop a spin but never reverse it, so a
sphere held by rolling resistance stays put instead of chattering.

Precision (``settings.precision``, kernels/precision.py): the kick-drift kernel is built per
precision (:func:`kick_drift_kernel`); with ``wp.vec3d`` positions the overloaded
:func:`drift` adds the step dt v (float32: velocities are small numbers with a relative error
of 6e-8) in float64, so a slow particle far from the origin still moves (float32 drops an
increment below ulp(X)/2). The periodic wrap has a float64 twin (:func:`wrap_kernel`). A
float32 scene never compiles a float64 variant (``module="unique"``). The second half kick
reads no position and serves both.
"""

import numpy as np
import warp as wp
from warpscrew.kernels.neighbours import displacement_exceeds, record_displacement_stats

GUARD_NONFINITE = wp.constant(1)
GUARD_FAST = wp.constant(2)


@wp.func
def spin_half_kick(
    omega: wp.vec3, torque: wp.vec3, rolling: float, inertia: float, half_dt: float
) -> wp.vec3:
    w = omega + torque * (half_dt / inertia)
    magnitude = wp.length(w)
    loss = rolling * half_dt / inertia
    if magnitude > loss:
        return w * ((magnitude - loss) / magnitude)
    return wp.vec3(0.0)


@wp.func
def drift(x: wp.vec3, step: wp.vec3) -> wp.vec3:
    """x + dt v for a float32 position [m]."""
    return x + step


@wp.func
def drift(x: wp.vec3d, step: wp.vec3) -> wp.vec3d:  # noqa: F811
    """x + dt v for a float64 position: the float32 step is added in float64 [m]."""
    return x + wp.vec3d(step)


@wp.func
def velocity_half_kick(
    velocity: wp.vec3, force: wp.vec3, mass: float, gravity: wp.vec3, half_dt: float
) -> wp.vec3:
    """v + (dt/2) (F/m + g) [m/s]: one half kick of velocity Verlet."""
    return velocity + half_dt * (force / mass + gravity)


_KICK_DRIFT_KERNELS = {}


def kick_drift_kernel(precision: str, pending_kick: bool = False, rebuild_test: str = "none"):
    """The first half kick and drift for ``precision`` (``"float32"`` or ``"float64"``),
    cached per variant; a float32 scene never compiles the float64 variant
    (``module="unique"``).

    ``pending_kick``: the previous step's second half kick (:func:`particle_kick`) is applied
    first, in the same thread, with the same force arrays (they are not written between the
    two): v_n = v_{n-1/2} + (dt/2) a_n, then v_{n+1/2} = v_n + (dt/2) a_n -- velocity Verlet's
    two kicks of one force evaluation, the same operations in the same order as the two
    launches, so bitwise the same on the CPU (tests/verification/test_fused_steps.py) and
    compared on the GPU by benchmarks/gpu_check.py. It saves the kick's pass over the spheres
    (84 B of m, I, F, T, rolling, v, w per sphere-step) and a launch on every step whose
    velocities nobody reads at the full step (Simulation.step).

    ``rebuild_test``: the neighbour list's rebuild test done here, on the new position still
    in registers, instead of in its own launch that reads the positions again: ``"flag"``
    sets ``rebuild_exceeded`` as kernels/neighbours.py ``displacement_since_build`` (host
    checks every step; several CPU threads writing the same 1 is a benign race), ``"stats"``
    also keeps the statistics of ``displacement_stats`` (host checks every K > 1 steps; CUDA
    only, since the split ranges of several CPU threads would race on the plain
    read-modify-write of the CPU's ``atomic_max``), ``"none"`` leaves it to those kernels."""
    if rebuild_test not in ("none", "flag", "stats"):
        raise ValueError(f"rebuild_test = {rebuild_test!r}; expected none, flag or stats")
    key = (precision, pending_kick, rebuild_test)
    if key not in _KICK_DRIFT_KERNELS:
        _KICK_DRIFT_KERNELS[key] = _make_kick_drift(
            wp.vec3d if precision == "float64" else wp.vec3, pending_kick, rebuild_test
        )
    return _KICK_DRIFT_KERNELS[key]


def _make_kick_drift(position_vec, pending_kick: bool, rebuild_test: str):
    test_flag = rebuild_test != "none"
    test_stats = rebuild_test == "stats"

    @wp.kernel(module="unique")
    def particle_kick_drift(
        # model
        particle_mass: wp.array(dtype=float),
        particle_inertia: wp.array(dtype=float),
        particle_radius: wp.array(dtype=float),
        # state in
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_position_at_build: wp.array(dtype=position_vec),
        # parameters
        gravity: wp.vec3,
        dt: float,
        max_step_fraction: float,
        half_skin: float,
        # outputs (updated in place)
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        guard: wp.array(dtype=int),
        rebuild_exceeded: wp.array(dtype=int),
        displacement_max: wp.array(dtype=float),
        first: int,
    ):
        """First half kick and drift [m, m/s, rad/s]. Guard: a non-finite state or a particle
        moving more than ``max_step_fraction`` of its radius in one step (tunnelling risk)
        sets ``guard`` = (code, particle); two CPU threads tripping at once may pair one's
        code with the other's particle, both of them failing. ``first``: the first particle
        of this launch (warpscrew/parallel.py). The position at build, ``half_skin`` [m],
        ``rebuild_exceeded`` (1) and ``displacement_max`` (2: max |x - x_build|^2, max |v
        dt|^2 [m^2]) are read and written only by the variants with a rebuild test (see
        :func:`kick_drift_kernel`)."""
        i = wp.tid() + first
        half = 0.5 * dt
        force = particle_force[i]
        torque = particle_torque[i]
        rolling = particle_rolling[i]
        mass = particle_mass[i]
        inertia = particle_inertia[i]
        v = particle_velocity[i]
        w = particle_angular_velocity[i]
        if wp.static(pending_kick):  # the previous step's second half kick
            v = velocity_half_kick(v, force, mass, gravity, half)
            w = spin_half_kick(w, torque, rolling, inertia, half)
        v = velocity_half_kick(v, force, mass, gravity, half)
        particle_angular_velocity[i] = spin_half_kick(w, torque, rolling, inertia, half)
        step = v * dt
        x = drift(particle_position[i], step)
        particle_velocity[i] = v
        particle_position[i] = x
        if not (wp.isfinite(x) and wp.isfinite(v)):
            guard[0] = GUARD_NONFINITE
            guard[1] = i
        elif wp.length(step) > max_step_fraction * particle_radius[i]:
            if guard[0] == 0:
                guard[0] = GUARD_FAST
                guard[1] = i
        if wp.static(test_flag):  # the kernels/neighbours.py rebuild test, in registers
            d = wp.vec3(x - particle_position_at_build[i])
            dd = displacement_exceeds(d, half_skin, rebuild_exceeded)
            if wp.static(test_stats):
                record_displacement_stats(dd, step, displacement_max)

    return particle_kick_drift


@wp.kernel
def particle_kick(
    # model
    particle_mass: wp.array(dtype=float),
    particle_inertia: wp.array(dtype=float),
    # state in
    particle_force: wp.array(dtype=wp.vec3),
    particle_torque: wp.array(dtype=wp.vec3),
    particle_rolling: wp.array(dtype=float),
    # parameters
    gravity: wp.vec3,
    dt: float,
    # outputs (updated in place)
    particle_velocity: wp.array(dtype=wp.vec3),
    particle_angular_velocity: wp.array(dtype=wp.vec3),
    first: int,
):
    """Second half kick with the forces at the new positions (``first``: the first particle
    of this launch, warpscrew/parallel.py)."""
    i = wp.tid() + first
    half = 0.5 * dt
    particle_velocity[i] = velocity_half_kick(
        particle_velocity[i], particle_force[i], particle_mass[i], gravity, half
    )
    particle_angular_velocity[i] = spin_half_kick(
        particle_angular_velocity[i],
        particle_torque[i],
        particle_rolling[i],
        particle_inertia[i],
        half,
    )


@wp.kernel
def advance_time(time: wp.array(dtype=wp.float64), dt: wp.float64):
    """Simulation time on the device [s] (so a captured graph can replay many steps), summed
    in float64: a float32 sum of dt = 1.06e-5 s ran 4.4 ms (0.2 %) ahead by t = 2.1 s, each
    add rounding the same way, which turned a rigid helicoid 0.18 rad too far at 400 rpm."""
    time[0] = time[0] + dt


@wp.kernel
def write_probe(target: wp.array(dtype=wp.float64), value: wp.float64):
    """target[0] = value: one write, to test that a device view of pinned host memory reaches
    the host (Simulation._mapped_views)."""
    target[0] = value


@wp.kernel
def wrap_periodic(
    origin: wp.vec3,
    axis: wp.vec3,
    length: float,
    particle_position: wp.array(dtype=wp.vec3),
):
    """Periodic section along the screw axis: s = (x - origin) . axis is kept in [0, L)."""
    i = wp.tid()
    x = particle_position[i]
    s = wp.dot(x - origin, axis)
    if s >= length:
        particle_position[i] = x - length * axis
    elif s < 0.0:
        particle_position[i] = x + length * axis


@wp.kernel(module="unique")
def wrap_periodic_f64(
    origin: wp.vec3d,
    axis: wp.vec3d,
    length: wp.float64,
    period: wp.vec3d,
    particle_position: wp.array(dtype=wp.vec3d),
):
    """:func:`wrap_periodic` in float64; the shift is ``period`` (= L a, the very vector the
    pair and build kernels subtract for an image, so a wrap changes no pair distance)."""
    i = wp.tid()
    x = particle_position[i]
    s = wp.dot(x - origin, axis)
    if s >= length:
        particle_position[i] = x - period
    elif s < wp.float64(0.0):
        particle_position[i] = x + period


def wrap_kernel(precision: str):
    """The periodic wrap for ``precision`` (its inputs: :func:`wrap_inputs`)."""
    return wrap_periodic_f64 if precision == "float64" else wrap_periodic


def wrap_inputs(precision: str, origin, axis, length: float, period) -> list:
    """Inputs of :func:`wrap_kernel` for the section at ``origin`` [m] along the unit ``axis``
    of ``length`` [m]; ``period`` is the float64 L a of :func:`period_vectors_f64`."""
    if precision == "float64":
        return [
            wp.vec3d(*np.asarray(origin, np.float64)),
            wp.vec3d(*np.asarray(axis, np.float64)),
            wp.float64(length),
            period,
        ]
    return [wp.vec3(*origin), wp.vec3(*axis), length]


def period_vectors_f64(origin, axis, length: float) -> tuple:
    """(L a, section origin) [m] as ``wp.vec3d`` for the float64 kernels: the one period vector
    the wrap, the neighbour build and the pair kernels all use."""
    a = np.asarray(axis, dtype=np.float64)
    return wp.vec3d(*(a * float(length))), wp.vec3d(*np.asarray(origin, np.float64))
