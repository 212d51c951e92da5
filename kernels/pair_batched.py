"""Sphere-sphere contact on a half list, batched for the CPU's vector units
(``settings.pair_pass = "batched"``, the CPU default where it applies).

The one-pass kernel of kernels/particle_pairs.py gives each sphere a thread that walks its list
entries; on the CPU backend that is a scalar loop, since Warp's LLVM vectorises a kernel only
where its arrays are read at the thread index, and a contact list is gathers. This pass
instead works on a block of spheres at a time, in two loops written in C++ (``wp.func_native``,
compiled by Warp's clang with its ``-march=native``):

    1. law (vectorised): over the block's list entries e, flattened (``entry_offset``,
       ``entry_particle``, ``entry_slot``, rebuilt with the list): gather i, its partner j and
       the contact's spring, and evaluate the Hertz-Mindlin law with history and the pair
       loads. ``restrict`` pointers and ``#pragma clang loop vectorize(assume_safety)`` let
       clang vectorise it with gathers (AVX2: 8 entries per instruction), branches as selects.
       The results go to ``batch[c * batch_stride + e]`` (channels: ``BATCH_CHANNELS``).
    2. scatter (scalar): per sphere i of the block, its springs back into the list, its
       entries' loads summed on i and, with the opposite sign, scattered to j (F_j = -F_i).

    F_n = max(4/3 E* sqrt(R* d) d - 2 sqrt(5/6) zeta sqrt(S_n m*) v_n, 0), S_n = 2 E* sqrt(R* d);
    the spring xi rotated into the tangent plane (length kept), + v_t dt;
    F_t = -S_t xi - 2 sqrt(5/6) zeta sqrt(S_t m*) v_t, S_t = 8 G* sqrt(R* d); where
    S_t |xi| > mu F_n, xi is rescaled to S_t |xi| = mu F_n and F_t = -S_t xi (no dashpot),
    else spring plus dashpot capped at mu F_n; rolling budget mu_r F_n a on each sphere, a_i =
    r_i - d/2   [EDEM 2.x Theory Reference, "Hertz-Mindlin (no slip)"; kernels/contact_law.py].

The law is ``hertz_mindlin`` and ``make_pair_loads`` op for op: the same formulas in the same
order, ``#pragma clang fp contract(off)`` (Warp's own code fuses no multiply-add either), and
IEEE add, multiply, divide and square root round the same in a vector lane as in a scalar
register; a lane out of contact computes values the selects drop. The scatter adds in the
one-pass kernel's order. So the result is bitwise the one-pass kernel's
(tests/verification/test_pair_batched.py), and that kernel stays the reference and the GPU's.
On several CPU threads the ranges end at block boundaries, not where the one-pass kernel's
split, so the loads scattered across a range boundary may be summed in another grouping
(float32 rounding, as between one and two threads).
Float32 positions and the Mindlin tangential model only (Simulation picks the one-pass kernel
otherwise).
"""

import functools

import warp as wp
from warpscrew.kernels.neighbours import list_slot
from warpscrew.kernels.particle_contact import PairParams

#: spheres per block: a block's entries (about 3.6 per sphere on a dense bed) are one
#: vectorised loop, then its spheres one scatter loop
BATCH_BLOCK = 256

#: channels per entry of the batch, written by the law loop and read by the scatter loop (the
#: C++ indexes them by number): 0-2 the force on i [N], 3-5 (-a_i n) x F and 6-8 (-a_j n) x F
#: [N m], 9 and 10 the rolling budgets mu_r F_n a_i and mu_r F_n a_j [N m], 11 the contact flag
#: (1 or 0), 12-14 the new spring [m]
BATCH_CHANNELS = 15

