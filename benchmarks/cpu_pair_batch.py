"""Experiment, not adopted: sphere-sphere contact on a half list as three passes
over a flat batch of list entries, to let LLVM vectorise the pair law on the CPU.

Warp 1.20 compiles CPU kernels with ``-march=native`` and vectorises a kernel whose arrays are
1-D, contiguous and read and written at the thread index (a float saxpy: 0.43 ns per element,
ymm instructions), while the gathering pair kernel of kernels/particle_pairs.py runs one entry
per instruction. The passes:

    1. gather  (one thread per entry, scalar): entry e = (i, slot) copies what the pair law
       needs of i, of its partner j and of the contact's spring into the channels of
       ``batch_in[c * stride + e]`` (structure of arrays);
    2. law     (one thread per entry, meant to vectorise): the Hertz-Mindlin law of
       kernels/contact_law.py on ``batch_in``, written to ``batch_out``: the force on i, the
       torques on i and j, the rolling budgets, the contact flag and the new spring;
    3. scatter (one thread per sphere i, scalar): i's springs back into the list; the loads of
       its entries summed on i and, with the opposite sign, scattered to j.

Pass 2 is the one-pass kernel's arithmetic op for op (the same formulas in the same order, no
FMA contraction), and pass 3 adds in the same order, so the result is bitwise the one-pass
kernel's; ``main`` checks that before it times anything.

    python -m benchmarks.cpu_pair_batch --n 10000

What it measured (benchmarks/README.md, "Tried and not kept"): bitwise equal, but slower. Pass 2 did
not vectorise (LLVM: "cannot identify array bounds" for the c * stride + e channel index),
and the scalar gather and scatter passes alone cost more than the one-pass kernel. What was
adopted instead is kernels/pair_batched.py (``settings.pair_pass = "batched"``): gather and
law in one native C++ loop with restrict pointers, which clang vectorises with gathers.
"""

import functools

import warp as wp
from warpscrew.kernels.contact_law import SQRT_5_6
from warpscrew.kernels.neighbours import list_slot
from warpscrew.kernels.pair_batched import pair_entries
from warpscrew.kernels.particle_contact import PairParams
from warpscrew.kernels.precision import image_shift, position_vector

# batch_in channels
IN_SEPARATION = 0  # 0-2: x_i - x_j - image shift [m]
IN_VELOCITY_I = 3  # 3-5: v_i [m/s]
IN_VELOCITY_J = 6  # 6-8: v_j [m/s]
IN_SPIN_I = 9  # 9-11: omega_i [rad/s]
IN_SPIN_J = 12  # 12-14: omega_j [rad/s]
IN_SPRING = 15  # 15-17: the tangential spring [m]
IN_RADIUS_I = 18
IN_RADIUS_J = 19
IN_MASS_I = 20
IN_MASS_J = 21
IN_YOUNGS = 22  # E*, G*, zeta, mu, mu_r of the material pair
IN_SHEAR = 23
IN_DAMPING = 24
IN_FRICTION = 25
IN_ROLLING = 26
IN_CHANNELS = 27
# batch_out channels
OUT_FORCE = 0  # 0-2: the force on i [N]
OUT_TORQUE_I = 3  # 3-5: (-a_i n) x F [N m]
OUT_TORQUE_J = 6  # 6-8: (-a_j n) x F [N m]
OUT_ROLLING_I = 9  # mu_r F_n a_i [N m]
OUT_ROLLING_J = 10  # mu_r F_n a_j [N m]
OUT_CONTACT = 11  # 1.0 in contact, else 0.0
OUT_SPRING = 12  # 12-14: the new spring [m]
OUT_CHANNELS = 15


@wp.func
def batch_vec3(batch: wp.array(dtype=float), channel: int, e: int, stride: int) -> wp.vec3:
    """Channels c, c + 1, c + 2 of entry e of a batch (entry e of channel c at c stride + e)."""
    return wp.vec3(
        batch[channel * stride + e],
        batch[(channel + 1) * stride + e],
        batch[(channel + 2) * stride + e],
    )


@wp.func
def batch_set_vec3(batch: wp.array(dtype=float), channel: int, e: int, stride: int, v: wp.vec3):
    batch[channel * stride + e] = v[0]
    batch[(channel + 1) * stride + e] = v[1]
    batch[(channel + 2) * stride + e] = v[2]


