"""Pair laws: Hertz-Mindlin (no slip) as EDEM defines it, as small ``@wp.func`` pieces.

References
----------
* EDEM 2.x Theory Reference Guide, "Hertz-Mindlin (no slip) contact model":
  F_n = 4/3 E* sqrt(R*) delta^(3/2);  S_n = 2 E* sqrt(R* delta);
  F_n^d = -2 sqrt(5/6) beta sqrt(S_n m*) v_n;  S_t = 8 G* sqrt(R* delta);
  F_t = -S_t delta_t, F_t^d = -2 sqrt(5/6) beta sqrt(S_t m*) v_t, |F_t| <= mu_s F_n.
  Here ``damping_ratio`` zeta >= 0 plays the role of -beta; it is *calibrated* on the host so that
  the simulated restitution equals the requested e exactly (see warpscrew/contact.py), because
  EDEM's beta = ln e / sqrt(ln^2 e + pi^2) is exact only for a linear spring.
* Rolling friction, EDEM "type A" (constant directional torque): |T_r| = mu_r F_n R_i, opposing
  the particle's own angular velocity; applied in the integrator as a resistance that can stop
  but never reverse the spin (warpscrew/kernels/integrate.py).

Conventions: ``normal`` points from the other body to this one (the force on this body is
``+normal`` when repulsive); ``relative_velocity`` is v_this - v_other at the contact point;
the total normal force is clamped at zero (no attraction), so a contact ends when the overlap
returns to zero. (JKR cohesion, kernels/cohesion.py, compiled in only for cohesive scenes, holds
a contact past zero overlap; docs/cohesion.md.)
"""

import warp as wp

SQRT_5_6 = wp.constant(0.9128709291752769)


@wp.struct
class ContactForce:
    """Result of one pair law evaluation.

    force: total contact force on this body [N]; spring: updated tangential history [m];
    normal_force: magnitude of the (clamped) normal force [N], used by rolling friction.
    """

    force: wp.vec3
    spring: wp.vec3
    normal_force: float


@wp.func
def effective_radius(radius_a: float, radius_b: float) -> float:
    """R* = R_a R_b / (R_a + R_b) [m]; pass a very large radius for a flat wall."""
    return radius_a * radius_b / (radius_a + radius_b)


@wp.func
def hertz_normal(
    overlap: float,
    normal_velocity: float,
    effective_radius: float,
    effective_mass: float,
    effective_youngs: float,
    damping_ratio: float,
) -> float:
    """Signed normal force magnitude [N] before clamping.

    F = 4/3 E* sqrt(R*) d^(3/2) - 2 sqrt(5/6) zeta sqrt(S_n m*) v_n, with
    S_n = 2 E* sqrt(R* d) and v_n = d(gap)/dt (> 0 when separating).
    """
    sqrt_rd = wp.sqrt(effective_radius * overlap)
    stiffness_normal = 2.0 * effective_youngs * sqrt_rd
    elastic = (4.0 / 3.0) * effective_youngs * sqrt_rd * overlap
    damping = 2.0 * SQRT_5_6 * damping_ratio * wp.sqrt(stiffness_normal * effective_mass)
    return elastic - damping * normal_velocity


@wp.func
def mindlin_tangential(
    spring: wp.vec3,
    normal: wp.vec3,
    tangential_velocity: wp.vec3,
    overlap: float,
    normal_force: float,
    effective_radius: float,
    effective_mass: float,
    effective_shear: float,
    damping_ratio: float,
    friction: float,
    dt: float,
) -> ContactForce:
    """Mindlin tangential spring with per-contact history; the Coulomb cap acts on the spring.

    The stored spring is first rotated into the current tangent plane (projected, then rescaled
    to keep its length, as LAMMPS' ``pair granular`` does; LIGGGHTS projects without the
    rescale), then incremented by v_t dt; S_t = 8 G* sqrt(R* delta), c = 2 sqrt(5/6) zeta
    sqrt(S_t m*), L = mu F_n.

    * slide, ``S_t |xi| > L``: xi is rescaled so that S_t |xi| = L, and F_t = -L xi / |xi|
      = -S_t xi, with no dashpot;
    * stick, ``S_t |xi| <= L``: F_t = -S_t xi - c v_t, scaled down to |F_t| = L where the
      dashpot lifts it past Coulomb, the spring kept.

    The sliding branch is LIGGGHTS 3.8 ``tangential_model_history.h`` (and Thornton, Cummins &
    Cleary 2013, "An investigation of the comparative behaviour of alternative contact force
    models during inelastic collisions", Powder Technol. 233). The plastic slip of a sliding
    step is the part of the trial spring the cap removes, (1 - L / (S_t |xi|)) xi, parallel to
    xi: the friction force is antiparallel to it, so the energy friction dissipates, L times
    that slip, is never negative. LAMMPS' ``gran/hertz/history`` instead caps spring plus
    dashpot and resets the spring to ``-(F + c v_t) / S_t``; when ``c |v_t| > L`` that spring
    points along the slip and friction adds energy (over Chung & Ooi test 6's sliding range the
    rebound velocity and the spin change then fall 12-25 % short of rigid-body theory).

    The stick branch's cap is ours. LIGGGHTS leaves that dashpot uncapped: at the onset of an
    oblique or spinning impact F_n is mostly its own dashpot, c |v_t| exceeds L while S_t |xi|
    is still below it, and |F_t| reaches many times mu F_n; over test 6's sliding range the
    tangential impulse then exceeds mu (1 + e) m* v_n and the rebound velocity and spin change
    overshoot rigid-body theory by 11-14 %. Capped, they match it within 0.1 %
    (tests/verification/test_chung_ooi.py). Keeping the spring while the total is capped stores
    no energy that the bodies did not pay for: with s = -S_t xi, d = -c v_t and |s| <= L <
    |s + d|, the energy the bodies lose in the step, -F_t . v_t dt = L (s + d) . d dt /
    (c |s + d|), is at least what the spring stores, S_t xi . v_t dt = s . d dt / c, because
    L u . d >= |u| s . d for u = s + d (docs/contact.md). An unloading spring may push along
    the relative velocity; that is the elastic energy it stored coming back, not friction.
    """
    length_old = wp.length(spring)
    xi = spring - wp.dot(spring, normal) * normal
    length_new = wp.length(xi)
    if length_new > 1.0e-30:
        xi = xi * (length_old / length_new)
    xi = xi + tangential_velocity * dt
    stiffness_tangential = 8.0 * effective_shear * wp.sqrt(effective_radius * overlap)
    damping = 2.0 * SQRT_5_6 * damping_ratio * wp.sqrt(stiffness_tangential * effective_mass)
    spring_force = -stiffness_tangential * xi
    limit = friction * normal_force
    magnitude = wp.length(spring_force)
    force = spring_force - damping * tangential_velocity
    if magnitude > limit:
        # magnitude > limit >= 0, so the ratio is finite and in [0, 1)
        ratio = limit / magnitude
        force = spring_force * ratio
        xi = xi * ratio
    else:
        # sticking: the dashpot may not lift the total past Coulomb either (at the start of an
        # oblique impact c |v_t| exceeds mu F_n while the spring is still short); the spring
        # keeps its length, so nothing is stored that points along the motion
        total = wp.length(force)
        if total > limit:
            force = force * (limit / total)
    result = ContactForce()
    result.force = force
    result.spring = xi
    result.normal_force = normal_force
    return result


