"""The first half kick and drift of velocity Verlet, batched for the CPU's vector units
(``Simulation.batch_kick_drift``, the CPU default with float32 positions).

kernels/integrate.py ``kick_drift_kernel`` gives each sphere a thread; on the CPU backend that
is a scalar loop, since Warp's LLVM keeps kernels on ``wp.vec3`` arrays scalar. Here one thread
takes a block of spheres and runs the same arithmetic as one loop in C++ (``wp.func_native``,
compiled by Warp's clang with ``-march=native``), which clang vectorises through ``restrict``
pointers and ``#pragma clang loop vectorize(assume_safety)``:

    v <- v + (dt/2) (F/m + g);   omega <- spin_half_kick(omega, T, M_r, I, dt/2)
        (|omega + (dt/2) T/I| shrunk by (dt/2) M_r / I, never reversed);
    x <- x + dt v                [velocity Verlet, kernels/integrate.py]

with, first, the previous step's second half kick where it was deferred (``pending_kick``),
and after, the run-time guards and the neighbour list's rebuild test: the loop only ORs
whether a sphere tripped a guard (a non-finite state, or a step longer than
``max_step_fraction`` of its radius) or moved more than half the skin since the build; a block
with a tripped guard replays its spheres in order to set ``guard`` exactly as the one-thread
kernel would, and the rebuild flag is set once. The formulas are those of ``velocity_half_kick``
and ``spin_half_kick`` op for op, with ``#pragma clang fp contract(off)``, so the state is
bitwise the per-sphere kernel's (tests/verification/test_pair_batched.py).
"""

import functools

import warp as wp

#: spheres per thread (one vectorised loop)
KICK_BLOCK = 1024

_KICK = r"""{  // velocity_half_kick and spin_half_kick of kernels/integrate.py
    const float hk = 0.5f * dt;
    vx = vx + hk * (fx / mass + gx);
    vy = vy + hk * (fy / mass + gy);
    vz = vz + hk * (fz / mass + gz);
    const float s = hk / inertia;
    const float ux = wx + tx * s, uy = wy + ty * s, uz = wz + tz * s;
    const float magnitude = sqrtf(ux * ux + uy * uy + uz * uz);
    const float loss = rolling * hk / inertia;
    const bool spins = magnitude > loss;
    const float keep = (magnitude - loss) / magnitude;
    wx = spins ? ux * keep : 0.0f;
    wy = spins ? uy * keep : 0.0f;
    wz = spins ? uz * keep : 0.0f;
}"""

_LOOP = r"""
#pragma clang fp contract(off)
const float* __restrict M = particle_mass.data;
const float* __restrict J = particle_inertia.data;
const float* __restrict rad = particle_radius.data;
const float* __restrict Fp = (const float*)particle_force.data;
const float* __restrict Tp = (const float*)particle_torque.data;
const float* __restrict Rp = particle_rolling.data;
const float* __restrict B = (const float*)particle_position_at_build.data;
float* __restrict X = (float*)particle_position.data;
float* __restrict V = (float*)particle_velocity.data;
float* __restrict W = (float*)particle_angular_velocity.data;
const float gx = gravity[0], gy = gravity[1], gz = gravity[2];
const float big = 3.402823466e+38f;  // |x| <= FLT_MAX: finite (false for inf and NaN)
int tripped = 0;
int moved = 0;
#pragma clang loop vectorize(assume_safety)
for (int i = i0; i < i1; ++i) {
    const float fx = Fp[3 * i], fy = Fp[3 * i + 1], fz = Fp[3 * i + 2];
    const float tx = Tp[3 * i], ty = Tp[3 * i + 1], tz = Tp[3 * i + 2];
    const float rolling = Rp[i], mass = M[i], inertia = J[i];
    float vx = V[3 * i], vy = V[3 * i + 1], vz = V[3 * i + 2];
    float wx = W[3 * i], wy = W[3 * i + 1], wz = W[3 * i + 2];
    PENDING_KICK
    THIS_KICK
    W[3 * i] = wx;
    W[3 * i + 1] = wy;
    W[3 * i + 2] = wz;
    const float sx = vx * dt, sy = vy * dt, sz = vz * dt;
    const float x = X[3 * i] + sx, y = X[3 * i + 1] + sy, z = X[3 * i + 2] + sz;
    V[3 * i] = vx;
    V[3 * i + 1] = vy;
    V[3 * i + 2] = vz;
    X[3 * i] = x;
    X[3 * i + 1] = y;
    X[3 * i + 2] = z;
    const bool finite = fabsf(x) <= big && fabsf(y) <= big && fabsf(z) <= big
        && fabsf(vx) <= big && fabsf(vy) <= big && fabsf(vz) <= big;
    const bool fast = sqrtf(sx * sx + sy * sy + sz * sz) > max_step_fraction * rad[i];
    tripped |= (int)(!finite || fast);
    REBUILD_TEST
}
REBUILD_FLAG
if (tripped) {  // the guard as the per-sphere kernel sets it, sphere by sphere
    int* __restrict G = guard.data;
    for (int i = i0; i < i1; ++i) {
        const float vx = V[3 * i], vy = V[3 * i + 1], vz = V[3 * i + 2];
        const float x = X[3 * i], y = X[3 * i + 1], z = X[3 * i + 2];
        const float sx = vx * dt, sy = vy * dt, sz = vz * dt;
        const bool finite = fabsf(x) <= big && fabsf(y) <= big && fabsf(z) <= big
            && fabsf(vx) <= big && fabsf(vy) <= big && fabsf(vz) <= big;
        if (!finite) {
            G[0] = 1;  // GUARD_NONFINITE
            G[1] = i;
        } else if (sqrtf(sx * sx + sy * sy + sz * sz) > max_step_fraction * rad[i]) {
            if (G[0] == 0) {
                G[0] = 2;  // GUARD_FAST
                G[1] = i;
            }
        }
    }
}
"""