@functools.cache
def make_pair_gather_kernel(precision: str = "float32"):
    """Pass 1: ``batch_in[:, e]`` of every entry e < ``entry_count`` (channels IN_*)."""
    position_vec = position_vector(precision)

    @wp.kernel(module="unique")
    def pair_gather(
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        pairs: PairParams,
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        neighbour_index: wp.array(dtype=int),
        neighbour_spring: wp.array(dtype=wp.vec3),
        entry_particle: wp.array(dtype=int),
        entry_slot: wp.array(dtype=int),
        # parameters
        period: position_vec,
        stride: int,  # the batch's channel stride (entries it holds)
        # outputs
        batch_in: wp.array(dtype=float),
        first: int,
    ):
        e = wp.tid() + first
        i = entry_particle[e]
        slot = entry_slot[e]
        code = neighbour_index[slot]
        j = code // 3
        d = particle_position[i] - particle_position[j] - image_shift(code - 3 * j - 1, period)
        batch_set_vec3(batch_in, IN_SEPARATION, e, stride, wp.vec3(d))
        batch_set_vec3(batch_in, IN_VELOCITY_I, e, stride, particle_velocity[i])
        batch_set_vec3(batch_in, IN_VELOCITY_J, e, stride, particle_velocity[j])
        batch_set_vec3(batch_in, IN_SPIN_I, e, stride, particle_angular_velocity[i])
        batch_set_vec3(batch_in, IN_SPIN_J, e, stride, particle_angular_velocity[j])
        batch_set_vec3(batch_in, IN_SPRING, e, stride, neighbour_spring[slot])
        batch_in[IN_RADIUS_I * stride + e] = particle_radius[i]
        batch_in[IN_RADIUS_J * stride + e] = particle_radius[j]
        batch_in[IN_MASS_I * stride + e] = particle_mass[i]
        batch_in[IN_MASS_J * stride + e] = particle_mass[j]
        p = particle_material[i] * pairs.material_count + particle_material[j]
        batch_in[IN_YOUNGS * stride + e] = pairs.youngs[p]
        batch_in[IN_SHEAR * stride + e] = pairs.shear[p]
        batch_in[IN_DAMPING * stride + e] = pairs.damping[p]
        batch_in[IN_FRICTION * stride + e] = pairs.friction[p]
        batch_in[IN_ROLLING * stride + e] = pairs.rolling[p]

    return pair_gather


