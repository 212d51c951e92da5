"""Parallel bonds (Potyondy & Cundall 2004; EDEM "Hertz-Mindlin with bonding") between spheres.

A bond b joins spheres i and j (``bond_pair[b]``) with a cylinder of radius r_b (bond_radius),
area A = pi r_b^2, second moment I = pi r_b^4 / 4 and polar moment J = pi r_b^4 / 2, and
carries, incrementally from zero at formation (Potyondy & Cundall 2004, eqs. 7-12), with
n the unit vector from j to i, v_c the relative velocity of i's contact point to j's
(arms a_i = r_i - delta/2, a_j = r_j - delta/2 as in the pair law, delta = r_i + r_j - |d|)
and w = w_i - w_j:

    F_n <- F_n - k_n A (v_c . n) dt             normal force on i along n [N] (> 0 compressive)
    F_s <- R(F_s) - k_s A v_c,t dt              shear force on i [N]
    M_t <- M_t - k_s J (w . n) dt               twisting moment on i about n [N m]
    M_b <- R(M_b) - k_n I w_t dt                bending moment on i [N m]

R rotates a tangential vector into the current tangent plane (projected, rescaled to its
length). Loads: F_i = F_n n + F_s, T_i = (-a_i n) x F_s + M_t n + M_b; on j, F_j = -F_i and
T_j = (-a_j n) x F_s - M_t n - M_b. The bond breaks for good (all its loads zero from that
step on) when

    sigma = -F_n / A + |M_b| r_b / I > sigma_c    or    tau = |F_s| / A + |M_t| r_b / J > tau_c.

Two passes, so that the sums are deterministic on the GPU: :func:`make_bond_update_kernel`
(a thread per bond: its state and its loads on i and j) and :data:`bond_gather` (a thread per
sphere: its bonds' loads in the fixed order of its CSR row). Bonds are not damped (EDEM's and
Potyondy & Cundall's bonds are not; the Hertz-Mindlin contact in parallel is).
"""

import functools

import warp as wp
from warpscrew.kernels.precision import position_vector


@wp.func
def bond_rotate(v: wp.vec3, normal: wp.vec3) -> wp.vec3:
    """v projected onto the plane normal to ``normal`` and rescaled to its old length."""
    length_old = wp.length(v)
    t = v - wp.dot(v, normal) * normal
    length_new = wp.length(t)
    if length_new > 1.0e-30:
        t = t * (length_old / length_new)
    return t


@wp.func
def bond_min_image(d: wp.vec3, period: wp.vec3) -> wp.vec3:
    """d less the whole periods nearest to it along ``period`` (zero: not periodic)."""
    pp = wp.dot(period, period)
    if pp > 0.0:
        d = d - wp.round(wp.dot(d, period) / pp) * period
    return d