_REBUILD_TEST = r"""const float dx = x - B[3 * i], dy = y - B[3 * i + 1], dz = z - B[3 * i + 2];
    moved |= (int)(dx * dx + dy * dy + dz * dz > half_skin * half_skin);"""

_REBUILD_FLAG = "if (moved) rebuild_exceeded.data[0] = 1;"


@functools.cache
def make_batched_kick_drift_kernel(pending_kick: bool, rebuild_flag: bool):
    """The batched kick-drift (cached per variant): ``pending_kick`` applies the previous
    step's deferred second half kick first (kernels/integrate.py ``kick_drift_kernel``);
    ``rebuild_flag`` does the neighbour list's rebuild test (the ``"flag"`` variant there).
    The arguments are ``kick_drift_kernel``'s with ``block`` (spheres per thread) and the
    sphere count before the outputs; ``first`` is the first block of this launch. Float32
    positions."""
    loop = (
        _LOOP.replace("PENDING_KICK", _KICK if pending_kick else "")
        .replace("THIS_KICK", _KICK)
        .replace("REBUILD_TEST", _REBUILD_TEST if rebuild_flag else "")
        .replace("REBUILD_FLAG", _REBUILD_FLAG if rebuild_flag else "")
    )

    @wp.func_native(loop)
    def kick_drift_loop(
        i0: int,
        i1: int,
        particle_mass: wp.array(dtype=float),
        particle_inertia: wp.array(dtype=float),
        particle_radius: wp.array(dtype=float),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_position_at_build: wp.array(dtype=wp.vec3),
        gravity: wp.vec3,
        dt: float,
        max_step_fraction: float,
        half_skin: float,
        particle_position: wp.array(dtype=wp.vec3),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        guard: wp.array(dtype=int),
        rebuild_exceeded: wp.array(dtype=int),
    ): ...

    @wp.kernel(module="unique")
    def particle_kick_drift_batched(
        # model
        particle_mass: wp.array(dtype=float),
        particle_inertia: wp.array(dtype=float),
        particle_radius: wp.array(dtype=float),
        # state in
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_position_at_build: wp.array(dtype=wp.vec3),
        # parameters
        gravity: wp.vec3,
        dt: float,
        max_step_fraction: float,
        half_skin: float,
        block: int,
        particle_count: int,
        # outputs (updated in place)
        particle_position: wp.array(dtype=wp.vec3),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        guard: wp.array(dtype=int),
        rebuild_exceeded: wp.array(dtype=int),
        displacement_max: wp.array(dtype=float),  # unused: the "stats" variant is CUDA's
        first: int,
    ):
        i0 = (wp.tid() + first) * block
        kick_drift_loop(
            i0, wp.min(i0 + block, particle_count), particle_mass, particle_inertia,
            particle_radius, particle_force, particle_torque, particle_rolling,
            particle_position_at_build, gravity, dt, max_step_fraction, half_skin,
            particle_position, particle_velocity, particle_angular_velocity, guard,
            rebuild_exceeded,
        )  # fmt: skip

    return particle_kick_drift_batched