@functools.cache
def make_pair_law_kernel(rolling: bool):
    """Pass 2: ``batch_out`` from ``batch_in`` entry by entry (channels OUT_*): the
    Hertz-Mindlin law of kernels/contact_law.py (``hertz_mindlin``) and the pair loads of
    ``make_pair_loads`` (kernels/particle_pairs.py), the same formulas in the same order, in
    scalars and without a branch (a select, ``wp.where``, where those take a branch), so that
    LLVM vectorises the loop: Warp's vec3 and struct returns and the branches of the wp.func
    law keep it scalar ("instruction return type cannot be vectorized"). A lane out of contact
    computes garbage that the selects drop.

        F_n = max(4/3 E* sqrt(R* d) d - 2 sqrt(5/6) zeta sqrt(S_n m*) v_n, 0),
        S_n = 2 E* sqrt(R* d); the spring xi rotated into the tangent plane, + v_t dt;
        F_t = -S_t xi - 2 sqrt(5/6) zeta sqrt(S_t m*) v_t, S_t = 8 G* sqrt(R* d),
        capped at mu F_n (xi reset to give the capped force)   [EDEM 2.x Theory Reference]."""

    @wp.kernel(module="unique")
    def pair_law_batch(
        # state in
        batch_in: wp.array(dtype=float),
        # parameters
        dt: float,
        stride: int,
        # outputs
        batch_out: wp.array(dtype=float),
        first: int,
    ):
        e = wp.tid() + first
        dx = batch_in[(IN_SEPARATION + 0) * stride + e]
        dy = batch_in[(IN_SEPARATION + 1) * stride + e]
        dz = batch_in[(IN_SEPARATION + 2) * stride + e]
        ri = batch_in[IN_RADIUS_I * stride + e]
        rj = batch_in[IN_RADIUS_J * stride + e]
        dist = wp.sqrt(dx * dx + dy * dy + dz * dz)
        overlap = (ri + rj) - dist
        contact = overlap > 0.0 and dist > 0.0
        nx = dx / dist
        ny = dy / dist
        nz = dz / dist
        arm_i = ri - 0.5 * overlap
        arm_j = rj - 0.5 * overlap
        # v_rel = (v_i + w_i x (-a_i n)) - (v_j + w_j x (a_j n))
        ax = -arm_i * nx
        ay = -arm_i * ny
        az = -arm_i * nz
        bx = arm_j * nx
        by = arm_j * ny
        bz = arm_j * nz
        wix = batch_in[(IN_SPIN_I + 0) * stride + e]
        wiy = batch_in[(IN_SPIN_I + 1) * stride + e]
        wiz = batch_in[(IN_SPIN_I + 2) * stride + e]
        wjx = batch_in[(IN_SPIN_J + 0) * stride + e]
        wjy = batch_in[(IN_SPIN_J + 1) * stride + e]
        wjz = batch_in[(IN_SPIN_J + 2) * stride + e]
        vx = (batch_in[(IN_VELOCITY_I + 0) * stride + e] + (wiy * az - wiz * ay)) - (
            batch_in[(IN_VELOCITY_J + 0) * stride + e] + (wjy * bz - wjz * by)
        )
        vy = (batch_in[(IN_VELOCITY_I + 1) * stride + e] + (wiz * ax - wix * az)) - (
            batch_in[(IN_VELOCITY_J + 1) * stride + e] + (wjz * bx - wjx * bz)
        )
        vz = (batch_in[(IN_VELOCITY_I + 2) * stride + e] + (wix * ay - wiy * ax)) - (
            batch_in[(IN_VELOCITY_J + 2) * stride + e] + (wjx * by - wjy * bx)
        )
        mi = batch_in[IN_MASS_I * stride + e]
        mj = batch_in[IN_MASS_J * stride + e]
        radius = ri * rj / (ri + rj)
        mass = mi * mj / (mi + mj)
        youngs = batch_in[IN_YOUNGS * stride + e]
        damping_ratio = batch_in[IN_DAMPING * stride + e]
        # hertz_mindlin: the normal force
        normal_speed = -(vx * nx + vy * ny + vz * nz)
        sqrt_rd = wp.sqrt(radius * overlap)
        stiffness_normal = 2.0 * youngs * sqrt_rd
        elastic = (4.0 / 3.0) * youngs * sqrt_rd * overlap
        damping_normal = 2.0 * SQRT_5_6 * damping_ratio * wp.sqrt(stiffness_normal * mass)
        fn = wp.max(elastic - damping_normal * (-normal_speed), 0.0)
        tvx = vx + normal_speed * nx
        tvy = vy + normal_speed * ny
        tvz = vz + normal_speed * nz
        # mindlin_tangential: the spring rotated into the tangent plane, then incremented
        sx = batch_in[(IN_SPRING + 0) * stride + e]
        sy = batch_in[(IN_SPRING + 1) * stride + e]
        sz = batch_in[(IN_SPRING + 2) * stride + e]
        length_old = wp.sqrt(sx * sx + sy * sy + sz * sz)
        sn = sx * nx + sy * ny + sz * nz
        xx = sx - sn * nx
        xy = sy - sn * ny
        xz = sz - sn * nz
        length_new = wp.sqrt(xx * xx + xy * xy + xz * xz)
        rotate = length_new > 1.0e-30
        scale = length_old / length_new
        xx = wp.where(rotate, xx * scale, xx) + tvx * dt
        xy = wp.where(rotate, xy * scale, xy) + tvy * dt
        xz = wp.where(rotate, xz * scale, xz) + tvz * dt
        stiffness = 8.0 * batch_in[IN_SHEAR * stride + e] * wp.sqrt(radius * overlap)
        damping = 2.0 * SQRT_5_6 * damping_ratio * wp.sqrt(stiffness * mass)
        fx = -stiffness * xx - damping * tvx
        fy = -stiffness * xy - damping * tvy
        fz = -stiffness * xz - damping * tvz
        limit = batch_in[IN_FRICTION * stride + e] * fn
        magnitude = wp.sqrt(fx * fx + fy * fy + fz * fz)
        slide = magnitude > limit
        cap = wp.where(magnitude > 0.0, limit / magnitude, 0.0)
        fx = wp.where(slide, wp.where(magnitude > 0.0, fx * cap, 0.0), fx)
        fy = wp.where(slide, wp.where(magnitude > 0.0, fy * cap, 0.0), fy)
        fz = wp.where(slide, wp.where(magnitude > 0.0, fz * cap, 0.0), fz)
        reset = slide and stiffness > 0.0
        xx = wp.where(reset, -(fx + damping * tvx) / stiffness, xx)
        xy = wp.where(reset, -(fy + damping * tvy) / stiffness, xy)
        xz = wp.where(reset, -(fz + damping * tvz) / stiffness, xz)
        fx = fx + fn * nx
        fy = fy + fn * ny
        fz = fz + fn * nz
        # the loads: F on i, (-a_i n) x F on i, (-a_j n) x F on j (F_j = -F)
        cx = -arm_j * nx
        cy = -arm_j * ny
        cz = -arm_j * nz
        batch_out[(OUT_FORCE + 0) * stride + e] = wp.where(contact, fx, 0.0)
        batch_out[(OUT_FORCE + 1) * stride + e] = wp.where(contact, fy, 0.0)
        batch_out[(OUT_FORCE + 2) * stride + e] = wp.where(contact, fz, 0.0)
        batch_out[(OUT_TORQUE_I + 0) * stride + e] = wp.where(contact, ay * fz - az * fy, 0.0)
        batch_out[(OUT_TORQUE_I + 1) * stride + e] = wp.where(contact, az * fx - ax * fz, 0.0)
        batch_out[(OUT_TORQUE_I + 2) * stride + e] = wp.where(contact, ax * fy - ay * fx, 0.0)
        batch_out[(OUT_TORQUE_J + 0) * stride + e] = wp.where(contact, cy * fz - cz * fy, 0.0)
        batch_out[(OUT_TORQUE_J + 1) * stride + e] = wp.where(contact, cz * fx - cx * fz, 0.0)
        batch_out[(OUT_TORQUE_J + 2) * stride + e] = wp.where(contact, cx * fy - cy * fx, 0.0)
        if wp.static(rolling):
            mu_r = batch_in[IN_ROLLING * stride + e]
            batch_out[OUT_ROLLING_I * stride + e] = wp.where(contact, mu_r * fn * arm_i, 0.0)
            batch_out[OUT_ROLLING_J * stride + e] = wp.where(contact, mu_r * fn * arm_j, 0.0)
        batch_out[OUT_CONTACT * stride + e] = wp.where(contact, 1.0, 0.0)
        batch_out[(OUT_SPRING + 0) * stride + e] = wp.where(contact, xx, 0.0)
        batch_out[(OUT_SPRING + 1) * stride + e] = wp.where(contact, xy, 0.0)
        batch_out[(OUT_SPRING + 2) * stride + e] = wp.where(contact, xz, 0.0)

    return pair_law_batch


