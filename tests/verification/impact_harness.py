"""Test-only two-body impact integrator that calls the device pair law step by step.

One Warp kernel (one thread) integrates a sphere against a flat rigid wall or against a second
sphere with velocity Verlet, exactly as the engine orders a step (half kick, drift, forces, half
kick; kernels/integrate.py), and calls :func:`warpscrew.kernels.contact_law.hertz_mindlin` with
the engine's geometry (wall: lever arm a = R - delta, R* = R, m* = m; pair: a_i = R_i - delta/2,
R* = R_a R_b / (R_a + R_b), m* = m_a m_b / (m_a + m_b); kernels/particle_contact.py and
particle_pairs.py). Every contact step is recorded, so a test can read the tangential force,
the trial spring (the stored spring rotated into the tangent plane plus v_t dt, the law's
first two lines), the spring the law returned and the tangential stiffness S_t.

``law = LAW_WARPSCREW`` is the law under test. ``law = LAW_LAMMPS`` is LAMMPS'
``gran/hertz/history`` cap (spring plus dashpot capped at mu F_n, spring reset to
-(F + c v_t) / S_t), written here only as a negative control: the property tests must be able
to tell it apart.

Positions are float64 (the engine's ``precision = "float64"`` drift, kernels/integrate.py), so
the overlap of a 0.5-m sphere is not quantised by float32's 6e-8 m at that distance; the law
and velocities are float32 as in the engine.

Units SI. The wall is the plane z = 0 with normal +z; body b is ignored for a wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp
from warpscrew.kernels.contact_law import SQRT_5_6, ContactForce, hertz_mindlin, hertz_normal

from warpscrew.contact import calibrated_damping_ratio

# a test-only module: no adjoint (the step loop mutates its state)
wp.set_module_options({"enable_backward": False})

LAW_WARPSCREW = 0
LAW_LAMMPS = 1
LAW_LIGGGHTS = 2


@wp.func
def lammps_history_law(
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
    """Negative control: Hertz-Mindlin with LAMMPS' cap on spring plus dashpot (the old law)."""
    normal_speed = -wp.dot(relative_velocity, normal)
    fn = hertz_normal(
        overlap, -normal_speed, effective_radius, effective_mass, effective_youngs, damping_ratio
    )
    fn = wp.max(fn, 0.0)
    vt = relative_velocity + normal_speed * normal
    length_old = wp.length(spring)
    xi = spring - wp.dot(spring, normal) * normal
    length_new = wp.length(xi)
    if length_new > 1.0e-30:
        xi = xi * (length_old / length_new)
    xi = xi + vt * dt
    kt = 8.0 * effective_shear * wp.sqrt(effective_radius * overlap)
    c = 2.0 * SQRT_5_6 * damping_ratio * wp.sqrt(kt * effective_mass)
    force = -kt * xi - c * vt
    limit = friction * fn
    magnitude = wp.length(force)
    if magnitude > limit:
        force = force * (limit / magnitude)
        xi = -(force + c * vt) / kt
    result = ContactForce()
    result.force = force + fn * normal
    result.spring = xi
    result.normal_force = fn
    return result