#: The Hertz-Mindlin law of kernels/contact_law.py (``hertz_mindlin``) in C++, op for op, on
#: named float variables: in ``overlap``, unit normal ``nx ny nz`` (other -> this), relative
#: contact velocity ``vx vy vz``, the old spring at ``sp[3 slot + c]``, ``radius`` R*, ``mass`` m*,
#: ``E`` E*, ``tG`` / ``tM`` / ``p`` (the pair's G* and mu as tG[p], tM[p]), ``zeta``, ``dt``,
#: ``s56`` = sqrt(5/6); out ``fn`` (the clamped normal force), ``fx fy fz`` (the total force)
#: and ``xx xy xz`` (the new spring). Shared by the batched pair and wall loops.
HERTZ_MINDLIN_CPP = r"""
    // hertz_normal, clamped at zero
    const float normal_speed = -(vx * nx + vy * ny + vz * nz);
    const float sqrt_rd = sqrtf(radius * overlap);
    const float kn = 2.0f * E * sqrt_rd;
    const float elastic = (4.0f / 3.0f) * E * sqrt_rd * overlap;
    const float dn = 2.0f * s56 * zeta * sqrtf(kn * mass);
    float fn = elastic - dn * (-normal_speed);
    fn = fn >= 0.0f ? fn : 0.0f;
    const float tvx = vx + normal_speed * nx;
    const float tvy = vy + normal_speed * ny;
    const float tvz = vz + normal_speed * nz;
    // mindlin_tangential
    const float sx = sp[3 * slot], sy = sp[3 * slot + 1], sz = sp[3 * slot + 2];
    const float length_old = sqrtf(sx * sx + sy * sy + sz * sz);
    const float sn = sx * nx + sy * ny + sz * nz;
    float xx = sx - sn * nx, xy = sy - sn * ny, xz = sz - sn * nz;
    const float length_new = sqrtf(xx * xx + xy * xy + xz * xz);
    const bool rotate = length_new > 1.0e-30f;
    const float scale = length_old / length_new;
    xx = (rotate ? xx * scale : xx) + tvx * dt;
    xy = (rotate ? xy * scale : xy) + tvy * dt;
    xz = (rotate ? xz * scale : xz) + tvz * dt;
    const float kt = 8.0f * tG[p] * sqrtf(radius * overlap);
    const float dt_damping = 2.0f * s56 * zeta * sqrtf(kt * mass);
    // Coulomb cap on the spring alone; no dashpot while sliding (LIGGGHTS' history model)
    const float sfx = (-kt) * xx, sfy = (-kt) * xy, sfz = (-kt) * xz;
    const float limit = tM[p] * fn;
    const float magnitude = sqrtf(sfx * sfx + sfy * sfy + sfz * sfz);
    const bool slide = magnitude > limit;
    const float ratio = slide ? limit / magnitude : 1.0f;
    float fx = slide ? sfx * ratio : sfx - dt_damping * tvx;
    float fy = slide ? sfy * ratio : sfy - dt_damping * tvy;
    float fz = slide ? sfz * ratio : sfz - dt_damping * tvz;
    // sticking: spring plus dashpot capped at Coulomb too, the spring kept
    const float total = sqrtf(fx * fx + fy * fy + fz * fz);
    const bool over = !slide && total > limit;
    const float cap = over ? limit / total : 1.0f;
    fx = over ? fx * cap : fx;
    fy = over ? fy * cap : fy;
    fz = over ? fz * cap : fz;
    xx = slide ? xx * ratio : xx;
    xy = slide ? xy * ratio : xy;
    xz = slide ? xz * ratio : xz;
    fx = fx + fn * nx;
    fy = fy + fn * ny;
    fz = fz + fn * nz;
"""