@functools.cache
def make_pair_scatter_kernel(rolling: bool):
    """Pass 3: per sphere i, the springs back into the list and the loads of its entries
    summed on i and scattered to j (F_j = -F_i), in the order of ``make_pair_loads``."""

    @wp.kernel(module="unique")
    def pair_scatter(
        # state in
        batch_out: wp.array(dtype=float),
        neighbour_index: wp.array(dtype=int),
        neighbour_count: wp.array(dtype=int),
        entry_offset: wp.array(dtype=int),
        # parameters
        slot_stride: wp.vec2i,
        stride: int,
        # outputs (springs assigned; loads added to)
        neighbour_spring: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        first: int,
    ):
        i = wp.tid() + first
        e0 = entry_offset[i]
        force = wp.vec3(0.0)
        torque = wp.vec3(0.0)
        rolling_budget = float(0.0)  # noqa: UP018 (a Warp float variable, not a constant)
        contacts = int(0)  # noqa: UP018
        for k in range(neighbour_count[i]):
            e = e0 + k
            slot = list_slot(i, k, slot_stride)
            neighbour_spring[slot] = batch_vec3(batch_out, OUT_SPRING, e, stride)
            if batch_out[OUT_CONTACT * stride + e] > 0.0:
                j = neighbour_index[slot] // 3
                f = batch_vec3(batch_out, OUT_FORCE, e, stride)
                force += f
                torque += batch_vec3(batch_out, OUT_TORQUE_I, e, stride)
                if wp.static(rolling):
                    rolling_budget += batch_out[OUT_ROLLING_I * stride + e]
                contacts += 1
                wp.atomic_sub(particle_force, j, f)
                wp.atomic_add(particle_torque, j, batch_vec3(batch_out, OUT_TORQUE_J, e, stride))
                if wp.static(rolling):
                    wp.atomic_add(particle_rolling, j, batch_out[OUT_ROLLING_J * stride + e])
                wp.atomic_add(particle_contacts, j, 1)
        wp.atomic_add(particle_force, i, force)
        wp.atomic_add(particle_torque, i, torque)
        if wp.static(rolling):
            wp.atomic_add(particle_rolling, i, rolling_budget)
        wp.atomic_add(particle_contacts, i, contacts)

    return pair_scatter


