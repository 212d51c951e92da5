"""JKR cohesion (EDEM's "Hertz-Mindlin with JKR") as small ``@wp.func`` pieces.

Convention: gamma [J/m^2] (``Interaction.cohesion_energy``) is the *work of adhesion* w (for two
like surfaces w = 2 x the surface energy). With the contact radius a [m] (Johnson, Kendall &
Roberts 1971; Johnson 1985, 5.5):

    delta(a) = a^2 / R* - sqrt(2 pi gamma a / E*)                 overlap [m] (< 0: a neck)
    F(a)     = 4 E* a^3 / (3 R*) - sqrt(8 pi gamma E* a^3)         repulsive > 0 [N]
    F_po     = 3/2 pi gamma R*                                      pull-off (load control) [N]
    delta_c  = -3/4 (pi^2 gamma^2 R* / E*^2)^(1/3)                  separation (displacement
                                                                    control, F = -5/9 F_po)

With x = sqrt(a) and c = sqrt(2 pi gamma / E*), delta = x^4 / R* - c x: convex in x, its minimum
delta_c at x_c^3 = c R* / 4, so the stable branch x >= x_c is found by Newton from the right
(:func:`jkr_root`). gamma = 0 gives Hertz (a = sqrt(R* delta)).

Hysteresis: a contact forms when the surfaces touch (delta > 0) and then holds down to delta_c;
a held contact is marked by a non-zero tangential spring (its history slot): a held contact
without tangential history stores ``JKR_HELD_SPRING`` [m] along a tangent, whose force S_t x
1e-18 m is far below any resolved load. So no per-contact array is added to the contact list.

Dashpot and friction: the normal dashpot is Hertz-Mindlin's with S_n = 2 E* a, the total
normal force bounded below by -F_po; the tangential law (kernels/contact_law.py) has
S_t = 8 G* a and the Coulomb bound mu (F_n + 2 F_po) (Thornton & Yin 1991, "Impact of elastic
spheres with and without adhesion", Powder Technol. 65; the same load drives rolling friction).
"""

import warp as wp
from warpscrew.kernels.contact_law import (
    SQRT_5_6,
    ContactForce,
    coulomb_tangential,
    mindlin_tangential,
)

JKR_HELD_SPRING = wp.constant(1.0e-18)  # [m] the held mark (its square is a normal float32)
# Newton steps on x = sqrt(a) from jkr_root's start: 3-6 reach 1e-7 for delta > 0.9 delta_c,
# 8 at 0.999 delta_c (a dependent chain: on the CPU the law costs ~4x Hertz-Mindlin)
JKR_NEWTON_STEPS = 8


@wp.func
def jkr_separation(effective_radius: float, effective_youngs: float, gamma: float) -> float:
    """delta_c = -3/4 (pi^2 gamma^2 R* / E*^2)^(1/3) [m] (<= 0), where a held contact ends."""
    q = wp.pi * gamma / effective_youngs
    return -0.75 * wp.cbrt(q * q * effective_radius)


@wp.func
def jkr_root(overlap: float, effective_radius: float, effective_youngs: float, gamma: float):
    """x = sqrt(a) [m^0.5] on the stable branch of delta = x^4 / R* - c x (overlap >= delta_c).

    Start x0 = (R* max(delta, 0))^(1/4) + (c R*)^(1/3): delta(x0) >= delta, since
    (x_h + x_a)^4 >= x_h^4 + 4 x_h x_a^3 + x_a^4 for x_h^4 = R* delta, x_a^3 = c R*, and
    x0 >= 4^(1/3) x_c; so the convex Newton iteration descends monotonically to the root (x is
    kept >= x_c against rounding)."""
    c = wp.sqrt(2.0 * wp.pi * gamma / effective_youngs)
    x_a = wp.cbrt(c * effective_radius)
    x_c = 0.6299605249474366 * x_a  # (1/4)^(1/3) x_a
    x = wp.sqrt(wp.sqrt(effective_radius * wp.max(overlap, 0.0))) + x_a
    # unrolled and branch-free (a dynamic loop with a branch cost 35 x the whole Hertz law on
    # the CPU); the slope floor keeps a step from x_c (slope 0) finite, and it goes right
    floor = 1.0e-3 * c + 1.0e-30
    for _k in range(wp.static(JKR_NEWTON_STEPS)):
        x3 = x * x * x
        slope = wp.max(4.0 * x3 / effective_radius - c, floor)
        x = wp.max(x - (x3 * x / effective_radius - c * x - overlap) / slope, x_c)
    return x


