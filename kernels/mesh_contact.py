"""Sphere-triangle contact against triangle-mesh walls (a ``wp.Mesh`` BVH), Hertz-Mindlin with
per-contact tangential history; launched only for scenes with meshes (warpscrew/mesh.py).

Per sphere i (one thread) and one mesh:

1. Candidates: the triangles whose bounding boxes overlap the sphere's box (``mesh_query_aabb``,
   CPU and CUDA alike); for each, the closest point c on the triangle and its region -- face,
   edge or vertex -- by edge functions (:func:`triangle_closest`; robust for slivers). A face
   contact's gap is the plane distance |(x - a) . n_f| with the face normal n_f (the formula of
   an analytic plane, kernels/particle_contact.py ``plane_overlap``, so a flat mesh gives the
   plane's contact); a centre over the triangle's boundary (x - c within ``FACE_TOLERANCE`` of
   the face normal, relative to the gap plus an edge length: float32 round-off on a flat
   patch's shared edge or vertex) is a face contact too; an edge or vertex contact's gap is
   |x - c| along n = (x - c) / |x - c|.
   Touching: gap < r.
2. One contact per flat or convex patch: a touching triangle t is dropped when its contact point
   c_t lies on another touching triangle u (distance from c_t to u at most ``PATCH_TOLERANCE`` r
   plus twice step 1's face band) that ranks above it: a face contact above an edge or vertex
   contact, else the smaller gap, a tie by the lower index. On a flat patch the face contact wins
   over the neighbours' edge and vertex contacts (they lie on its boundary); across a convex edge or
   vertex, where every triangle there reports the same point, the lowest index wins. This is
   LIGGGHTS' rule (``fix wall/gran``, tri_mesh_I.h ``resolveTriSphereContactBary`` and its edge /
   corner de-duplication) without the neighbour lists: "adjacent" is "the point lies on it".
   Concave contacts (a sphere in a groove: two faces) stay two contacts.
3. History: ``MESH_SLOTS`` (triangle, spring) slots per sphere per mesh, double-buffered
   (read ``slot_*_in``, write ``slot_*_out``). A kept contact on triangle t takes the spring of
   the old slot of t; if none, the spring of an old slot whose triangle u is no longer a contact
   and lies within ``CARRY_DISTANCE`` r of c_t (the contact moved onto a neighbour of the same
   patch: rolling across an edge keeps its spring; hertz_mindlin rotates it into the new
   tangent plane). Contacts beyond ``MESH_SLOTS`` get a zero spring each step and are counted in
   ``overflow[0]``.
4. Loads: the Hertz-Mindlin law of the walls (kernels/contact_law.py, R* = r, m* = m), the
   wall's velocity at c from its prescribed motion, v_w = omega a x (c - o(t)) + v, and the
   moment of the reaction about the mesh's axis, ((c - o) x (-F)) . a [N m], into
   ``mesh_torque[i]`` (float64, this pass) and ``mesh_torque_sum[i]`` (added each pass); summed
   on the host for the drive-torque probe (warpscrew/mesh.py).

Forces, torques, rolling budgets and contact counts are *added* to the per-particle sums (the
wall kernel assigns them, the pair kernel and this one add).
"""

import functools

import warp as wp
from warpscrew.kernels.contact_law import hertz_coulomb, hertz_mindlin
from warpscrew.kernels.particle_contact import PairParams, plane_overlap
from warpscrew.kernels.precision import position_vector

MESH_SLOTS = 6
PATCH_TOLERANCE = wp.constant(1.0e-4)
FACE_TOLERANCE = wp.constant(1.0e-6)
CARRY_DISTANCE = wp.constant(0.5)


@wp.struct
class MeshParams:
    """One mesh wall: ``mesh`` the wp.Mesh id; ``points`` (V,) vec3 [m] at the current time and
    ``indices`` (3 T,) int (the wp.Mesh's own arrays); ``material`` index; motion: a point
    ``origin`` o_0 [m] of the rotation axis at ``start_time`` t_0 [s], unit ``axis``, ``omega``
    [rad/s], ``velocity`` v [m/s]; at time t the axis passes o_0 + v max(0, t - t_0), and the
    wall is at rest before t_0."""

    mesh: wp.uint64
    points: wp.array(dtype=wp.vec3)
    indices: wp.array(dtype=int)
    material: int
    origin: wp.vec3
    axis: wp.vec3
    omega: float
    velocity: wp.vec3
    start_time: float


