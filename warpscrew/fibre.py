"""Flexible fibres (nylon cantilevers clamped on the screw shaft) as bonded Cosserat rods.

The standalone fibre subsystem the engine couples to particles: it owns the node state (flat
Warp arrays), advances it by sub-stepping inside the engine's outer step, handles the contact of
the fibre nodes with the tube wall and reports the drive torque at the roots. The physics, the
lumping and the time-step bound are documented in ``docs/fibres.md``; the kernels are in
``warpscrew/kernels/fibre.py``.

Per fibre (length L, diameter d, n segments, L0 = L/n, A = pi d^2/4, I = pi d^4/64, J = 2 I):

* bonds: EA/L0 (stretch), kappa G A/L0 (shear, kappa = 0.9), E I/L0 (bending), G J/L0 (twist);
* node mass rho A L0 (half at the two ends); node inertia (isotropic) I_node = m_node
  (d^2/16 + L0^2/12): each half segment's transverse moment of inertia about the node it is
  lumped to;
* damping: translational bond modes (stretch, shear) c = 2 zeta sqrt(k mu) with mu the reduced
  mass of the two nodes (zeta of critical of the bond's own mode); rotational bonds c_r =
  2 zeta E I/(L0 omega_1), stiffness-proportional (Rayleigh) damping that gives the first bending
  mode of the fibre the damping ratio zeta (omega_1 = (beta_1 L)^2/L^2 sqrt(E I/(rho A)),
  beta_1 L = 1.8751 clamped, 4.7300 free); it is applied implicitly, so it never limits dt.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

from .errors import CapacityError, SceneError, StabilityError
from .kernels import fibre as kf
from .kernels import fibre_parallel as kp
from .parallel import Launcher, ScopedCapture, may_capture
from .scene import Fibre, Material, Settings, Tube

SHEAR_COEFFICIENT = 0.9
"""Timoshenko shear coefficient kappa of a circular section (Cowper: 6(1+nu)/(7+6nu) ~ 0.89)."""

STABLE_DT_SAFETY = Settings().fibre_step_safety
"""The default safety factor (``settings.fibre_step_safety``, 0.5) on the linear stability limit
2/omega_max (large rotations, contact stiffening, the Hertz law's rising stiffness); see
docs/fibres.md for the measured margin."""

CONTACT_REFERENCE_OVERLAP = 0.02
"""Wall-contact overlap, as a fraction of the fibre radius, at which the Hertz stiffness enters
the stable-dt bound (a tip pressed with ~dN_1 of the paper's Eq. 1 has ~0.01 r)."""

FIBRE_CONTACT_SLOTS = 16
"""Capacity of each segment's fibre-fibre candidate list (overflow raises CapacityError)."""

FIBRE_CONTACT_SKIN = 1.0
"""Fibre-fibre candidate skin as a multiple of the fibre radius: the list is rebuilt once per
outer step, so no two segments may close a gap larger than this within one outer step."""

QUASI_STATIC_MAX_ITERATIONS = 3
"""Newton (chord) iterations per outer step of the quasi-static treatment (at most one with a
rebuilt Jacobian; 8x as many when the node state was set from outside)."""

QUASI_STATIC_REFRESH = 32
"""Outer steps after which the quasi-static Jacobian is rebuilt even if it still converges."""

QUASI_STATIC_TOLERANCE = 1.0e-9
"""Max-norm of the strain residual (eps/L0 and theta [rad]) at which a fibre is in equilibrium."""

QUASI_STATIC_CONTRACTION = 0.25
"""A chord iteration that shrinks the squared residual by less than this factor asks for a
fresh Jacobian at the next iteration."""

QUASI_STATIC_PERTURBATION = 1.0e-7
"""Forward-difference step of the quasi-static Jacobian (scaled strain units)."""

QUASI_STATIC_FRICTION_VELOCITY = 1.0e-3
"""Regularisation speed [m/s] of the quasi-static wall friction (-mu F_n v_t/sqrt(v_t^2 + v^2))."""

BETA1_CLAMPED = 1.8751040687119611  # first root of cos(x) cosh(x) = -1
BETA1_FREE = 4.730040744862704  # first non-zero root of cos(x) cosh(x) = 1


@dataclass(frozen=True)
class FibreWallProps:
    """Fibre-wall pair properties for Hertz-Mindlin: ``effective_youngs`` E* [Pa],
    ``effective_shear`` G* [Pa], ``damping_ratio`` zeta (EDEM's -beta) and ``friction`` mu."""

    effective_youngs: float
    effective_shear: float
    damping_ratio: float
    friction: float

    @classmethod
    def from_materials(
        cls, fibre: Material, wall: Material, *, restitution: float, friction: float
    ) -> FibreWallProps:
        """E* = 1/((1-nu1^2)/E1 + (1-nu2^2)/E2); G* = 1/(2(2-nu1)(1+nu1)/E1 + (same for 2));
        zeta = -ln e / sqrt(ln^2 e + pi^2) (EDEM's beta, not calibrated for Hertz)."""
        from .contact import edem_beta, effective_shear, effective_youngs

        e_star = effective_youngs(fibre, wall)
        g_star = effective_shear(fibre, wall)
        zeta = -edem_beta(restitution)
        return cls(e_star, g_star, zeta, friction)


@dataclass(frozen=True)
class _FibreProps:
    """Derived per-fibre constants (SI)."""

    length: float
    diameter: float
    segments: int
    youngs: float
    shear: float
    density: float
    damping: float
    clamped: bool
    axial_scale: float

    @property
    def segment_length(self) -> float:
        return self.length / self.segments

    @property
    def area(self) -> float:
        return math.pi * self.diameter**2 / 4.0

    @property
    def second_moment(self) -> float:
        return math.pi * self.diameter**4 / 64.0

    def node_masses(self) -> np.ndarray:
        m = np.full(self.segments + 1, self.density * self.area * self.segment_length)
        m[0] *= 0.5
        m[-1] *= 0.5
        return m

    def node_inertias(self) -> np.ndarray:
        l0 = self.segment_length
        return self.node_masses() * (self.diameter**2 / 16.0 + l0**2 / 12.0)

    def stiffness_translation(self) -> np.ndarray:
        l0 = self.segment_length
        ks = SHEAR_COEFFICIENT * self.shear * self.area / l0 * self.axial_scale
        ka = self.youngs * self.area / l0 * self.axial_scale
        return np.array([ks, ks, ka])

    def stiffness_rotation(self) -> np.ndarray:
        l0 = self.segment_length
        ei = self.youngs * self.second_moment / l0
        gj = self.shear * 2.0 * self.second_moment / l0
        return np.array([ei, ei, gj])

    def first_bending_omega(self) -> float:
        """omega_1 [rad/s] of the Euler-Bernoulli cantilever (or free-free rod)."""
        beta = BETA1_CLAMPED if self.clamped else BETA1_FREE
        ei = self.youngs * self.second_moment
        return beta**2 / self.length**2 * math.sqrt(ei / (self.density * self.area))

    def damping_translation(self) -> np.ndarray:
        """(segments, 3): c = 2 zeta sqrt(k mu) per bond and body axis [N s/m]."""
        m = self.node_masses()
        ma, mb = m[:-1].copy(), m[1:]
        mu = ma * mb / (ma + mb)
        if self.clamped:
            mu[0] = mb[0]  # the root is kinematic (infinite mass)
        k = self.stiffness_translation()
        return 2.0 * self.damping * np.sqrt(k[None, :] * mu[:, None])

    def damping_rotation(self) -> float:
        """c_r = 2 zeta E I/(L0 omega_1) [N m s/rad] (Rayleigh, first mode at zeta)."""
        ei = self.youngs * self.second_moment / self.segment_length
        return 2.0 * self.damping * ei / self.first_bending_omega()

    def signature(self) -> tuple:
        return (
            self.length,
            self.diameter,
            self.segments,
            self.youngs,
            self.shear,
            self.density,
            self.damping,
            self.clamped,
            self.axial_scale,
        )


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def linear_max_omega(props: _FibreProps) -> float:
    """Highest natural frequency [rad/s] of the straight fibre's linearised bond model.

    DOFs per node (u, phi); per bond eps = u_b - u_a + [d0]x (phi_a + phi_b)/2, theta =
    phi_b - phi_a; K = sum B^T diag(k) B; omega_max^2 = max eig of M^-1/2 K M^-1/2 (root
    DOFs removed when clamped). Damping is ignored here (see :meth:`FibreSystem.stable_dt`).
    """
    n = props.segments
    nd = 6 * (n + 1)
    k_mat = np.zeros((nd, nd))
    d0 = np.array([0.0, 0.0, props.segment_length])
    kt = np.diag(props.stiffness_translation())
    kr = np.diag(props.stiffness_rotation())
    eye = np.eye(3)
    half = 0.5 * _skew(d0)
    bt = np.hstack([-eye, half, eye, half])
    br = np.hstack([np.zeros((3, 3)), -eye, np.zeros((3, 3)), eye])
    kb = bt.T @ kt @ bt + br.T @ kr @ br
    for b in range(n):
        s = slice(6 * b, 6 * b + 12)
        k_mat[s, s] += kb
    mass = np.stack([props.node_masses()] * 3 + [props.node_inertias()] * 3, 1)
    mass = mass.reshape(-1)
    keep = slice(6, nd) if props.clamped else slice(0, nd)
    k_mat = k_mat[keep, keep]
    inv_sqrt_m = 1.0 / np.sqrt(mass[keep])
    a = k_mat * inv_sqrt_m[:, None] * inv_sqrt_m[None, :]
    return float(math.sqrt(max(np.linalg.eigvalsh(a)[-1], 0.0)))


def _orientation_for(direction: Sequence[float]) -> np.ndarray:
    """Quaternion (x, y, z, w) rotating e_z onto ``direction`` (unit)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    c = float(d[2])
    if c > 1.0 - 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    if c < -1.0 + 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = np.cross([0.0, 0.0, 1.0], d)
    axis /= np.linalg.norm(axis)
    angle = math.acos(c)
    return np.concatenate([axis * math.sin(angle / 2), [math.cos(angle / 2)]])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


class FibreSystem:
    """All fibres of a scene on one device (see module docstring and docs/fibres.md).

    Device arrays (node index = fibre * nodes_per_fibre + k, k = 0 at the root):
    ``node_position`` [m], ``node_velocity`` [m/s], ``node_orientation`` (quat, body z along the
    fibre), ``node_angular_velocity`` [rad/s] (world frame), ``node_external_force`` [N] and
    ``node_external_torque`` [N m] (filled by the engine once per outer step, held over the
    substeps, never cleared here), ``node_mass`` [kg], ``node_radius`` [m] (fibre radius),
    ``node_wall_force`` [N] (wall contact force of the last inner step), ``segment_node_a/b``
    (capsule segments, int).
    """

    def __init__(self) -> None:  # use from_fibres
        self.device = None

    # ----------------------------------------------------------------------------------
    @classmethod
    def from_fibres(
        cls,
        fibres: Sequence[Fibre],
        materials: Mapping[str, Material],
        *,
        device,
        settings: Settings,
        carrier_origin=(0.0, 0.0, 0.0),
        carrier_axis=(0.0, 0.0, 1.0),
        tube: Tube | None = None,
        tube_contact: FibreWallProps | None = None,
        gravity=(0.0, 0.0, -9.81),
        fibre_contact: FibreWallProps | None = None,
    ) -> FibreSystem:
        """Build the device model and the rest state (straight fibres, carrier angle 0).

        ``fibre_contact``: the fibre-fibre pair properties, required when
        ``settings.fibre_fibre_contact`` is on (ignored otherwise)."""
        if len(fibres) == 0:
            raise SceneError("fibres", "count", 0, "at least one fibre")
        segs = {f.segments for f in fibres}
        if len(segs) != 1:
            raise SceneError(
                "fibres", "segments", sorted(segs), "the same segment count for every fibre"
            )
        if tube is not None and tube_contact is None:
            raise SceneError("fibres", "tube_contact", None, "FibreWallProps when a tube is given")
        settings.validate()
        treatment = settings.fibre_treatment
        if treatment == "quasi_static":
            for i, f in enumerate(fibres):
                if not f.clamped:
                    raise SceneError(
                        f"fibre {i}",
                        "clamped",
                        f.clamped,
                        "a clamped fibre with fibre_treatment 'quasi_static' (a free fibre has "
                        "no static equilibrium)",
                    )
        with_contact = bool(settings.fibre_fibre_contact)
        if with_contact and treatment in ("quasi_static", "rigid"):
            raise SceneError(
                "settings",
                "fibre_fibre_contact",
                True,
                f"false with fibre_treatment {treatment!r} (fibre-fibre contact is implemented "
                "for 'substep' and 'axial_scaled' only)",
            )
        if with_contact and fibre_contact is None:
            raise SceneError(
                "fibres", "fibre_contact", None, "FibreWallProps when fibre_fibre_contact is on"
            )
        scale = settings.fibre_axial_stiffness_scale if treatment == "axial_scaled" else 1.0
        self = cls()
        self.device = wp.get_device(device)
        self.launcher = Launcher(str(self.device), 1)  # Simulation passes its own
        self.settings = settings
        self.treatment = treatment
        self.fibre_count = len(fibres)
        self.segments = fibres[0].segments
        self.nodes_per_fibre = self.segments + 1
        self.carrier_origin = tuple(float(x) for x in carrier_origin)
        axis = np.asarray(carrier_axis, dtype=float)
        self.carrier_axis = tuple(float(x) for x in axis / np.linalg.norm(axis))
        self.gravity = tuple(float(x) for x in gravity)
        self.tube = tube
        self.tube_contact = tube_contact
        self.fibre_contact = fibre_contact if with_contact else None

        props: list[_FibreProps] = []
        for i, f in enumerate(fibres):
            f.validate(i)
            if f.material not in materials:
                raise SceneError(
                    f"fibre {i}", "material", f.material, "the name of a material passed in"
                )
            m = materials[f.material]
            props.append(
                _FibreProps(
                    float(f.length),
                    float(f.diameter),
                    int(f.segments),
                    float(m.youngs_modulus),
                    float(m.shear_modulus),
                    float(m.density),
                    float(f.damping),
                    bool(f.clamped),
                    float(scale),
                )
            )
        self._props = props

        n, npf = self.fibre_count, self.nodes_per_fibre
        pos = np.zeros((n, npf, 3))
        quat = np.zeros((n, npf, 4))
        mass = np.zeros((n, npf))
        inertia = np.zeros((n, npf))
        radius = np.zeros((n, npf))
        rest_len = np.zeros((n, self.segments))
        k_t = np.zeros((n, self.segments, 3))
        c_t = np.zeros((n, self.segments, 3))
        k_r = np.zeros((n, self.segments, 3))
        c_r = np.zeros((n, self.segments))
        for i, (f, p) in enumerate(zip(fibres, props)):
            d = np.asarray(f.direction, dtype=float)
            d /= np.linalg.norm(d)
            s = np.arange(npf) * p.segment_length
            pos[i] = np.asarray(f.root, dtype=float)[None, :] + s[:, None] * d[None, :]
            quat[i] = _orientation_for(d)[None, :]
            mass[i] = p.node_masses()
            inertia[i] = p.node_inertias()
            radius[i] = 0.5 * p.diameter
            rest_len[i] = p.segment_length
            k_t[i] = p.stiffness_translation()[None, :]
            c_t[i] = p.damping_translation()
            k_r[i] = p.stiffness_rotation()[None, :]
            c_r[i] = p.damping_rotation()

        dev = self.device

        def arr(a, dtype):
            return wp.array(np.ascontiguousarray(a), dtype=dtype, device=dev)

        v3 = wp.vec3
        self.node_position = arr(pos.reshape(-1, 3), v3)
        self.node_orientation = arr(quat.reshape(-1, 4), wp.quat)
        self.node_position_residual = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_rotation_residual = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_velocity = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_angular_velocity = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_external_force = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_external_torque = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_force = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_torque = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_wall_spring = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_wall_force = wp.zeros(n * npf, dtype=v3, device=dev)
        self.node_mass = arr(mass.reshape(-1), float)
        self.node_inertia = arr(inertia.reshape(-1), float)
        self.node_radius = arr(radius.reshape(-1), float)
        self.node_rest_position = arr(pos.reshape(-1, 3), v3)
        self.node_rest_orientation = arr(quat.reshape(-1, 4), wp.quat)
        self._scratch_c = wp.zeros(n * npf, dtype=float, device=dev)
        self._scratch_d = wp.zeros(n * npf, dtype=v3, device=dev)
        self.bond_rest_length = arr(rest_len.reshape(-1), float)
        self.bond_stiffness_translation = arr(k_t.reshape(-1, 3), v3)
        self.bond_damping_translation = arr(c_t.reshape(-1, 3), v3)
        self.bond_stiffness_rotation = arr(k_r.reshape(-1, 3), v3)
        self.bond_damping_rotation = arr(c_r.reshape(-1), float)
        self._bond_energy = wp.zeros(n * self.segments, dtype=wp.float64, device=dev)
        clamped = np.array([1 if f.clamped else 0 for f in fibres], dtype=np.int32)
        carried = np.array([1 if f.carrier is not None else 0 for f in fibres], dtype=np.int32)
        self.fibre_clamped = arr(clamped, int)
        self.fibre_carried = arr(carried, int)
        self.fibre_root_position = arr(pos[:, 0, :], v3)
        self.fibre_root_orientation = arr(quat[:, 0, :], wp.quat)
        self.fibre_root_torque = wp.zeros(n, dtype=wp.float64, device=dev)
        seg_a = (np.arange(n)[:, None] * npf + np.arange(self.segments)[None, :]).reshape(-1)
        self.segment_node_a = arr(seg_a.astype(np.int32), int)
        self.segment_node_b = arr((seg_a + 1).astype(np.int32), int)
        self._substeps_done = 0
        self.wall_radius = float(tube.radius) if tube is not None else 0.0
        self._build_contact(props)
        self._build_quasi_static()
        self._stable_dt = self._compute_stable_dt()
        self._build_structs()
        return self

    def _build_contact(self, props: Sequence[_FibreProps]) -> None:
        """Fibre-fibre contact arrays (only when the option is on; empty loads otherwise)."""
        dev = self.device
        nseg = self.fibre_count * self.segments
        size = nseg if self.fibre_contact is not None else 0
        self.segment_contact_force_a = wp.zeros(size, dtype=wp.vec3, device=dev)
        self.segment_contact_force_b = wp.zeros(size, dtype=wp.vec3, device=dev)
        self.segment_contact_torque_a = wp.zeros(size, dtype=wp.vec3, device=dev)
        self.segment_contact_torque_b = wp.zeros(size, dtype=wp.vec3, device=dev)
        self._contact = None
        if self.fibre_contact is None:
            return
        from .kernels import fibre_contact as kc

        r_max = max(0.5 * p.diameter for p in props)
        l_max = max(p.segment_length for p in props)
        l_min = min(p.segment_length for p in props)
        d_max = 2.0 * r_max
        skin = FIBRE_CONTACT_SKIN * r_max
        self.contact_gap_limit = 2.0 * r_max + skin
        # midpoints of two segments whose axes come within g are within L_seg + g of each other
        self.contact_query_radius = l_max + self.contact_gap_limit
        # same-fibre segments j apart leave a straight gap (j - 1) L0: skip those below 2 d
        self.contact_self_exclusion = max(2, math.ceil(2.0 * d_max / l_min - 1e-12) + 1)
        self.segment_contact_candidate = wp.full(
            nseg * FIBRE_CONTACT_SLOTS, -1, dtype=int, device=dev
        )
        self.segment_contact_count = wp.zeros(nseg, dtype=int, device=dev)
        self._contact_midpoint = wp.zeros(nseg, dtype=wp.vec3, device=dev)
        self._contact_overflow = wp.zeros(2, dtype=int, device=dev)
        self._contact_grid = wp.HashGrid(32, 32, 32, device=dev)
        self.contact_active_segments = 0  # segments with candidates at the last rebuild
        c = kc.FibreContact()
        c.segment_node_a = self.segment_node_a
        c.segment_node_b = self.segment_node_b
        c.candidate = self.segment_contact_candidate
        c.candidate_count = self.segment_contact_count
        c.capacity = FIBRE_CONTACT_SLOTS
        c.segments_per_fibre = self.segments
        c.self_exclusion = self.contact_self_exclusion
        p = self.fibre_contact
        c.effective_youngs = float(p.effective_youngs)
        c.effective_shear = float(p.effective_shear)
        c.damping_ratio = float(p.damping_ratio)
        c.friction = float(p.friction)
        self._contact = c
        self._kc = kc

    def _build_quasi_static(self) -> None:
        """Quasi-static solver arrays (only for fibre_treatment 'quasi_static')."""
        self._qs = None
        if self.treatment != "quasi_static":
            return
        dev = self.device
        n, npf, seg = self.fibre_count, self.nodes_per_fibre, self.segments
        nz = (7 if self.tube is not None else 6) * seg  # + one wall unknown per free node
        f64 = wp.float64
        self.qs_bond_eps = wp.zeros(n * seg, dtype=wp.vec3d, device=dev)
        self.qs_bond_theta = wp.zeros(n * seg, dtype=wp.vec3d, device=dev)
        self.qs_written_position = wp.zeros(n * npf, dtype=wp.vec3, device=dev)
        self.qs_written_orientation = wp.zeros(n * npf, dtype=wp.quat, device=dev)
        self.qs_jacobian = wp.zeros(n * nz * nz, dtype=f64, device=dev)
        self.qs_pivot = wp.zeros(n * nz, dtype=int, device=dev)
        self.qs_age = wp.full(n, -1, dtype=int, device=dev)
        self.qs_residual_norm = wp.zeros(n, dtype=f64, device=dev)
        self.qs_iterations = wp.zeros(n, dtype=int, device=dev)
        self.qs_factorisations = wp.zeros(n, dtype=int, device=dev)
        q = kf.QuasiStatic()
        q.bond_eps = self.qs_bond_eps
        q.bond_theta = self.qs_bond_theta
        q.bond_mid = wp.zeros(n * seg, dtype=wp.quatd, device=dev)
        self.node_contact_stiffness = wp.zeros(n * npf, dtype=wp.mat33, device=dev)
        q.node_stiffness = self.node_contact_stiffness
        self.qs_node_contact = wp.zeros(n * npf, dtype=f64, device=dev)
        q.node_contact = self.qs_node_contact
        self.qs_hold = wp.zeros(n, dtype=int, device=dev)
        q.hold = self.qs_hold
        q.node_x = wp.zeros(n * npf, dtype=wp.vec3d, device=dev)
        q.node_q = wp.zeros(n * npf, dtype=wp.quatd, device=dev)
        q.node_f = wp.zeros(n * npf, dtype=wp.vec3d, device=dev)
        q.node_tau = wp.zeros(n * npf, dtype=wp.vec3d, device=dev)
        q.node_wall = wp.zeros(n * npf, dtype=wp.vec3d, device=dev)
        q.written_position = self.qs_written_position
        q.written_orientation = self.qs_written_orientation
        q.residual = wp.zeros(n * nz, dtype=f64, device=dev)
        q.trial = wp.zeros(n * nz, dtype=f64, device=dev)
        q.step = wp.zeros(n * nz, dtype=f64, device=dev)
        q.jacobian = self.qs_jacobian
        q.pivot = self.qs_pivot
        q.age = self.qs_age
        q.residual_norm = self.qs_residual_norm
        q.iterations = self.qs_iterations
        q.factorisations = self.qs_factorisations
        q.max_iterations = QUASI_STATIC_MAX_ITERATIONS
        q.refresh = QUASI_STATIC_REFRESH
        q.tolerance = QUASI_STATIC_TOLERANCE
        q.contraction = QUASI_STATIC_CONTRACTION
        q.perturbation = QUASI_STATIC_PERTURBATION
        q.friction_velocity = QUASI_STATIC_FRICTION_VELOCITY
        self._qs = q

    # ----------------------------------------------------------------------------------
    def _compute_stable_dt(self) -> float:
        """min over fibres of SAFETY * 2/omega_max * (sqrt(1 + z^2) - z) (Belytschko's central
        difference bound with damping), z = 2 zeta: the explicit stretch/shear bond damping set
        per bond gives the highest chain mode ~sqrt(2) zeta, and the velocity lag costs more;
        z = 2 zeta keeps the measured margin at ~2 for zeta in [0, 1] (docs/fibres.md)."""
        if self.treatment == "quasi_static":
            return math.inf  # no bond (or wall) dynamics: equilibrium solved every outer step
        cache: dict[tuple, float] = {}
        best = math.inf
        for p in self._props:
            key = p.signature()
            if key not in cache:
                omega2 = 0.0 if self.treatment == "rigid" else linear_max_omega(p) ** 2
                zeta = 0.0 if self.treatment == "rigid" else 2.0 * p.damping
                if self.tube is not None:
                    omega2 += self._contact_omega2(p)
                    zeta = max(zeta, self.tube_contact.damping_ratio)
                if self.fibre_contact is not None:
                    omega2 += self._fibre_contact_omega2(p)
                    zeta = max(zeta, self.fibre_contact.damping_ratio)
                if omega2 <= 0.0:
                    cache[key] = math.inf
                else:
                    cache[key] = (
                        self.settings.fibre_step_safety
                        * 2.0
                        / math.sqrt(omega2)
                        * (math.sqrt(1.0 + zeta * zeta) - zeta)
                    )
            best = min(best, cache[key])
        return best

    def _contact_omega2(self, p: _FibreProps) -> float:
        """(k_n + k_t)/m + k_t r^2/I of the lightest node at the reference overlap (Hertz:
        k_n = 2 E* sqrt(R* delta), k_t = 8 G* sqrt(R* delta))."""
        r = 0.5 * p.diameter
        big_r = self.tube.radius
        r_star = r * big_r / (big_r - r)
        root = math.sqrt(r_star * CONTACT_REFERENCE_OVERLAP * r)
        k_n = 2.0 * self.tube_contact.effective_youngs * root
        k_t = 8.0 * self.tube_contact.effective_shear * root
        m = float(p.node_masses()[-1])
        inertia = float(p.node_inertias()[-1])
        return (k_n + k_t) / m + k_t * r * r / inertia

    def _fibre_contact_omega2(self, p: _FibreProps) -> float:
        """k_n/m* of a fibre-fibre contact at the reference overlap between two of the lightest
        nodes (Hertz k_n = 2 E* sqrt(R* delta), R* = r/2, m* = m/2; the history-free friction
        has no tangential spring)."""
        r = 0.5 * p.diameter
        k_n = (
            2.0
            * self.fibre_contact.effective_youngs
            * math.sqrt(0.5 * r * CONTACT_REFERENCE_OVERLAP * r)
        )
        return k_n / (0.5 * float(p.node_masses()[-1]))

    def stable_dt(self) -> float:
        """Conservative explicit time step of the fibre bonds (and wall contact) [s]."""
        return self._stable_dt

    def substep_count(self, dt_outer: float) -> int:
        """Inner steps per outer step: ceil(dt_outer / stable_dt), the bonds (substep,
        axial_scaled: scaled stiffness), the wall and the fibre-fibre contact all in the bound
        (rigid: the contacts only); 1 for quasi_static (one equilibrium solve per outer step).
        ``settings.fibre_substeps`` > 0 overrides the count but may not exceed the bound
        (StabilityError)."""
        if self.treatment == "quasi_static":
            return 1
        needed = 1
        if math.isfinite(self._stable_dt):
            needed = max(1, math.ceil(dt_outer / self._stable_dt * (1.0 - 1e-12)))
        if self.settings.fibre_substeps > 0:
            steps = int(self.settings.fibre_substeps)
            if steps < needed:
                raise StabilityError(
                    f"settings.fibre_substeps = {steps} gives a fibre step of "
                    f"{dt_outer / steps:.3e} s, above the stable bound {self._stable_dt:.3e} s "
                    f"of the fibre bonds and contacts (treatment {self.treatment!r}); use at "
                    f"least {needed} or 0 (automatic)"
                )
            return steps
        return needed

    # ----------------------------------------------------------------------------------
    def substep(self, dt_outer: float, carrier_angle: float, carrier_omega: float) -> None:
        """Advance all fibres by ``dt_outer`` [s]; the carrier is at ``carrier_angle`` [rad] at
        the start and turns at ``carrier_omega`` [rad/s] (constant over the step)."""
        if not (dt_outer > 0.0 and math.isfinite(dt_outer)):
            raise SceneError("fibres", "dt_outer", dt_outer, "a finite time step > 0 s")
        steps = self.substep_count(dt_outer)
        self._advance(dt_outer / steps, steps, carrier_angle, carrier_omega)
        self._substeps_done = 1 if self._qs is not None else steps

    def advance(
        self, dt: float, steps: int, carrier_angle: float = 0.0, carrier_omega: float = 0.0
    ) -> None:
        """``steps`` inner steps of exactly ``dt`` [s] (tests, insertion); root_torque() then
        averages over them. No stability check: see :meth:`stable_dt`. Quasi-static: one
        equilibrium solve for the interval steps * dt."""
        self._advance(dt, steps, carrier_angle, carrier_omega)
        self._substeps_done = 1 if self._qs is not None else steps

    def _build_structs(self) -> None:
        """Group the arrays into the kernel structs (model, state, loads, carrier, wall)."""
        m = kf.FibreModel()
        m.nodes_per_fibre = self.nodes_per_fibre
        for name in (
            "node_mass",
            "node_inertia",
            "node_radius",
            "node_rest_position",
            "node_rest_orientation",
            "bond_rest_length",
            "bond_stiffness_translation",
            "bond_damping_translation",
            "bond_stiffness_rotation",
            "bond_damping_rotation",
            "fibre_clamped",
            "fibre_carried",
        ):
            setattr(m, name, getattr(self, name))
        st = kf.FibreState()
        for name in (
            "node_position",
            "node_position_residual",
            "node_orientation",
            "node_rotation_residual",
            "node_velocity",
            "node_angular_velocity",
            "node_wall_spring",
        ):
            setattr(st, name, getattr(self, name))
        ld = kf.FibreLoads()
        for name in (
            "node_external_force",
            "node_external_torque",
            "node_force",
            "node_torque",
            "node_wall_force",
        ):
            setattr(ld, name, getattr(self, name))
        ld.scratch_c = self._scratch_c
        ld.scratch_d = self._scratch_d
        c = kf.Carrier()
        c.origin = wp.vec3(*self.carrier_origin)
        c.axis = wp.vec3(*self.carrier_axis)
        c.angle = 0.0
        c.omega = 0.0
        c.gravity = wp.vec3(*self.gravity)
        w = kf.Wall()
        if self.tube is not None:
            t, p = self.tube, self.tube_contact
            w.origin = wp.vec3(*t.origin)
            w.axis = wp.vec3(*t.axis)
            w.radius = self.wall_radius
            w.length = float(t.length)
            w.effective_youngs = float(p.effective_youngs)
            w.effective_shear = float(p.effective_shear)
            w.damping_ratio = float(p.damping_ratio)
            w.friction = float(p.friction)
        sl = kf.SegmentLoads()
        sl.force_a = self.segment_contact_force_a
        sl.force_b = self.segment_contact_force_b
        sl.torque_a = self.segment_contact_torque_a
        sl.torque_b = self.segment_contact_torque_b
        self._segment_loads = sl
        self._model, self._state, self._loads, self._carrier, self._wall = m, st, ld, c, w
        self._build_per_node()
        if self._qs is not None:
            self._kernel = kf.static_kernel(self.tube is not None)
        else:
            self._kernel = kf.advance_kernel(
                self.tube is not None, self.treatment == "rigid", self._contact is not None
            )

    def _build_per_node(self) -> None:
        """The per-node GPU variant (kernels/fibre_parallel.py) when ``settings.fibre_kernel``
        asks for it ("auto": on CUDA, for the substep and axial_scaled treatments without
        fibre-fibre contact; the per-fibre kernel otherwise). Its inner steps are captured in
        a CUDA graph (``settings.cuda_graphs``), replayed every outer step; a graph bakes in
        the struct arguments, so every rebuild of the structs drops the captured graphs."""
        choice = self.settings.fibre_kernel
        supported = (
            self.treatment in ("substep", "axial_scaled")
            and self._contact is None
            and self._qs is None
        )
        if choice == "per_warp" and not (self.device.is_cuda or wp.config.enable_cpu_blocks):
            raise SceneError(
                "settings",
                "fibre_kernel",
                choice,
                f"'auto', 'per_fibre', 'per_node' or 'per_block' on {self.device} (the per_warp "
                "kernel trades values between the lanes of a warp: CUDA devices only, or the "
                "CPU with Warp's experimental wp.config.enable_cpu_blocks = True, for testing)",
            )
        if choice == "per_warp" and self.nodes_per_fibre > kp.WARP_LANES:
            raise SceneError(
                "settings",
                "fibre_kernel",
                choice,
                f"at most {kp.WARP_LANES} nodes per fibre for the per_warp kernel (a warp per "
                f"fibre, a lane per node); this screw has {self.nodes_per_fibre}: use "
                "'per_block'",
            )
        if choice in ("per_node", "per_block", "per_warp") and not supported:
            raise SceneError(
                "settings",
                "fibre_kernel",
                choice,
                f"'auto' or 'per_fibre' with fibre_treatment {self.treatment!r}"
                + (" and fibre_fibre_contact on" if self._contact is not None else "")
                + f" (the {choice} kernel implements 'substep' and 'axial_scaled' without "
                "fibre-fibre contact)",
            )
        self.per_node = supported and (
            choice in ("per_node", "per_block", "per_warp")
            or (choice == "auto" and self.device.is_cuda)
        )
        # per_block: the per-node phases of all inner steps in one launch (a block per fibre);
        # "auto" on CUDA: half the step time of per_node with graphs on the default screw,
        # bitwise the same
        self.per_block = self.per_node and choice != "per_node"
        # per_warp: the per-block phases with the lanes trading values through shuffles;
        # "auto" on CUDA where a fibre fits a warp: about 8 % faster than per_block on the
        # default screw as run (step graphs, lagged checks), bitwise per_block (gpu_check)
        self.per_warp = self.per_block and (
            choice == "per_warp"
            or (choice == "auto" and self.device.is_cuda and self.nodes_per_fibre <= kp.WARP_LANES)
        )
        self._graphs: dict = {}
        self._graphs_seen: set = set()
        self.capturing = False  # inside a step graph's capture (Simulation._step_graphed)
        self.graph_version = getattr(self, "graph_version", 0) + 1
        # the carrier's (angle [rad], rate [rad/s]) at the start of the outer step, read by
        # the per-node and per-fibre kernels from the device, so that a graph replays it
        self._carrier_motion = wp.zeros(1, dtype=wp.vec2, device=self.device)
        if not self.per_node:
            return
        nbonds = self.fibre_count * self.segments
        bl = kp.BondLoads()
        bl.force = wp.zeros(nbonds, dtype=wp.vec3, device=self.device)
        bl.torque_a = wp.zeros(nbonds, dtype=wp.vec3, device=self.device)
        bl.torque_b = wp.zeros(nbonds, dtype=wp.vec3, device=self.device)
        self._bond_loads = bl
        self._node_kernel = kp.node_kernel(bool(self.tube is not None))
        if self.per_warp:
            self._block_kernel = kp.warp_kernel(bool(self.tube is not None))
        elif self.per_block:
            self._block_kernel = kp.block_kernel(bool(self.tube is not None))
            self._block_threads = kp.block_threads(self.nodes_per_fibre, self.device.is_cuda)
        from .parallel import graphs_supported

        self.use_graphs = bool(self.settings.cuda_graphs) and graphs_supported(self.device)

    def _launch_per_node(self, h: float, steps: int) -> None:
        """The ``steps`` inner steps of length h [s] as 3 launches each (per bond, per node,
        per fibre); the carrier motion is read from ``_carrier_motion``."""
        nbonds = self.fibre_count * self.segments
        nodes = self.fibre_count * self.nodes_per_fibre
        m, st, ld = self._model, self._state, self._loads
        if self.per_warp:  # all inner steps in one launch, a warp per fibre
            args = [m, st, ld, self._carrier, self._wall, self._carrier_motion, float(h)]
            args += [int(steps), self.fibre_root_torque]
            lanes = kp.WARP_LANES
            self.launcher.run(self._block_kernel, self.fibre_count * lanes, args, lanes)
            return
        if self.per_block:  # all inner steps in one launch, a block per fibre on CUDA
            threads, lanes = self._block_threads
            args = [m, st, ld, self._carrier, self._wall, self._bond_loads, self._carrier_motion]
            args += [float(h), int(steps), threads, lanes, self.fibre_root_torque]
            block = threads if self.device.is_cuda else None
            self.launcher.run(self._block_kernel, self.fibre_count * threads, args, block)
            return
        for s in range(steps):
            run = self.launcher.run  # replays recorded launches (warpscrew/parallel.py)
            run(kp.fibre_bond_kernel, nbonds, [m, st, self._bond_loads])
            run(
                self._node_kernel,
                nodes,
                [m, st, ld, self._carrier, self._wall, self._bond_loads, float(h)],
            )
            run(
                kp.fibre_rotation_kernel,
                self.fibre_count,
                [
                    m,
                    st,
                    ld,
                    self._carrier,
                    self._carrier_motion,
                    float(h),
                    s,
                    self.fibre_root_torque,
                ],
            )

    def set_carrier_motion(self, angle: float, omega: float) -> None:
        """Carrier angle [rad] at the start of the next outer step and rate [rad/s], on the
        device, for the per-node and per-fibre kernels (the quasi-static one takes them as
        struct fields)."""
        self._carrier_motion.fill_(wp.vec2(float(angle), float(omega)))

    @property
    def graphable(self) -> bool:
        """Whether a step graph may hold this system's advance: one launch sequence per outer
        step with no host logic between launches (the per-node kernels, or the per-fibre
        kernel without fibre-fibre contact), not the quasi-static solve."""
        return self._qs is None and self._contact is None

    def _advance_per_node(self, h: float, steps: int) -> None:
        """Per-node advance (the carrier motion already on the device: _advance); on CUDA the
        launches of one (h, steps) are captured in a graph the second time they are met (the
        first run loads the modules) and replayed after."""
        if self.capturing:  # the step graph holds these launches
            self._launch_per_node(h, steps)
            return
        key = (float(h), int(steps))
        graph = self._graphs.get(key)
        # not beside other threads' launches (Launcher.fork): a capture then would record
        # theirs too (warpscrew/parallel.py, docs/concurrency.md); it waits for a step alone
        if graph is None and self.use_graphs and key in self._graphs_seen and may_capture():
            try:
                with ScopedCapture(self.device) as capture:
                    self._launch_per_node(h, steps)
                graph = self._graphs[key] = capture.graph
            except Exception as err:  # noqa: BLE001 - any capture failure: run uncaptured
                import warnings

                warnings.warn(
                    f"CUDA graph capture of the fibre inner steps failed ({err}); running "
                    f"them as plain launches (settings.cuda_graphs = false silences this)",
                    stacklevel=3,
                )
                self.use_graphs = False
        if graph is not None:
            wp.capture_launch(graph)
            return
        self._graphs_seen.add(key)
        self._launch_per_node(h, steps)

    def set_wall_radius(self, radius: float) -> None:
        """Move the tube wall to ``radius`` [m] (e.g. to insert straight fibres that are longer
        than the clearance: shrink it from r_s + L to R while the carrier turns)."""
        if self.tube is None:
            raise SceneError("fibres", "tube", None, "a tube to move")
        self.wall_radius = float(radius)
        self._wall.radius = self.wall_radius
        self._graphs.clear()  # the wall struct is baked into a captured graph
        self.graph_version += 1

    def _advance(self, h: float, steps: int, angle: float, omega: float) -> None:
        if self._qs is not None:  # one equilibrium solve at the end of the whole interval
            # the static kernel takes the carrier motion as struct fields
            self._carrier.angle = float(angle)
            self._carrier.omega = float(omega)
            wp.launch(
                self._kernel,
                dim=self.fibre_count,
                device=self.device,
                inputs=[
                    self._model,
                    self._state,
                    self._loads,
                    self._carrier,
                    self._wall,
                    self._qs,
                    float(h * steps),
                    self.fibre_root_torque,
                ],
            )
            return
        # the other kernels read it from the device; inside a step graph's capture it is
        # written outside the graph, before each replay (Simulation._graphed)
        if not self.capturing:
            self.set_carrier_motion(angle, omega)
        if self.per_node:  # the GPU variant (kernels/fibre_parallel.py)
            self._advance_per_node(h, steps)
            return
        if self._contact is None:  # all inner steps in one launch
            self._launch_advance(h, steps, 0)
            return
        if not self._update_contact_candidates():  # no pair can touch in this outer step
            for a in (
                self.segment_contact_force_a,
                self.segment_contact_force_b,
                self.segment_contact_torque_a,
                self.segment_contact_torque_b,
            ):
                a.zero_()
            self._launch_advance(h, steps, 0)
            return
        for s in range(steps):  # contact loads need every fibre's nodes: one launch per step
            if s:  # inner step s starts at this angle (step 0's is set above)
                self.set_carrier_motion(angle + omega * h * s, omega)
            wp.launch(
                self._kc.fibre_contact_forces,
                dim=self.fibre_count * self.segments,
                device=self.device,
                inputs=[self._model, self._state, self._contact, float(h), self._segment_loads],
            )
            self._launch_advance(h, 1, 1 if s else 0)

    def _launch_advance(self, h: float, steps: int, accumulate: int) -> None:
        # a fibre's inner steps take ~20 us per fibre on one core: 16 fibres per thread at least
        self.launcher.launch(
            self._kernel,
            self.fibre_count,
            min_chunk=512,
            inputs=[
                self._model,
                self._state,
                self._loads,
                self._carrier,
                self._wall,
                self._segment_loads,
                self._carrier_motion,
                float(h),
                int(steps),
                int(accumulate),
                self.fibre_root_torque,
                # the energy ledger's fibre advance takes its struct here (warpscrew/energy.py)
                *getattr(self, "ledger_args", ()),
            ],
        )

    def _update_contact_candidates(self) -> bool:
        """Rebuild the fibre-fibre candidate lists (hash grid of segment midpoints); False when
        no segment has a candidate (then the inner steps need no contact launches)."""
        kc, c = self._kc, self._contact
        nseg = self.fibre_count * self.segments
        wp.launch(
            kc.segment_midpoints,
            dim=nseg,
            device=self.device,
            inputs=[self._state, c, self._contact_midpoint],
        )
        self._contact_grid.build(self._contact_midpoint, self.contact_query_radius)
        self._contact_overflow.zero_()
        wp.launch(
            kc.fibre_contact_candidates,
            dim=nseg,
            device=self.device,
            inputs=[
                self._state,
                c,
                self._contact_grid.id,
                self._contact_midpoint,
                float(self.contact_query_radius),
                float(self.contact_gap_limit),
                self._contact_overflow,
            ],
        )
        over, active = (int(v) for v in self._contact_overflow.numpy())
        if over:
            raise CapacityError(
                f"fibre-fibre contact list overflow: a fibre segment has {over} neighbouring "
                f"segments within {self.contact_gap_limit:.3g} m, above the capacity "
                f"{FIBRE_CONTACT_SLOTS}; the fibres are packed tighter than the model allows"
            )
        self.contact_active_segments = active
        return active > 0

    def contact_loads(self) -> tuple[np.ndarray, np.ndarray]:
        """(n_nodes, 3) fibre-fibre contact force [N] and torque [N m] on every node from the
        last inner step (zeros when the contact is off)."""
        nn = self.fibre_count * self.nodes_per_fibre
        force = np.zeros((nn, 3))
        torque = np.zeros((nn, 3))
        if self._contact is None:
            return force, torque
        seg = self.segments
        npf = self.nodes_per_fibre
        a = (np.arange(self.fibre_count)[:, None] * npf + np.arange(seg)[None, :]).reshape(-1)
        np.add.at(force, a, self.segment_contact_force_a.numpy())
        np.add.at(force, a + 1, self.segment_contact_force_b.numpy())
        np.add.at(torque, a, self.segment_contact_torque_a.numpy())
        np.add.at(torque, a + 1, self.segment_contact_torque_b.numpy())
        return force, torque

    def set_particle_contact_stiffness(
        self,
        particle_radius: wp.array,
        particle_material: wp.array,
        particle_position: wp.array,
        fibre_material: int,
        pairs,
        slot_segment: wp.array,
        capacity: int,
        period=None,
        deterministic: bool = False,
    ) -> None:
        """Quasi-static only: the particle-fibre contact stiffness on every node for the next
        solve (the contacts of ``slot_segment``, n_particles * capacity segment ids, as the
        coupling kernel wrote them; ``period`` [m] for periodic images). No-op otherwise.
        ``deterministic``: the kernel variant with ordered atomics (CUDA,
        Simulation(deterministic=True))."""
        if self._qs is None:
            return
        self.node_contact_stiffness.zero_()
        n = particle_radius.shape[0]
        if n == 0:
            return
        images = 0 if period is None else 1
        kernel = kf.particle_contact_stiffness
        if deterministic:
            kernel = kf.particle_contact_stiffness_ordered(int(capacity), images)
        wp.launch(
            kernel,
            dim=n,
            device=self.device,
            inputs=[
                particle_radius,
                particle_material,
                self.node_radius,
                self.segment_node_a,
                self.segment_node_b,
                int(fibre_material),
                pairs,
                particle_position,
                self.node_position,
                slot_segment,
                int(capacity),
                images,
                period if period is not None else wp.vec3(0.0),
                self.node_contact_stiffness,
            ],
        )

    def static_residual(self) -> np.ndarray:
        """(n_fibres,) max-norm of the strain residual (eps/L0, theta [rad]) after the last
        quasi-static solve (quasi_static treatment only)."""
        if self._qs is None:
            raise SceneError("settings", "fibre_treatment", self.treatment, "'quasi_static'")
        return self.qs_residual_norm.numpy()

    # ----------------------------------------------------------------------------------
    def root_torque(self) -> float:
        """Drive torque about the carrier axis [N m] averaged over the inner steps of the last
        :meth:`substep` (float64, summed over fibres in index order: bitwise repeatable)."""
        if self._substeps_done == 0:
            return 0.0
        per_fibre = self.fibre_root_torque.numpy()
        total = 0.0
        for value in per_fibre:  # fixed order
            total += float(value)
        return total / self._substeps_done

    def accumulate_root_torque(self, torque_sum: wp.array) -> None:
        """torque_sum[0] += :meth:`root_torque` [N m], on the device (no copy to the host)."""
        if self._substeps_done == 0:
            return
        self.launcher.run(
            kf.fibre_torque_accumulate,
            1,
            [self.fibre_root_torque, self.fibre_count, int(self._substeps_done), torque_sum],
        )

    def root_torque_per_fibre(self) -> np.ndarray:
        """(n_fibres,) drive torque of each fibre averaged over the last substep() [N m]."""
        return self.fibre_root_torque.numpy() / max(self._substeps_done, 1)

    def nodes(self) -> np.ndarray:
        """(n_fibres, n_nodes, 3) copy of the node positions [m]."""
        return self.node_position.numpy().reshape(self.fibre_count, self.nodes_per_fibre, 3)

    def elastic_energy(self) -> float:
        """Bond strain energy [J] (float64, fixed-order sum)."""
        wp.launch(
            kf.fibre_bond_energy,
            dim=self.fibre_count * self.segments,
            device=self.device,
            inputs=[self._model, self._state, self._bond_energy],
        )
        return float(np.sum(self._bond_energy.numpy()))

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy of the nodes [J] (host, float64)."""
        m = self.node_mass.numpy().astype(np.float64)
        inertia = self.node_inertia.numpy().astype(np.float64)
        v = self.node_velocity.numpy().astype(np.float64)
        w = self.node_angular_velocity.numpy().astype(np.float64)
        return float(0.5 * np.sum(m * np.sum(v * v, 1)) + 0.5 * np.sum(inertia * np.sum(w * w, 1)))

    def state_arrays(self) -> dict[str, wp.array]:
        """The arrays a checkpoint must save and restore to resume bitwise."""
        return {
            "node_position": self.node_position,
            "node_position_residual": self.node_position_residual,
            "node_velocity": self.node_velocity,
            "node_orientation": self.node_orientation,
            "node_rotation_residual": self.node_rotation_residual,
            "node_angular_velocity": self.node_angular_velocity,
            "node_wall_spring": self.node_wall_spring,
            **(
                {
                    "qs_bond_eps": self.qs_bond_eps,
                    "qs_bond_theta": self.qs_bond_theta,
                    "qs_node_contact": self.qs_node_contact,
                    "qs_written_position": self.qs_written_position,
                    "qs_written_orientation": self.qs_written_orientation,
                    "qs_jacobian": self.qs_jacobian,
                    "qs_pivot": self.qs_pivot,
                    "qs_age": self.qs_age,
                    "qs_hold": self.qs_hold,
                }
                if self._qs is not None
                else {}
            ),
        }