def main() -> None:
    import argparse
    import time

    import numpy as np
    from warp.utils import array_scan

    import warpscrew as ws
    from benchmarks import settling_bed as sb
    from benchmarks.common import write_result
    from benchmarks.peers import bed as bedmod

    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=10_000)
    p.add_argument("--warmup", type=int, default=3000)
    p.add_argument("--repeat", type=int, default=100)
    a = p.parse_args()
    scene = sb.build_scene(bedmod.make_bed(a.n)).with_overrides({"output.every_steps": 10**9})
    sim = ws.Simulation(scene, device="cpu", threads=1)
    if not sim.half_list or sim.scene.settings.precision != "float32":
        raise SystemExit("the experiment needs the CPU's half list and float32 positions")
    sim.step(a.warmup)
    st, md, dt = sim.state, sim.model, sim.dt
    n = md.particle_count
    count = st.neighbour_count
    offset = wp.zeros(n, dtype=int, device="cpu")
    array_scan(count, offset, inclusive=False)
    entries = int(offset.numpy()[-1] + count.numpy()[-1])
    entry_particle = wp.zeros(entries, dtype=int, device="cpu")
    entry_slot = wp.zeros(entries, dtype=int, device="cpu")
    slot_stride = sim._slot_stride(st.capacity)
    wp.launch(pair_entries, n, [count, offset, slot_stride], [entry_particle, entry_slot])
    batch_in = wp.zeros(IN_CHANNELS * entries, dtype=float, device="cpu")
    batch_out = wp.zeros(OUT_CHANNELS * entries, dtype=float, device="cpu")
    common, loads = sim._pair_arguments(dt)
    gather_args = [
        md.particle_radius,
        md.particle_mass,
        md.particle_material,
        md.pairs,
        st.particle_position,
        st.particle_velocity,
        st.particle_angular_velocity,
        st.neighbour_index,
        st.neighbour_spring,
        entry_particle,
        entry_slot,
        sim.period,
        entries,
        batch_in,
        0,
    ]
    passes = {
        "gather": (make_pair_gather_kernel(), entries, gather_args),
        "law": (make_pair_law_kernel(True), entries, [batch_in, dt, entries, batch_out, 0]),
        "scatter": (
            make_pair_scatter_kernel(True),
            n,
            [batch_out, st.neighbour_index, count, offset, slot_stride, entries]
            + [st.neighbour_spring, *loads, 0],
        ),
    }

    def one_pass() -> None:
        wp.launch(sim._k_pairs, n, [*common, *loads, 0])

    def three_passes() -> None:
        for kernel, dim, args in passes.values():
            wp.launch(kernel, dim, args)

    spring = wp.clone(st.neighbour_spring)
    results = {}
    for name, run in (("one_pass", one_pass), ("three_passes", three_passes)):
        wp.copy(st.neighbour_spring, spring)
        for x in loads:
            x.zero_()
        run()
        results[name] = [x.numpy().copy() for x in (*loads, st.neighbour_spring)]
    bitwise = all(np.array_equal(x, y) for x, y in zip(*results.values(), strict=True))
    print(f"{n} spheres, {entries} half-list entries; three passes bitwise one pass: {bitwise}")
    if not bitwise:
        raise SystemExit("the three passes differ from the one-pass kernel: no timing")

    def time_of(run) -> float:
        wp.copy(st.neighbour_spring, spring)
        t = time.perf_counter()
        for _ in range(a.repeat):
            run()
        return 1e3 * (time.perf_counter() - t) / a.repeat

    ms = {}
    for _round in range(3):  # alternating, the median of three
        for name, run in (("one_pass", one_pass), ("three_passes", three_passes)):
            ms.setdefault(name, []).append(time_of(run))
        for name, (kernel, dim, args) in passes.items():
            ms.setdefault(name, []).append(
                time_of(lambda k=kernel, d=dim, x=args: wp.launch(k, d, x))
            )
    median = {k: float(np.median(v)) for k, v in ms.items()}
    for k, v in median.items():
        print(f"{v:8.3f} ms  {k}")
    write_result(
        "cpu_pair_batch",
        {
            "code": "warpscrew",
            "device": "cpu",
            "n_spheres": n,
            "dt_s": dt,
            "steps": a.repeat,
            "sphere_steps_per_s": n / (1e-3 * median["one_pass"]),
            "entries": entries,
            "bitwise": bitwise,
            "ms_median": median,
        },
    )


if __name__ == "__main__":
    main()