@wp.func
def segment_closest(p: wp.vec3, a: wp.vec3, b: wp.vec3):
    """(closest point on segment ab to p [m], its parameter t in [0, 1])."""
    e = b - a
    t = wp.clamp(wp.dot(p - a, e) / wp.dot(e, e), 0.0, 1.0)
    return a + t * e, t


@wp.func
def triangle_closest(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """(closest point on triangle abc to p [m], region: 0 face, 1 edge, 2 vertex).

    p projects into the face when the three edge functions (e_k x (p - v_k)) . n are >= 0 (each
    twice a sub-triangle's area: accurate in float32 for slivers too, where the barycentric
    products of Ericson's ``ClosestPtPointTriangle``, *Real-Time Collision Detection*, 2005,
    sec. 5.1.5, cancel); else the nearest of the three edges' closest points, an edge region
    inside a segment and a vertex region at its end."""
    n = wp.cross(b - a, c - a)
    ea = wp.dot(wp.cross(b - a, p - a), n)
    eb = wp.dot(wp.cross(c - b, p - b), n)
    ec = wp.dot(wp.cross(a - c, p - c), n)
    if ea >= 0.0 and eb >= 0.0 and ec >= 0.0:
        u = wp.normalize(n)
        return p - wp.dot(p - a, u) * u, 0
    q, t = segment_closest(p, a, b)
    best = wp.length_sq(p - q)
    q2, t2 = segment_closest(p, b, c)
    d2 = wp.length_sq(p - q2)
    if d2 < best:
        q = q2
        t = t2
        best = d2
    q3, t3 = segment_closest(p, c, a)
    if wp.length_sq(p - q3) < best:
        q = q3
        t = t3
    region = 1
    if t <= 0.0 or t >= 1.0:
        region = 2
    return q, region


@wp.func
def triangle_size(a: wp.vec3, b: wp.vec3, c: wp.vec3) -> float:
    """|b - a| + |c - a| [m]: the length scale of a triangle's float32 round-off."""
    return wp.length(b - a) + wp.length(c - a)


@wp.func
def mesh_triangle_gap(mp: MeshParams, t: int, x: wp.vec3):
    """(gap [m], unit normal from the wall to the centre, contact point [m], region: 0 face,
    1 edge, 2 vertex) of a centre x against triangle t (module docstring, step 1)."""
    a = mp.points[mp.indices[3 * t]]
    b = mp.points[mp.indices[3 * t + 1]]
    c = mp.points[mp.indices[3 * t + 2]]
    q, region = triangle_closest(x, a, b, c)
    n = wp.normalize(wp.cross(b - a, c - a))
    side = wp.dot(x - a, n)
    if region != 0:
        # the centre over the triangle's boundary (a flat patch's shared edge or vertex,
        # within round-off): a face contact, so that the normal is the face's exactly
        d = x - q
        along = wp.dot(d, n)
        if wp.length(d - along * n) <= FACE_TOLERANCE * (wp.abs(along) + triangle_size(a, b, c)):
            region = 0
    if region == 0:
        if side < 0.0:
            n = -n
        return wp.abs(side), n, q, region
    d = x - q
    dist = wp.length(d)
    n = wp.vec3(0.0)
    if dist > 0.0:
        n = d / dist
    return dist, n, q, region


@wp.func
def triangle_distance(mp: MeshParams, u: int, q: wp.vec3):
    """(distance [m] from a point q to triangle u, triangle_size of u [m])."""
    a = mp.points[mp.indices[3 * u]]
    b = mp.points[mp.indices[3 * u + 1]]
    c = mp.points[mp.indices[3 * u + 2]]
    p, _region = triangle_closest(q, a, b, c)
    return wp.length(q - p), triangle_size(a, b, c)


@wp.func
def mesh_contact_kept(
    mp: MeshParams, x: wp.vec3, r: float, t: int, gap_t: float, q_t: wp.vec3, region_t: int
):
    """Whether triangle t's contact (gap_t, point q_t, region) is the one of its patch (step 2):
    not when q_t lies on a touching u that ranks above it. A face contact ranks above an edge
    or vertex contact (a point of u's face is at least as near as any other point of u, so the
    rank is the geometric one without comparing gaps at round-off); within a kind the smaller
    gap ranks above, a tie by the lower index."""
    lo = x - wp.vec3(r)
    hi = x + wp.vec3(r)
    query = wp.mesh_query_aabb(mp.mesh, lo, hi)
    u = int(0)
    kept = bool(True)
    while wp.mesh_query_aabb_next(query, u):
        if u != t:
            gap_u, _n, _q, region_u = mesh_triangle_gap(mp, u, x)
            if gap_u < r and gap_u > 0.0:
                above = gap_u < gap_t or (gap_u == gap_t and u < t)
                if region_t != 0 and region_u == 0:
                    above = True
                if region_t == 0 and region_u != 0:
                    above = False
                if above:
                    # on u: within the patch tolerance, or the face band of mesh_triangle_gap
                    dist, size = triangle_distance(mp, u, q_t)
                    if dist <= PATCH_TOLERANCE * r + 2.0 * FACE_TOLERANCE * (r + size):
                        kept = False
    return kept


@functools.cache
def make_mesh_contact_kernel(tangential: str, rolling: bool, precision: str = "float32"):
    """The mesh-wall kernel of one physics variant (cached): adds each sphere's loads from one
    mesh (module docstring). ``precision`` "float64": the face gap is formed in float64 from
    the vec3d centre (plane_overlap's overload) and rounded once; the triangle search runs on
    the centre rounded to float32 (the mesh's points are float32)."""
    position_vec = position_vector(precision)
    pair_law = hertz_mindlin if tangential == "mindlin" else hertz_coulomb

    @wp.func(module="unique")
    def contact_loads(
        mp: MeshParams,
        pairs: PairParams,
        t: int,
        xi: position_vec,
        vi: wp.vec3,
        wi: wp.vec3,
        ri: float,
        mi: float,
        mat_i: int,
        spring: wp.vec3,
        time: float,
        dt: float,
    ):
        """(force [N], torque [N m], rolling budget [N m], new spring [m], axis moment [N m])
        of sphere i against triangle t."""
        x = wp.vec3(xi)
        gap, n, _q, region = mesh_triangle_gap(mp, t, x)
        overlap = ri - gap
        if region == 0:  # a face: the plane's own overlap formula, in the scene's precision
            overlap = plane_overlap(xi, mp.points[mp.indices[3 * t]], n, ri)
        arm = ri - overlap
        v_wall = wp.vec3(0.0)
        origin = mp.origin + mp.velocity * wp.max(time - mp.start_time, 0.0)
        lever = (x - arm * n) - origin
        if time >= mp.start_time:
            v_wall = wp.cross(mp.omega * mp.axis, lever) + mp.velocity
        v_rel = vi + wp.cross(wi, -arm * n) - v_wall
        p = mat_i * pairs.material_count + mp.material
        cf = pair_law(
            overlap, n, v_rel, spring, ri, mi, pairs.youngs[p], pairs.shear[p],
            pairs.damping[p], pairs.friction[p], dt,
        )  # fmt: skip
        budget = float(0.0)
        if wp.static(rolling):
            budget = pairs.rolling[p] * cf.normal_force * arm
        moment = wp.dot(wp.cross(lever, -cf.force), mp.axis)
        return cf.force, wp.cross(-arm * n, cf.force), budget, cf.spring, moment

    @wp.kernel(module="unique")
    def mesh_contact(
        # model
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_material: wp.array(dtype=int),
        pairs: PairParams,
        mp: MeshParams,
        # state in
        particle_position: wp.array(dtype=position_vec),
        particle_velocity: wp.array(dtype=wp.vec3),
        particle_angular_velocity: wp.array(dtype=wp.vec3),
        time: wp.array(dtype=wp.float64),
        slot_triangle_in: wp.array(dtype=int),
        slot_spring_in: wp.array(dtype=wp.vec3),
        # parameters
        dt: float,
        # outputs (slots written, loads added, mesh_torque assigned, mesh_torque_sum added)
        slot_triangle_out: wp.array(dtype=int),
        slot_spring_out: wp.array(dtype=wp.vec3),
        particle_force: wp.array(dtype=wp.vec3),
        particle_torque: wp.array(dtype=wp.vec3),
        particle_rolling: wp.array(dtype=float),
        particle_contacts: wp.array(dtype=int),
        mesh_torque: wp.array(dtype=wp.float64),
        mesh_torque_sum: wp.array(dtype=wp.float64),
        overflow: wp.array(dtype=int),
    ):
        i = wp.tid()
        xi = particle_position[i]
        x = wp.vec3(xi)
        ri = particle_radius[i]
        vi = particle_velocity[i]
        wi = particle_angular_velocity[i]
        mi = particle_mass[i]
        mat_i = particle_material[i]
        now = float(time[0])
        base = i * MESH_SLOTS
        force = wp.vec3(0.0)
        torque = wp.vec3(0.0)
        budget = float(0.0)
        moment = wp.float64(0.0)
        count = int(0)
        # pass 1: the kept contacts' triangles into the new slots (beyond them: no history)
        query = wp.mesh_query_aabb(mp.mesh, x - wp.vec3(ri), x + wp.vec3(ri))
        t = int(0)
        while wp.mesh_query_aabb_next(query, t):
            gap, _n, q, region = mesh_triangle_gap(mp, t, x)
            if gap < ri and gap > 0.0:
                if mesh_contact_kept(mp, x, ri, t, gap, q, region):
                    if count < MESH_SLOTS:
                        slot_triangle_out[base + count] = t
                    else:
                        f, tq, b, _s, m = contact_loads(
                            mp, pairs, t, xi, vi, wi, ri, mi, mat_i, wp.vec3(0.0), now, dt
                        )
                        force += f
                        torque += tq
                        budget += b
                        moment += wp.float64(m)
                        wp.atomic_add(overflow, 0, 1)
                    count += 1
        kept = wp.min(count, MESH_SLOTS)
        # pass 2: each kept contact with its spring (same triangle, else carried: step 3)
        for k in range(kept):
            t = slot_triangle_out[base + k]
            spring = wp.vec3(0.0)
            found = int(0)
            for j in range(MESH_SLOTS):
                if found == 0 and slot_triangle_in[base + j] == t:
                    spring = slot_spring_in[base + j]
                    found = 1
            if found == 0:
                _g, _n, q, _r = mesh_triangle_gap(mp, t, x)
                for j in range(MESH_SLOTS):
                    u = slot_triangle_in[base + j]
                    still = int(0)
                    for m2 in range(kept):
                        if slot_triangle_out[base + m2] == u:
                            still = 1
                    if found == 0 and u >= 0 and still == 0:
                        dist, _size = triangle_distance(mp, u, q)
                        if dist < CARRY_DISTANCE * ri:
                            spring = slot_spring_in[base + j]
                            found = 1
            f, tq, b, s, m = contact_loads(mp, pairs, t, xi, vi, wi, ri, mi, mat_i, spring, now, dt)
            slot_spring_out[base + k] = s
            force += f
            torque += tq
            budget += b
            moment += wp.float64(m)
        for k in range(kept, MESH_SLOTS):
            slot_triangle_out[base + k] = -1
            slot_spring_out[base + k] = wp.vec3(0.0)
        if count > 0:
            particle_force[i] = particle_force[i] + force
            particle_torque[i] = particle_torque[i] + torque
            particle_rolling[i] = particle_rolling[i] + budget
            particle_contacts[i] = particle_contacts[i] + count
        mesh_torque[i] = moment
        mesh_torque_sum[i] = mesh_torque_sum[i] + moment

    return mesh_contact


@wp.kernel
def mesh_move_points(
    rest_points: wp.array(dtype=wp.vec3d),
    origin: wp.vec3d,
    axis: wp.vec3d,
    omega: wp.float64,
    velocity: wp.vec3d,
    start_time: wp.float64,
    time: wp.array(dtype=wp.float64),
    points: wp.array(dtype=wp.vec3),
):
    """points[j] <- o + v s + R(a, omega s) (p_j - o), s = max(0, t - t0) [s]: the prescribed
    rigid motion of a mesh's rest points (V,) [m], in float64 (Rodrigues' rotation formula)
    and rounded once; the caller refits the BVH (wp.Mesh.refit)."""
    j = wp.tid()
    s = wp.max(time[0] - start_time, wp.float64(0.0))
    theta = omega * s
    d = rest_points[j] - origin
    cos_t = wp.cos(theta)
    sin_t = wp.sin(theta)
    along = axis * (wp.dot(axis, d) * (wp.float64(1.0) - cos_t))
    rotated = d * cos_t + wp.cross(axis, d) * sin_t + along
    points[j] = wp.vec3(origin + velocity * s + rotated)


@wp.kernel
def mesh_start_overlap(
    mesh: wp.uint64,
    particle_position: wp.array(dtype=wp.vec3),
    particle_radius: wp.array(dtype=float),
    overlap_fraction: wp.array(dtype=float),
):
    """overlap_fraction[i] <- (r_i - d_i) / r_i, d_i the distance [m] from centre i to the mesh
    (``mesh_query_point_no_sign`` within 2 r_i; -1 where none is that near): the preflight's
    test of spheres that start inside a mesh wall (warpscrew/mesh.py)."""
    i = wp.tid()
    x = particle_position[i]
    r = particle_radius[i]
    q = wp.mesh_query_point_no_sign(mesh, x, 2.0 * r)
    overlap_fraction[i] = -1.0
    if q.result:
        d = wp.length(x - wp.mesh_eval_position(mesh, q.face, q.u, q.v))
        overlap_fraction[i] = (r - d) / r
