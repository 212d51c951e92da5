"""The screw drive's kinematics from time: held at rest, a linear ramp, then constant speed.

The one definition of the screw's angular speed and angle, used by every kernel that turns
with the screw (the shaft walls in kernels/particle_contact.py, the rigid helicoid in
kernels/helicoid.py). Its float64 host twin is ``warpscrew.screw.drive_speed`` /
``drive_angle`` (the fibre roots' carrier motion, the probes); tests/unit/test_start_time.py
holds the two to the closed form below.

With t0 = ``start_time`` [s], T = ``ramp_time`` [s], omega [rad/s] and tau = max(t - t0, 0):

    omega(t) = omega min(1, tau / T)                     (T > 0)
    phi(t)   = omega tau^2 / (2 T)          for tau < T,
               omega (tau - T / 2)          for tau >= T (T > 0)
    omega(t) = omega for t >= t0, 0 before; phi(t) = omega tau   (T = 0)

phi is the integral of omega(t) from 0: the screw is at rest (phi = 0) until t0.
"""

import warp as wp


@wp.func
def drive_speed(omega: float, start_time: float, ramp_time: float, time: float) -> float:
    """omega(t) [rad/s]: 0 before ``start_time``, then omega min(1, (t - t0) / T)."""
    tau = time - start_time
    if tau < 0.0:
        return 0.0
    if ramp_time > 0.0:
        return omega * wp.min(tau / ramp_time, 1.0)
    return omega


@wp.func
def drive_angle(omega: float, start_time: float, ramp_time: float, time: float) -> float:
    """phi(t) [rad]: 0 before t0, omega tau^2 / (2 T) in the ramp, omega (tau - T/2) after."""
    tau = wp.max(time - start_time, 0.0)
    if ramp_time > 0.0:
        if tau < ramp_time:
            return omega * tau * tau / (2.0 * ramp_time)
        return omega * (tau - 0.5 * ramp_time)
    return omega * tau