_LAW = r"""
#pragma clang fp contract(off)
const int* __restrict ep = entry_particle.data;
const int* __restrict es = entry_slot.data;
const int* __restrict nidx = neighbour_index.data;
const float* __restrict xp = (const float*)particle_position.data;
const float* __restrict vp = (const float*)particle_velocity.data;
const float* __restrict wq = (const float*)particle_angular_velocity.data;
const float* __restrict rad = particle_radius.data;
const float* __restrict mas = particle_mass.data;
const int* __restrict mat = particle_material.data;
const float* __restrict sp = (const float*)neighbour_spring.data;
const float* __restrict tE = youngs.data;
const float* __restrict tG = shear.data;
const float* __restrict tZ = damping.data;
const float* __restrict tM = friction.data;
const float* __restrict tR = rolling.data;
float* __restrict out = batch.data;
const int bs = batch_stride;
const float px = period[0], py = period[1], pz = period[2];
const float s56 = wp::float32(0.9128709291752769);  // SQRT_5_6 of kernels/contact_law.py
#pragma clang loop vectorize(assume_safety)
for (int e = e0; e < e1; ++e) {
    const int i = ep[e];
    const int slot = es[e];
    const int code = nidx[slot];
    const int j = code / 3;
    // x_i - x_j - image L a, then separation(): |d| and r_i + r_j - |d|
    const float fimg = (float)(code - 3 * j - 1);
    const float dx = (xp[3 * i] - xp[3 * j]) - fimg * px;
    const float dy = (xp[3 * i + 1] - xp[3 * j + 1]) - fimg * py;
    const float dz = (xp[3 * i + 2] - xp[3 * j + 2]) - fimg * pz;
    const float ri = rad[i], rj = rad[j];
    const float dist = sqrtf(dx * dx + dy * dy + dz * dz);
    const float overlap = (ri + rj) - dist;
    const bool contact = overlap > 0.0f && dist > 0.0f;
    const float nx = dx / dist, ny = dy / dist, nz = dz / dist;
    const float arm_i = ri - 0.5f * overlap, arm_j = rj - 0.5f * overlap;
    // v_rel = (v_i + w_i x (-a_i n)) - (v_j + w_j x (a_j n))
    const float ax = (-arm_i) * nx, ay = (-arm_i) * ny, az = (-arm_i) * nz;
    const float bx = arm_j * nx, by = arm_j * ny, bz = arm_j * nz;
    const float wix = wq[3 * i], wiy = wq[3 * i + 1], wiz = wq[3 * i + 2];
    const float wjx = wq[3 * j], wjy = wq[3 * j + 1], wjz = wq[3 * j + 2];
    const float vx = (vp[3 * i] + (wiy * az - wiz * ay)) - (vp[3 * j] + (wjy * bz - wjz * by));
    const float vy = (vp[3 * i + 1] + (wiz * ax - wix * az))
        - (vp[3 * j + 1] + (wjz * bx - wjx * bz));
    const float vz = (vp[3 * i + 2] + (wix * ay - wiy * ax))
        - (vp[3 * j + 2] + (wjx * by - wjy * bx));
    const int p = mat[i] * material_count + mat[j];
    const float mi = mas[i], mj = mas[j];
    const float radius = ri * rj / (ri + rj);
    const float mass = mi * mj / (mi + mj);
    const float E = tE[p], zeta = tZ[p];
    HERTZ_MINDLIN
    // the loads: F on i, (-a_i n) x F on i, (-a_j n) x F on j
    const float cx = (-arm_j) * nx, cy = (-arm_j) * ny, cz = (-arm_j) * nz;
    out[0 * bs + e] = contact ? fx : 0.0f;
    out[1 * bs + e] = contact ? fy : 0.0f;
    out[2 * bs + e] = contact ? fz : 0.0f;
    out[3 * bs + e] = contact ? ay * fz - az * fy : 0.0f;
    out[4 * bs + e] = contact ? az * fx - ax * fz : 0.0f;
    out[5 * bs + e] = contact ? ax * fy - ay * fx : 0.0f;
    out[6 * bs + e] = contact ? cy * fz - cz * fy : 0.0f;
    out[7 * bs + e] = contact ? cz * fx - cx * fz : 0.0f;
    out[8 * bs + e] = contact ? cx * fy - cy * fx : 0.0f;
    ROLLING_LAW
    out[11 * bs + e] = contact ? 1.0f : 0.0f;
    out[12 * bs + e] = contact ? xx : 0.0f;
    out[13 * bs + e] = contact ? xy : 0.0f;
    out[14 * bs + e] = contact ? xz : 0.0f;
}
"""

_ROLLING_LAW = r"""const float mu_r = tR[p];
    out[9 * bs + e] = contact ? mu_r * fn * arm_i : 0.0f;
    out[10 * bs + e] = contact ? mu_r * fn * arm_j : 0.0f;"""

_SCATTER = r"""
#pragma clang fp contract(off)
const float* __restrict out = batch.data;
const int* __restrict nidx = neighbour_index.data;
const int* __restrict cnt = neighbour_count.data;
const int* __restrict off = entry_offset.data;
float* __restrict sp = (float*)neighbour_spring.data;
float* __restrict F = (float*)particle_force.data;
float* __restrict T = (float*)particle_torque.data;
float* __restrict R = particle_rolling.data;
int* __restrict C = particle_contacts.data;
const int bs = batch_stride;
const int s0 = slot_stride[0], s1 = slot_stride[1];
for (int i = i0; i < i1; ++i) {
    const int first_entry = off[i];
    const int count = cnt[i];
    float fx = 0.0f, fy = 0.0f, fz = 0.0f, tx = 0.0f, ty = 0.0f, tz = 0.0f, rb = 0.0f;
    int contacts = 0;
    for (int k = 0; k < count; ++k) {
        const int e = first_entry + k;
        const int slot = i * s0 + k * s1;  // kernels/neighbours.py list_slot
        sp[3 * slot] = out[12 * bs + e];
        sp[3 * slot + 1] = out[13 * bs + e];
        sp[3 * slot + 2] = out[14 * bs + e];
        if (out[11 * bs + e] > 0.0f) {
            const int j = nidx[slot] / 3;
            const float gx = out[e], gy = out[bs + e], gz = out[2 * bs + e];
            fx += gx;
            fy += gy;
            fz += gz;
            tx += out[3 * bs + e];
            ty += out[4 * bs + e];
            tz += out[5 * bs + e];
            ROLLING_SUM
            contacts += 1;
            F[3 * j] -= gx;
            F[3 * j + 1] -= gy;
            F[3 * j + 2] -= gz;
            T[3 * j] += out[6 * bs + e];
            T[3 * j + 1] += out[7 * bs + e];
            T[3 * j + 2] += out[8 * bs + e];
            ROLLING_SCATTER
            C[j] += 1;
        }
    }
    F[3 * i] += fx;
    F[3 * i + 1] += fy;
    F[3 * i + 2] += fz;
    T[3 * i] += tx;
    T[3 * i + 1] += ty;
    T[3 * i + 2] += tz;
    ROLLING_OWN
    C[i] += contacts;
}
"""