@wp.func
def liggghts_history_law(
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
    """Comparison: LIGGGHTS 3.8 tangential_model_history.h, the spring capped alone and the stick
    branch's dashpot left uncapped (so |F_t| may exceed mu F_n while sticking)."""
    normal_speed = -wp.dot(relative_velocity, normal)
    fn = hertz_normal(
        overlap, -normal_speed, effective_radius, effective_mass, effective_youngs, damping_ratio
    )
    fn = wp.max(fn, 0.0)
    vt = relative_velocity + normal_speed * normal
    length_old = wp.length(spring)
    xi = spring - wp.dot(spring, normal) * normal
    length_new = wp.length(xi)
    if length_new > 1.0e-30:
        xi = xi * (length_old / length_new)
    xi = xi + vt * dt
    kt = 8.0 * effective_shear * wp.sqrt(effective_radius * overlap)
    c = 2.0 * SQRT_5_6 * damping_ratio * wp.sqrt(kt * effective_mass)
    force = -kt * xi
    limit = friction * fn
    magnitude = wp.length(force)
    if magnitude > limit:
        force = force * (limit / magnitude)
        xi = xi * (limit / magnitude)
    else:
        force = force - c * vt
    result = ContactForce()
    result.force = force + fn * normal
    result.spring = xi
    result.normal_force = fn
    return result


@wp.kernel
def two_body_impact(
    # model
    law: int,
    wall: int,
    radius: wp.vec2,
    mass: wp.vec2,
    effective_youngs: float,
    effective_shear: float,
    damping_ratio: float,
    friction: float,
    dt: float,
    max_steps: int,
    # state in / out: [a, b]
    position: wp.array(dtype=wp.vec3d),
    velocity: wp.array(dtype=wp.vec3),
    angular_velocity: wp.array(dtype=wp.vec3),
    # outputs, one row per contact step
    record_force: wp.array(dtype=wp.vec3),
    record_normal_force: wp.array(dtype=float),
    record_trial: wp.array(dtype=wp.vec3),
    record_spring: wp.array(dtype=wp.vec3),
    record_velocity: wp.array(dtype=wp.vec3),
    record_stiffness: wp.array(dtype=float),
    record_overlap: wp.array(dtype=float),
    record_count: wp.array(dtype=int),
):
    xa = position[0]
    xb = position[1]
    va = velocity[0]
    vb = velocity[1]
    wa = angular_velocity[0]
    wb = angular_velocity[1]
    ra = radius[0]
    rb = radius[1]
    ma = mass[0]
    mb = mass[1]
    ia = 0.4 * ma * ra * ra
    ib = 0.4 * mb * rb * rb
    r_star = ra
    m_star = ma
    if wall == 0:
        r_star = ra * rb / (ra + rb)
        m_star = ma * mb / (ma + mb)
    half = 0.5 * dt
    fa = wp.vec3(0.0)
    ta = wp.vec3(0.0)
    tb = wp.vec3(0.0)
    spring = wp.vec3(0.0)
    count = int(0)  # noqa: UP018 (a Warp dynamic variable)
    started = int(0)  # noqa: UP018
    for _step in range(max_steps):
        va = va + fa * (half / ma)
        wa = wa + ta * (half / ia)
        vb = vb - fa * (half / mb)
        wb = wb + tb * (half / ib)
        xa = xa + wp.vec3d(va * dt)
        xb = xb + wp.vec3d(vb * dt)
        fa = wp.vec3(0.0)
        ta = wp.vec3(0.0)
        tb = wp.vec3(0.0)
        n = wp.vec3(0.0, 0.0, 1.0)
        overlap = ra - float(xa[2])
        arm_a = ra - overlap
        arm_b = float(0.0)  # noqa: UP018
        v_rel = va + wp.cross(wa, -arm_a * n)
        if wall == 0:
            d = xa - xb
            dist = wp.length(d)
            n = wp.vec3(d / dist)
            overlap = float(wp.float64(ra) + wp.float64(rb) - dist)
            arm_a = ra - 0.5 * overlap
            arm_b = rb - 0.5 * overlap
            v_rel = (va + wp.cross(wa, -arm_a * n)) - (vb + wp.cross(wb, arm_b * n))
        if overlap > 0.0:
            started = 1
            # the law's own first lines, for the record: rotated spring plus v_t dt
            vt = v_rel - wp.dot(v_rel, n) * n
            length_old = wp.length(spring)
            trial = spring - wp.dot(spring, n) * n
            length_new = wp.length(trial)
            if length_new > 1.0e-30:
                trial = trial * (length_old / length_new)
            trial = trial + vt * dt
            cf = ContactForce()
            if law == 0:
                cf = hertz_mindlin(
                    overlap, n, v_rel, spring, r_star, m_star, effective_youngs,
                    effective_shear, damping_ratio, friction, dt,
                )  # fmt: skip
            elif law == 1:
                cf = lammps_history_law(
                    overlap, n, v_rel, spring, r_star, m_star, effective_youngs,
                    effective_shear, damping_ratio, friction, dt,
                )  # fmt: skip
            else:
                cf = liggghts_history_law(
                    overlap, n, v_rel, spring, r_star, m_star, effective_youngs,
                    effective_shear, damping_ratio, friction, dt,
                )  # fmt: skip
            spring = cf.spring
            fa = cf.force
            ta = wp.cross(-arm_a * n, cf.force)
            tb = wp.cross(arm_b * n, -cf.force)
            if count < record_force.shape[0]:
                record_force[count] = cf.force - cf.normal_force * n
                record_normal_force[count] = cf.normal_force
                record_trial[count] = trial
                record_spring[count] = cf.spring
                record_velocity[count] = vt
                record_stiffness[count] = 8.0 * effective_shear * wp.sqrt(r_star * overlap)
                record_overlap[count] = overlap
            count += 1
        else:
            spring = wp.vec3(0.0)
            if started == 1:
                break
        va = va + fa * (half / ma)
        wa = wa + ta * (half / ia)
        vb = vb - fa * (half / mb)
        wb = wb + tb * (half / ib)
    position[0] = xa
    position[1] = xb
    velocity[0] = va
    velocity[1] = vb
    angular_velocity[0] = wa
    angular_velocity[1] = wb
    record_count[0] = count


@dataclass(frozen=True)
class Solid:
    """An elastic material: Young's modulus E [Pa], Poisson ratio nu, density rho [kg/m^3]."""

    youngs: float
    poisson: float
    density: float


def effective_moduli(a: Solid, b: Solid | None) -> tuple[float, float]:
    """(E*, G*) [Pa] (Hertz, Mindlin): 1/E* = sum (1 - nu^2)/E, 1/G* = sum 2 (2 - nu)(1 + nu)/E;
    a rigid wall (b = None) contributes nothing."""
    inv_e = (1.0 - a.poisson**2) / a.youngs
    inv_g = 2.0 * (2.0 - a.poisson) * (1.0 + a.poisson) / a.youngs
    if b is not None:
        inv_e += (1.0 - b.poisson**2) / b.youngs
        inv_g += 2.0 * (2.0 - b.poisson) * (1.0 + b.poisson) / b.youngs
    return 1.0 / inv_e, 1.0 / inv_g


@dataclass
class Impact:
    """The state after separation and the per-step record of one impact."""

    velocity: np.ndarray  # (2, 3) [m/s]
    angular_velocity: np.ndarray  # (2, 3) [rad/s]
    force: np.ndarray  # (steps, 3) tangential force on body a [N]
    normal_force: np.ndarray  # (steps,) [N]
    trial: np.ndarray  # (steps, 3) trial spring [m]
    spring: np.ndarray  # (steps, 3) spring returned by the law [m]
    slip_velocity: np.ndarray  # (steps, 3) tangential relative velocity [m/s]
    stiffness: np.ndarray  # (steps,) S_t [N/m]
    overlap: np.ndarray  # (steps,) [m]
    dt: float

    @property
    def steps(self) -> int:
        return len(self.normal_force)


def hertz_duration(r_star: float, m_star: float, e_star: float, speed: float) -> float:
    """Undamped Hertz contact time t_c = 2.9432 (m*^2 / (R* E*^2 v))^(1/5) [s] (Johnson 11.2)."""
    return 2.9432 * (m_star**2 / (r_star * e_star**2 * speed)) ** 0.2


def impact(
    *,
    solid_a: Solid,
    radius_a: float,
    velocity_a,
    angular_velocity_a=(0.0, 0.0, 0.0),
    solid_b: Solid | None = None,
    radius_b: float = 0.0,
    density_b: float | None = None,
    velocity_b=(0.0, 0.0, 0.0),
    angular_velocity_b=(0.0, 0.0, 0.0),
    restitution: float = 1.0,
    friction: float = 0.0,
    steps_per_contact: int = 400,
    law: int = LAW_WARPSCREW,
    moduli: tuple[float, float] | None = None,
) -> Impact:
    """Integrate one impact until separation and return the record.

    Body a starts touching (gap 1e-9 of its radius) body b along z: below it a wall z = 0
    (``solid_b = None``) or a sphere of ``radius_b``, ``solid_b`` (``density_b`` overrides its
    density, for the heavy partner of Chung & Ooi test 8). dt = t_c / ``steps_per_contact``
    with t_c the undamped Hertz duration at the normal approach speed. ``moduli`` overrides
    (E*, G*). The damping ratio is the engine's calibrated zeta for ``restitution``.
    """
    va = np.asarray(velocity_a, dtype=np.float64)
    vb = np.asarray(velocity_b, dtype=np.float64)
    ma = solid_a.density * 4.0 / 3.0 * math.pi * radius_a**3
    wall = solid_b is None
    if wall:
        mb, rb = ma, radius_a  # unused by the kernel
        r_star, m_star = radius_a, ma
        xb = np.zeros(3)
        xa = np.array([0.0, 0.0, radius_a * (1.0 + 1e-9)])
    else:
        rho_b = solid_b.density if density_b is None else density_b
        mb = rho_b * 4.0 / 3.0 * math.pi * radius_b**3
        rb = radius_b
        r_star = radius_a * rb / (radius_a + rb)
        m_star = ma * mb / (ma + mb)
        xb = np.zeros(3)
        xa = np.array([0.0, 0.0, (radius_a + rb) * (1.0 + 1e-9)])
    e_star, g_star = moduli if moduli is not None else effective_moduli(solid_a, solid_b)
    approach = -(va[2] - vb[2])
    t_c = hertz_duration(r_star, m_star, e_star, approach)
    dt = t_c / steps_per_contact
    cap = 8 * steps_per_contact
    device = "cpu"
    pos = wp.array([xa, xb], dtype=wp.vec3d, device=device)
    vel = wp.array([va, vb], dtype=wp.vec3, device=device)
    ang = wp.array([angular_velocity_a, angular_velocity_b], dtype=wp.vec3, device=device)
    rec = [wp.zeros(cap, dtype=wp.vec3, device=device) for _ in range(4)]
    rec_f = [wp.zeros(cap, dtype=float, device=device) for _ in range(3)]
    count = wp.zeros(1, dtype=int, device=device)
    wp.launch(
        two_body_impact,
        dim=1,
        inputs=[
            law,
            int(wall),
            wp.vec2(radius_a, rb),
            wp.vec2(ma, mb),
            e_star,
            g_star,
            calibrated_damping_ratio(restitution),
            friction,
            dt,
            cap,
            pos,
            vel,
            ang,
            rec[0],
            rec_f[0],
            rec[1],
            rec[2],
            rec[3],
            rec_f[1],
            rec_f[2],
            count,
        ],
        device=device,
    )
    k = int(count.numpy()[0])
    assert 0 < k < cap, f"impact did not end within {cap} steps ({k} contact steps)"
    return Impact(
        velocity=vel.numpy().astype(np.float64),
        angular_velocity=ang.numpy().astype(np.float64),
        force=rec[0].numpy()[:k].astype(np.float64),
        normal_force=rec_f[0].numpy()[:k].astype(np.float64),
        trial=rec[1].numpy()[:k].astype(np.float64),
        spring=rec[2].numpy()[:k].astype(np.float64),
        slip_velocity=rec[3].numpy()[:k].astype(np.float64),
        stiffness=rec_f[1].numpy()[:k].astype(np.float64),
        overlap=rec_f[2].numpy()[:k].astype(np.float64),
        dt=dt,
    )