@wp.func
def coulomb_tangential(
    normal: wp.vec3,
    tangential_velocity: wp.vec3,
    normal_force: float,
    effective_mass: float,
    friction: float,
    dt: float,
) -> ContactForce:
    """History-free regularised Coulomb friction (the cheaper tangential model).

    F_t = -min(mu F_n, m* |v_t| / dt) v_t / |v_t|: the force that would stop the tangential slip
    within one step, capped by Coulomb. No spring is stored, so static friction is approximate
    (micro-slip of order g dt^2 per step under a sustained tangential load).
    """
    speed = wp.length(tangential_velocity)
    result = ContactForce()
    result.spring = wp.vec3(0.0)
    result.normal_force = normal_force
    if speed > 0.0:
        magnitude = wp.min(friction * normal_force, effective_mass * speed / dt)
        result.force = -tangential_velocity * (magnitude / speed)
    else:
        result.force = wp.vec3(0.0)
    return result


@wp.func
def hertz_mindlin(
    overlap: float,
    normal: wp.vec3,
    relative_velocity: wp.vec3,
    spring: wp.vec3,
    effective_radius: float,
    effective_mass: float,
    effective_youngs: float,
    effective_shear: float,
    damping_ratio: float,
    friction: float,
    dt: float,
) -> ContactForce:
    """Full Hertz-Mindlin (no slip) force on this body for one contact with history.

    overlap [m] > 0; normal (unit, other -> this); relative_velocity [m/s] at the contact point;
    spring [m] the tangential history. Returns force [N] on this body, the new spring and the
    clamped normal force magnitude.
    """
    normal_speed = -wp.dot(relative_velocity, normal)  # approach speed > 0
    fn = hertz_normal(
        overlap, -normal_speed, effective_radius, effective_mass, effective_youngs, damping_ratio
    )
    fn = wp.max(fn, 0.0)
    tangential_velocity = relative_velocity + normal_speed * normal
    tangential = mindlin_tangential(
        spring,
        normal,
        tangential_velocity,
        overlap,
        fn,
        effective_radius,
        effective_mass,
        effective_shear,
        damping_ratio,
        friction,
        dt,
    )
    tangential.force = tangential.force + fn * normal
    return tangential


@wp.func
def hertz_coulomb(
    overlap: float,
    normal: wp.vec3,
    relative_velocity: wp.vec3,
    spring: wp.vec3,
    effective_radius: float,
    effective_mass: float,
    effective_youngs: float,
    effective_shear: float,
    damping_ratio: float,
    friction: float,
    dt: float,
) -> ContactForce:
    """Hertz normal force with the history-free Coulomb tangential model (same signature as
    :func:`hertz_mindlin` so kernels can swap it at compile time)."""
    normal_speed = -wp.dot(relative_velocity, normal)
    fn = hertz_normal(
        overlap, -normal_speed, effective_radius, effective_mass, effective_youngs, damping_ratio
    )
    fn = wp.max(fn, 0.0)
    tangential_velocity = relative_velocity + normal_speed * normal
    tangential = coulomb_tangential(normal, tangential_velocity, fn, effective_mass, friction, dt)
    tangential.force = tangential.force + fn * normal
    return tangential