@wp.func
def jkr_holds(
    overlap: float,
    spring: wp.vec3,
    effective_radius: float,
    effective_youngs: float,
    gamma: float,
) -> bool:
    """Whether a contact acts: touching (overlap > 0), or held (non-zero spring) above delta_c."""
    if overlap > 0.0:
        return True
    if gamma > 0.0 and wp.dot(spring, spring) > 0.0:
        return overlap > jkr_separation(effective_radius, effective_youngs, gamma)
    return False


@wp.func
def jkr_normal(
    overlap: float,
    normal_velocity: float,
    effective_radius: float,
    effective_mass: float,
    effective_youngs: float,
    damping_ratio: float,
    gamma: float,
):
    """(F_n [N], a [m]): F_n = max(F(a) - 2 sqrt(5/6) zeta sqrt(S_n m*) v_n, -F_po), S_n = 2 E* a,
    v_n = d(gap)/dt (> 0 separating); F(a) and F_po as the module docstring."""
    x = jkr_root(overlap, effective_radius, effective_youngs, gamma)
    a = x * x
    a3 = a * a * x * x
    elastic = (4.0 / 3.0) * effective_youngs * a3 / effective_radius - wp.sqrt(
        8.0 * wp.pi * gamma * effective_youngs
    ) * (a * x)
    damping = 2.0 * SQRT_5_6 * damping_ratio * wp.sqrt(2.0 * effective_youngs * a * effective_mass)
    pull_off = 1.5 * wp.pi * gamma * effective_radius
    return wp.max(elastic - damping * normal_velocity, -pull_off), a


@wp.func
def jkr_held_spring(spring: wp.vec3, normal: wp.vec3, gamma: float) -> wp.vec3:
    """The spring to store for a held contact: itself, or the held mark along a tangent where it
    is exactly zero (gamma = 0 contacts need no mark: they end at delta = 0)."""
    if gamma > 0.0 and wp.dot(spring, spring) == 0.0:
        t = wp.cross(normal, wp.vec3(1.0, 0.0, 0.0))
        if wp.dot(t, t) < 0.25:
            t = wp.cross(normal, wp.vec3(0.0, 1.0, 0.0))
        return wp.normalize(t) * JKR_HELD_SPRING
    return spring


@wp.func
def hertz_mindlin_jkr(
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
    gamma: float,
) -> ContactForce:
    """Hertz-Mindlin with JKR: the arguments of ``hertz_mindlin`` (kernels/contact_law.py) and
    gamma [J/m^2]; overlap >= delta_c (the caller tests :func:`jkr_holds`). Returns the force
    [N] on this body, the spring [m] (held-marked) and the friction load F_n + 2 F_po [N]."""
    normal_speed = -wp.dot(relative_velocity, normal)  # approach speed > 0
    fn, a = jkr_normal(
        overlap, -normal_speed, effective_radius, effective_mass, effective_youngs,
        damping_ratio, gamma,
    )  # fmt: skip
    load = fn + 3.0 * wp.pi * gamma * effective_radius
    tangential_velocity = relative_velocity + normal_speed * normal
    # overlap a^2 / R*: the tangential law's S_t = 8 G* sqrt(R* overlap) becomes 8 G* a
    tangential = mindlin_tangential(
        spring, normal, tangential_velocity, a * a / effective_radius, load, effective_radius,
        effective_mass, effective_shear, damping_ratio, friction, dt,
    )  # fmt: skip
    tangential.force = tangential.force + fn * normal
    tangential.spring = jkr_held_spring(tangential.spring, normal, gamma)
    return tangential


@wp.func
def hertz_coulomb_jkr(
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
    gamma: float,
) -> ContactForce:
    """JKR normal force with the history-free Coulomb tangential model (the signature of
    :func:`hertz_mindlin_jkr`); the spring slot carries only the held mark."""
    normal_speed = -wp.dot(relative_velocity, normal)
    fn, a = jkr_normal(
        overlap, -normal_speed, effective_radius, effective_mass, effective_youngs,
        damping_ratio, gamma,
    )  # fmt: skip
    load = fn + 3.0 * wp.pi * gamma * effective_radius
    tangential_velocity = relative_velocity + normal_speed * normal
    tangential = coulomb_tangential(normal, tangential_velocity, load, effective_mass, friction, dt)
    tangential.force = tangential.force + fn * normal
    tangential.spring = jkr_held_spring(wp.vec3(0.0), normal, gamma)
    return tangential


def jkr_law(tangential: str):
    """The JKR pair law for a tangential model name (``"mindlin"`` or ``"coulomb"``)."""
    return hertz_mindlin_jkr if tangential == "mindlin" else hertz_coulomb_jkr