@functools.cache
def make_batched_pair_kernel(rolling: bool):
    """The batched pair kernel (cached per ``rolling``: the EDEM type-A budget on or off),
    one thread per block of ``block`` spheres: the law over the block's entries, then its
    scatter (module docstring). Its arguments: the one-pass kernel's
    (kernels/particle_pairs.py ``make_pair_kernel``) plus the entry map, ``block``, the
    sphere count, the batch and its stride; ``first``: the first block of this launch (CPU
    threads: warpscrew/parallel.py)."""
    law = _LAW.replace("ROLLING_LAW", _ROLLING_LAW if rolling else "").replace(
        "HERTZ_MINDLIN", HERTZ_MINDLIN_CPP
    )
    scatter = (
        _SCATTER.replace("ROLLING_SUM", "rb += out[9 * bs + e];" if rolling else "")
        .replace("ROLLING_SCATTER", "R[j] += out[10 * bs + e];" if rolling else "")
        .replace("ROLLING_OWN", "R[i] += rb;" if rolling else "")
    )

    @wp.func_native(law)
    def batched_law(
        e0: int,
        e1: int,
        entry_particle: wp.array(dtype=int),
        entry_slot: wp.array(dtype=int),
        neighbour_index: wp.array(dtype=int),
        particle_position: wp.array(dtype=wp.vec3),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        neighbour_spring: wp.array(dtype=wp.vec3),
        youngs: wp.array(dtype=float),
        shear: wp.array(dtype=float),
        damping: wp.array(dtype=float),
        friction: wp.array(dtype=float),
        rolling: wp.array(dtype=float),
        material_count: int,
        period: wp.vec3,
        dt: float,
        batch_stride: int,
        batch: wp.array(dtype=float),
    ): ...

    @wp.func_native(scatter)
    def batched_scatter(
        i0: int,
        i1: int,
        batch: wp.array(dtype=float),
        batch_stride: int,
        neighbour_index: wp.array(dtype=int),
        neighbour_count: wp.array(dtype=int),
        entry_offset: wp.array(dtype=int),
        slot_stride: wp.vec2i,
        neighbour_spring: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
    ): ...

    @wp.kernel(module="unique")
    def particle_pairs_batched(
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        pairs: PairParams,
        # state in
        particle_position: wp.array(dtype=wp.vec3),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        neighbour_index: wp.array(dtype=int),
        neighbour_count: wp.array(dtype=int),
        entry_offset: wp.array(dtype=int),
        entry_particle: wp.array(dtype=int),
        entry_slot: wp.array(dtype=int),
        # parameters
        slot_stride: wp.vec2i,
        period: wp.vec3,
        dt: float,
        block: int,
        particle_count: int,
        batch_stride: int,
        # outputs (batch scratch; springs updated in place; loads added to)
        batch: wp.array(dtype=float),
        neighbour_spring: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        first: int,
    ):
        i0 = (wp.tid() + first) * block
        i1 = wp.min(i0 + block, particle_count)
        e0 = entry_offset[i0]
        e1 = entry_offset[i1 - 1] + neighbour_count[i1 - 1]
        batched_law(
            e0, e1, entry_particle, entry_slot, neighbour_index, particle_position,
            particle_velocity, particle_angular_velocity, particle_radius, particle_mass,
            particle_material, neighbour_spring, pairs.youngs, pairs.shear, pairs.damping,
            pairs.friction, pairs.rolling, pairs.material_count, period, dt, batch_stride,
            batch,
        )  # fmt: skip
        batched_scatter(
            i0, i1, batch, batch_stride, neighbour_index, neighbour_count, entry_offset,
            slot_stride, neighbour_spring, particle_force, particle_torque, particle_rolling,
            particle_contacts,
        )  # fmt: skip

    return particle_pairs_batched


@wp.kernel
def pair_entries(
    # state in
    neighbour_count: wp.array(dtype=int),
    entry_offset: wp.array(dtype=int),
    # parameters
    slot_stride: wp.vec2i,
    # outputs
    entry_particle: wp.array(dtype=int),
    entry_slot: wp.array(dtype=int),
):
    """The flat entry map of a contact list: entry ``entry_offset[i] + k`` (an exclusive scan
    of the counts) is (sphere i, the slot of its k-th entry, kernels/neighbours.py
    ``list_slot``)."""
    i = wp.tid()
    e0 = entry_offset[i]
    for k in range(neighbour_count[i]):
        entry_particle[e0 + k] = i
        entry_slot[e0 + k] = list_slot(i, k, slot_stride)