@functools.cache
def make_bond_update_kernel(precision: str = "float32"):
    """The per-bond pass for ``precision`` ``"float32"`` or ``"float64"`` positions (the
    separation formed in that precision, then float32)."""
    position_vec = position_vector(precision)

    @wp.kernel(module="unique")
    def bond_update(
        # model
        particle_radius: wp.array(dtype=float),
        bond_pair: wp.array(dtype=wp.vec2i),
        bond_radius: wp.array(dtype=float),  # r_b [m]
        bond_law: wp.array(dtype=wp.vec4),  # (k_n [N/m^3], k_s [N/m^3], sigma_c, tau_c [Pa])
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        # parameters
        period: wp.vec3,  # the periodic section's axis x length [m] (zero: none)
        dt: float,
        # outputs (bond state updated in place; loads assigned)
        bond_normal_force: wp.array(dtype=float),
        bond_shear: wp.array(dtype=wp.vec3),
        bond_twist: wp.array(dtype=float),
        bond_bend: wp.array(dtype=wp.vec3),
        bond_intact: wp.array(dtype=int),
        bond_force: wp.array(dtype=wp.vec3),  # on i [N]
        bond_torque_i: wp.array(dtype=wp.vec3),  # [N m]
        bond_torque_j: wp.array(dtype=wp.vec3),  # [N m]
        first: int,
    ):
        b = wp.tid() + first
        bond_force[b] = wp.vec3(0.0)
        bond_torque_i[b] = wp.vec3(0.0)
        bond_torque_j[b] = wp.vec3(0.0)
        if bond_intact[b] == 0:
            return
        i = bond_pair[b][0]
        j = bond_pair[b][1]
        d = bond_min_image(wp.vec3(particle_position[i] - particle_position[j]), period)
        dist = wp.length(d)
        n = d / dist
        overlap = particle_radius[i] + particle_radius[j] - dist
        arm_i = particle_radius[i] - 0.5 * overlap
        arm_j = particle_radius[j] - 0.5 * overlap
        wi = particle_angular_velocity[i]
        wj = particle_angular_velocity[j]
        v_c = (particle_velocity[i] + wp.cross(wi, -arm_i * n)) - (
            particle_velocity[j] + wp.cross(wj, arm_j * n)
        )
        w = wi - wj
        law = bond_law[b]
        rb = bond_radius[b]
        area = wp.pi * rb * rb
        inertia = 0.25 * area * rb * rb
        polar = 2.0 * inertia
        v_n = wp.dot(v_c, n)
        w_n = wp.dot(w, n)
        fn = bond_normal_force[b] - law[0] * area * v_n * dt
        fs = bond_rotate(bond_shear[b], n) - law[1] * area * (v_c - v_n * n) * dt
        mt = bond_twist[b] - law[1] * polar * w_n * dt
        mb = bond_rotate(bond_bend[b], n) - law[0] * inertia * (w - w_n * n) * dt
        sigma = -fn / area + wp.length(mb) * rb / inertia
        tau = wp.length(fs) / area + wp.abs(mt) * rb / polar
        if sigma > law[2] or tau > law[3]:  # broken for good
            bond_intact[b] = 0
            fn = 0.0
            fs = wp.vec3(0.0)
            mt = 0.0
            mb = wp.vec3(0.0)
        bond_normal_force[b] = fn
        bond_shear[b] = fs
        bond_twist[b] = mt
        bond_bend[b] = mb
        bond_force[b] = fn * n + fs
        moment = mt * n + mb
        bond_torque_i[b] = wp.cross(-arm_i * n, fs) + moment
        bond_torque_j[b] = wp.cross(-arm_j * n, fs) - moment

    return bond_update


@wp.kernel
def bond_gather(
    # model: each sphere's bonds, CSR (entry 2 b for the bond's i, 2 b + 1 for its j)
    particle_bond_start: wp.array(dtype=int),
    particle_bond_entry: wp.array(dtype=int),
    # state in
    bond_force: wp.array(dtype=wp.vec3),
    bond_torque_i: wp.array(dtype=wp.vec3),
    bond_torque_j: wp.array(dtype=wp.vec3),
    # outputs (added to)
    particle_force: wp.array(dtype=wp.vec3),
    particle_torque: wp.array(dtype=wp.vec3),
    first: int,
):
    """particle_force[i] += sum of its bonds' forces (F_i, or -F_i where it is the bond's j)
    [N], particle_torque[i] likewise [N m], in the CSR row's order."""
    i = wp.tid() + first
    force = wp.vec3(0.0)
    torque = wp.vec3(0.0)
    for k in range(particle_bond_start[i], particle_bond_start[i + 1]):
        e = particle_bond_entry[k]
        b = e // 2
        if e - 2 * b == 0:
            force += bond_force[b]
            torque += bond_torque_i[b]
        else:
            force -= bond_force[b]
            torque += bond_torque_j[b]
    if particle_bond_start[i + 1] > particle_bond_start[i]:
        particle_force[i] = particle_force[i] + force
        particle_torque[i] = particle_torque[i] + torque
