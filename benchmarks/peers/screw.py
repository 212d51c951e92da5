"""The rigid-screw peer deck: a periodic two-pitch section of a helicoid conveyor, defined once for
warpscrew and LIGGGHTS 3.8 (the mesh writer, both codes' inputs and runners, the analysis).

    python -m benchmarks.peers.screw liggghts --seed 0 --mesh medium   # one LIGGGHTS run
    python -m benchmarks.peers.screw warpscrew --seed 0                # one warpscrew run
    python -m benchmarks.peers.screw table                             # per-revolution table
    python -m benchmarks.peers.screw mesh --mesh medium --out flight.stl   # the STL only

Scene (SI units). A horizontal screw (axis +x, gravity -z): tube D = 70 mm (static), shaft
d = 20 mm, right-handed single-start helicoid flight of pitch P = 80 mm, thickness t = 2 mm
with a rounded tip reaching D/2 - 1 mm, two pitches (L = 160 mm) periodic along the axis.
10 000 monodisperse spheres R = 1.5 mm, rho = 2500 kg/m^3 (a bulk fill of about 42 % of the
annulus once settled); one elastic material for spheres and walls, E = 30 MPa, nu = 0.3;
every contact: restitution e = 0.5, sliding friction mu = 0.5, rolling friction mu_r = 0.01
(warpscrew's EDEM type A constant torque, LIGGGHTS' ``cdt``: see the mapping below),
Hertz-Mindlin with tangential history. dt = 1.4e-5 s (0.187 Rayleigh times) in both codes.
Protocol: ``SETTLE_STEPS`` = 7000 steps (0.098 s) with the screw at rest, then 400 rpm at once
(no ramp) for ``REVOLUTIONS`` = 3 turns (32 143 steps, 0.45 s); revolution 1 is the start-up,
revolutions 2 and 3 are measured. Frames every 250 steps (3.5 ms): the drive torque is the
mean over the frame's steps, the mass flow the frame's instantaneous sum(m v_x) / L (in a
periodic section the mean flux through every cross-section).

Initial state: warpscrew's own screw fill (jittered lattice of spacing 2.1 R filled from the
bottom, clear of the flight; ``seed`` draws the jitter), written into both codes.

Matching the two codes (each difference that remains is in docs/peers.md):

* damping: warpscrew calibrates its damping ratio zeta so that the Hertz dashpot reproduces
  e exactly; LIGGGHTS derives beta = ln e / sqrt(ln^2 e + pi^2) from the e it is given, with the
  same dashpot form (-2 sqrt(5/6) beta sqrt(S m*)). LIGGGHTS is given
  e' = exp(-pi zeta / sqrt(1 - zeta^2)), so -beta(e') = zeta: the same dashpot coefficient.
* end-of-contact attraction: warpscrew clamps the normal force at zero; LIGGGHTS is run with
  ``limitForce on`` (the same clamp; its default lets the dashpot pull at the end of a contact).
* rolling: warpscrew's torque is mu_r F_n (R_i - overlap share) against the sphere's own spin;
  LIGGGHTS' cdt is mu_r F_n R* along the relative spin, R* = R/2 for two equal spheres and the
  sphere's contact radius for walls, so LIGGGHTS gets mu_r(pp) = 2 mu_r, mu_r(pw) = mu_r.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS_DIR, liggghts_version, write_result

BENCH = "peer_screw"
DECK = Path(__file__).resolve().parent / "screw_liggghts.in"
DECK_VERSION = 1

# ---- the deck ----------------------------------------------------------------------------
TUBE_DIAMETER = 0.070  # m
SHAFT_DIAMETER = 0.020  # m
PITCH = 0.080  # m
PITCHES = 2
BLADE_THICKNESS = 0.002  # m
RIGID_CLEARANCE = 0.001  # m
RPM = 400.0
N_SPHERES = 10000
RADIUS = 1.5e-3  # m
DENSITY = 2500.0  # kg/m^3
YOUNGS = 3.0e7  # Pa
POISSON = 0.3
RESTITUTION = 0.5
FRICTION = 0.5
ROLLING_FRICTION = 0.01
GRAVITY = 9.81  # m/s^2, along -z
DT = 1.4e-5  # s
SKIN = 0.3  # neighbour skin, fraction of R (LIGGGHTS: neighbor 0.3 R bin)
SETTLE_STEPS = 7000
REVOLUTIONS = 3
FRAME_STEPS = 250

LENGTH = PITCH * PITCHES
REV_PERIOD = 60.0 / RPM  # s
START_TIME = SETTLE_STEPS * DT

# the flight mesh resolutions for LIGGGHTS: (angular step [deg], radial divisions, tip
# segments); the shaft cylinder gets the same angular step
MESHES = {
    "coarse": (10.0, 6, 4),
    "medium": (5.0, 12, 6),
    "fine": (2.5, 24, 8),
}


def rotation_steps(revolutions: int = REVOLUTIONS) -> int:
    return int(round(revolutions * REV_PERIOD / DT))


# ---- warpscrew scene ---------------------------------------------------------------------
def screw_design(rpm: float = RPM, start_time: float = START_TIME):
    import warpscrew as ws

    return ws.ScrewDesign(
        tube_diameter=TUBE_DIAMETER,
        shaft_diameter=SHAFT_DIAMETER,
        length=LENGTH,
        pitch=PITCH,
        starts=1,
        handedness="right",
        blade="rigid",
        blade_thickness=BLADE_THICKNESS,
        rigid_clearance=RIGID_CLEARANCE,
        tube_material="wall",
        shaft_material="wall",
        fibre_material="wall",
        rpm=rpm,
        ramp_time=0.0,
        start_time=start_time,
        inclination_deg=0.0,
        origin=(0.0, 0.0, 0.0),
        feed="periodic",
    )


def base_scene(
    seed: int = 0, n: int = N_SPHERES, revolutions: int = REVOLUTIONS, overrides=None
):  # -> ws.Scene
    """The warpscrew scene with its fill (``fills[0]``, seeded) and the deck's dt and cadence;
    ``overrides``: dotted keys as ``Scene.with_overrides`` takes them (``settings.KEY``)."""
    import warpscrew as ws

    steps = SETTLE_STEPS + rotation_steps(revolutions)
    mats = (
        ws.Material("bead", YOUNGS, POISSON, DENSITY),
        ws.Material("wall", YOUNGS, POISSON, DENSITY),
    )
    its = tuple(
        ws.Interaction(a, b, RESTITUTION, FRICTION, ROLLING_FRICTION)
        for a, b in (("bead", "bead"), ("bead", "wall"))
    )
    return ws.Scene(
        name="peer_screw",
        gravity=(0.0, 0.0, -GRAVITY),
        materials=mats,
        interactions=its,
        fills=(
            ws.ParticleFill(count=n, radius=RADIUS, material="bead", region="screw", seed=seed),
        ),
        screw=screw_design(),
        time_step=ws.TimeStep(dt=DT, force=True),
        settings=ws.Settings(neighbour_skin=SKIN),
        output=ws.Output(every_steps=FRAME_STEPS),
        duration=steps * DT,
    ).with_overrides(dict(overrides or {}))


def initial_positions(seed: int = 0, n: int = N_SPHERES) -> np.ndarray:
    """(n, 3) sphere centres [m]: warpscrew's screw fill of the deck (host only, no device)."""
    from warpscrew.fill import expand_fill, max_radius
    from warpscrew.screw import ScrewGeometry

    scene = base_scene(seed, n)
    geo = ScrewGeometry(scene)
    fill = scene.fills[0]
    pos, _ = expand_fill(
        fill, 0, scene, accept=geo.fill_accept, region=geo.fill_region(max_radius(fill))
    )
    return pos


def liggghts_restitution(e: float = RESTITUTION) -> float:
    """e' whose LIGGGHTS beta(e') = ln e' / sqrt(ln^2 e' + pi^2) equals -zeta, warpscrew's
    calibrated damping ratio for e: ln e' = -pi zeta / sqrt(1 - zeta^2)."""
    from warpscrew.contact import calibrated_damping_ratio

    z = calibrated_damping_ratio(e)
    return math.exp(-math.pi * z / math.sqrt(1.0 - z * z))


# ---- the flight and shaft as triangle meshes ---------------------------------------------
@dataclass(frozen=True)
class Frame:
    origin: np.ndarray
    axis: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    lead: float  # b = h P / (2 pi) [m/rad]
    r_shaft: float
    r_outer: float  # mid-surface tip radius [m]
    half_thickness: float
    omega: float  # signed about +axis [rad/s]


def screw_frame() -> Frame:
    """The warpscrew screw frame of the deck (warpscrew/screw.py, warpscrew/rigid_blade.py)."""
    from warpscrew.rigid_blade import RigidBlade
    from warpscrew.screw import ScrewGeometry

    geo = ScrewGeometry(base_scene(0, 1))
    blade = RigidBlade.from_screw(geo)
    return Frame(
        np.asarray(blade.origin),
        np.asarray(blade.axis),
        np.asarray(blade.e1),
        np.asarray(blade.e2),
        blade.lead,
        blade.r_inner,
        blade.r_outer,
        blade.half_thickness,
        blade.omega,
    )


def _grid_triangles(pts: np.ndarray) -> np.ndarray:
    """Triangles (2 (n-1)(m-1), 3, 3) of a structured grid of points (n, m, 3)."""
    a, b = pts[:-1, :-1], pts[1:, :-1]
    c, d = pts[1:, 1:], pts[:-1, 1:]
    t1 = np.stack([a, b, c], axis=-2).reshape(-1, 3, 3)
    t2 = np.stack([a, c, d], axis=-2).reshape(-1, 3, 3)
    return np.concatenate([t1, t2])


def flight_mesh(dtheta_deg: float, n_radial: int, n_tip: int, f: Frame | None = None) -> np.ndarray:
    """Triangles (M, 3, 3) [m] of the flight at screw angle 0: its two faces S +- (t/2) n for
    r from 0.9 r_shaft (inside the shaft) to r_outer, and the rounded tip
    S(r_outer) + (t/2)(cos psi n + sin psi e_r), psi in [0, pi], for theta over the section's
    PITCHES turns (plus ``extend_deg`` at each end, for periodic images)."""
    f = f or screw_frame()
    turns = 2.0 * math.pi * PITCHES
    n_theta = int(round(turns / math.radians(dtheta_deg)))
    theta = np.linspace(0.0, turns, n_theta + 1)
    r = np.linspace(0.9 * f.r_shaft, f.r_outer, n_radial + 1)
    b, h = f.lead, f.half_thickness

    def frame_at(th):
        e_r = np.cos(th)[..., None] * f.e1 + np.sin(th)[..., None] * f.e2
        e_t = -np.sin(th)[..., None] * f.e1 + np.cos(th)[..., None] * f.e2
        return e_r, e_t

    th, rr = np.meshgrid(theta, r, indexing="ij")
    e_r, e_t = frame_at(th)
    mid = f.origin + rr[..., None] * e_r + (b * th)[..., None] * f.axis
    n = (rr[..., None] * f.axis - b * e_t) / np.sqrt(b * b + rr * rr)[..., None]
    tris = [_grid_triangles(mid + h * n), _grid_triangles(mid - h * n)]
    psi = np.linspace(0.0, math.pi, n_tip + 1)
    th2, ps = np.meshgrid(theta, psi, indexing="ij")
    e_r2, e_t2 = frame_at(th2)
    ro = f.r_outer
    edge = f.origin + ro * e_r2 + (b * th2)[..., None] * f.axis
    n2 = (ro * f.axis - b * e_t2) / math.sqrt(b * b + ro * ro)
    tip = edge + h * (np.cos(ps)[..., None] * n2 + np.sin(ps)[..., None] * e_r2)
    tris.append(_grid_triangles(tip))
    return wrap_periodic(np.concatenate(tris), f)


def wrap_periodic(tris: np.ndarray, f: Frame) -> np.ndarray:
    """Each triangle moved by a whole number of section lengths along the axis so that its
    centroid lies in [0, L): LIGGGHTS owns a mesh element by its centre, drops those outside
    the box and images the rest across the periodic boundary itself
    (multi_node_mesh_parallel_I.h: deleteUnowned, borders). The flight repeats every pitch,
    so a moved triangle is still part of the flight surface."""
    s = (tris.mean(axis=1) - f.origin) @ f.axis
    shift = -LENGTH * np.floor(s / LENGTH)
    return tris + shift[:, None, None] * f.axis


def shaft_mesh(dtheta_deg: float, n_axial: int = 16, f: Frame | None = None) -> np.ndarray:
    """Triangles of the shaft cylinder r = r_shaft, s in [0, L], with vertices on the cylinder
    (the facets lie inside it by r (1 - cos(dtheta/2)))."""
    f = f or screw_frame()
    n_theta = int(round(360.0 / dtheta_deg))
    theta = np.linspace(0.0, 2.0 * math.pi, n_theta + 1)
    s = np.linspace(0.0, LENGTH, n_axial + 1)
    th, ss = np.meshgrid(theta, s, indexing="ij")
    e_r = np.cos(th)[..., None] * f.e1 + np.sin(th)[..., None] * f.e2
    pts = f.origin + f.r_shaft * e_r + ss[..., None] * f.axis
    return _grid_triangles(pts)


def write_stl(path: Path, tris: np.ndarray, name: str) -> None:
    """ASCII STL of triangles (M, 3, 3) [m] (LIGGGHTS reads it in the input's length units)."""
    nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    lines = [f"solid {name}"]
    for t, nv in zip(tris, nrm):
        lines.append(f" facet normal {nv[0]:.9e} {nv[1]:.9e} {nv[2]:.9e}")
        lines.append("  outer loop")
        for v in t:
            lines.append(f"   vertex {v[0]:.12e} {v[1]:.12e} {v[2]:.12e}")
        lines.append("  endloop")
        lines.append(" endfacet")
    lines.append(f"endsolid {name}")
    Path(path).write_text("\n".join(lines) + "\n")


def helicoid_surface_distance(pts: np.ndarray, f: Frame | None = None) -> np.ndarray:
    """Signed distance [m] of points (N, 3) from the analytic flight surface at angle 0
    (float64 twin of kernels/helicoid.py ``helicoid_closest``, periodic sheets, many Newton
    rounds): distance to the mid-surface patch minus t/2."""
    f = f or screw_frame()
    rel = pts - f.origin
    s = rel @ f.axis
    px, py = rel @ f.e1, rel @ f.e2
    rho = np.hypot(px, py)
    theta = np.arctan2(py, px)
    b = f.lead
    period = PITCH
    w0 = s - b * theta
    w0 = w0 - period * np.floor(w0 / period + 0.5)
    u = np.zeros_like(rho)
    r = np.clip(rho, f.r_shaft * 0.9, f.r_outer)
    for _ in range(30):
        g = r * rho * np.sin(u) - b * (w0 - b * u)
        u = np.clip(u - g / (r * rho * np.cos(u) + b * b), -1.0, 1.0)
        r = np.clip(rho * np.cos(u), f.r_shaft * 0.9, f.r_outer)
    d2 = (rho - r * np.cos(u)) ** 2 + (r * np.sin(u)) ** 2 + (w0 - b * u) ** 2
    return np.sqrt(d2) - f.half_thickness


def mesh_error(tris: np.ndarray, f: Frame | None = None) -> dict:
    """Largest |distance| of the flight triangles' centroids and edge midpoints from the
    analytic flight surface (the vertices lie on it), away from the inner edge inside the
    shaft: the faceting error of the mesh [m]."""
    f = f or screw_frame()
    pts = np.concatenate(
        [
            tris.mean(axis=1),
            0.5 * (tris[:, 0] + tris[:, 1]),
            0.5 * (tris[:, 1] + tris[:, 2]),
            0.5 * (tris[:, 0] + tris[:, 2]),
        ]
    )
    rel = pts - f.origin
    rho = np.linalg.norm(rel - np.outer(rel @ f.axis, f.axis), axis=1)
    keep = rho > f.r_shaft + RADIUS * 0.5  # where spheres can touch it
    d = np.abs(helicoid_surface_distance(pts[keep], f))
    # the vertices are placed on the analytic surface: a check of the writer (~1e-12 m)
    v = tris.reshape(-1, 3)
    rv = v - f.origin
    v = v[np.linalg.norm(rv - np.outer(rv @ f.axis, f.axis), axis=1) > f.r_shaft]
    dv = np.abs(helicoid_surface_distance(v, f))
    return {
        "triangles": int(len(tris)),
        "max_facet_error_m": float(d.max()),
        "max_vertex_error_m": float(dv.max()),
    }


# ---- LIGGGHTS --------------------------------------------------------------------------------
def liggghts_binary() -> str:
    for name in ("liggghts", "lmp_auto", "lmp"):
        if shutil.which(name):
            return name
    raise SystemExit("LIGGGHTS not found: apt-get install -y liggghts (binary /usr/bin/liggghts)")


def write_liggghts_inputs(
    workdir: Path,
    positions: np.ndarray,
    mesh: str,
    revolutions: int,
    limit_force: bool = True,
    map_damping: bool = True,
) -> dict:
    """The include file (``screw_vars.in``), ``screw.data`` and the two STL meshes.
    ``limit_force=False``: LIGGGHTS' default normal force (the dashpot may pull at the end of a
    contact); ``map_damping=False``: LIGGGHTS is given e itself (its own beta(e), a weaker
    dashpot than warpscrew's calibrated one), both to measure what each convention is worth."""
    workdir.mkdir(parents=True, exist_ok=True)
    f = screw_frame()
    dth, nr, ntip = MESHES[mesh]
    flight = flight_mesh(dth, nr, ntip, f=f)
    shaft = shaft_mesh(dth, f=f)
    write_stl(workdir / "flight.stl", flight, "flight")
    write_stl(workdir / "shaft.stl", shaft, "shaft")
    half = 0.5 * TUBE_DIAMETER + 2.0 * RADIUS
    e_lig = liggghts_restitution() if map_damping else RESTITUTION
    # rotation about +axis at the signed omega: LIGGGHTS' rotate takes a period > 0, so the
    # axis carries the sign
    ax = f.axis * (1.0 if f.omega >= 0 else -1.0)
    (workdir / "screw_vars.in").write_text(
        "# written by benchmarks/peers/screw.py\n"
        f"variable dt equal {DT:.9e}\n"
        f"variable L equal {LENGTH:.9e}\n"
        f"variable skin equal {SKIN * RADIUS:.9e}\n"
        f"variable E equal {YOUNGS:.9e}\n"
        f"variable nu equal {POISSON:.9g}\n"
        f"variable e equal {e_lig:.12g}\n"
        f"variable mu equal {FRICTION:.9g}\n"
        f"variable mur_pp equal {2.0 * ROLLING_FRICTION:.9g}\n"
        f"variable mur_pw equal {ROLLING_FRICTION:.9g}\n"
        f"variable g equal {GRAVITY:.9g}\n"
        f"variable tube_radius equal {0.5 * TUBE_DIAMETER:.9e}\n"
        f"variable period equal {REV_PERIOD:.12e}\n"
        f"variable ax equal {ax[0]:.12g}\n"
        f"variable ay equal {ax[1]:.12g}\n"
        f"variable az equal {ax[2]:.12g}\n"
        f"variable frame equal {FRAME_STEPS}\n"
        f"variable settle equal {SETTLE_STEPS}\n"
        f"variable rotate equal {rotation_steps(revolutions)}\n"
        f"variable limit_force string {'on' if limit_force else 'off'}\n"
    )
    n = len(positions)
    rows = np.column_stack(
        [np.arange(1, n + 1), np.ones(n), np.full(n, 2 * RADIUS), np.full(n, DENSITY), positions]
    )
    header = (
        f"LIGGGHTS data file: peer screw deck\n\n{n} atoms\n2 atom types\n\n"
        f"0 {LENGTH:.12e} xlo xhi\n{-half:.9e} {half:.9e} ylo yhi\n"
        f"{-half:.9e} {half:.9e} zlo zhi\n\nAtoms\n"
    )
    np.savetxt(
        workdir / "screw.data",
        rows,
        fmt="%d %d %.6e %.6e %.12e %.12e %.12e",
        header=header,
        comments="",
    )
    return {
        "mesh": mesh,
        "mesh_dtheta_deg": dth,
        "mesh_radial": nr,
        "mesh_tip": ntip,
        "shaft_triangles": int(len(shaft)),
        "shaft_facet_inset_m": f.r_shaft * (1.0 - math.cos(math.radians(dth) / 2.0)),
        **mesh_error(flight, f),
        "restitution_liggghts": e_lig,
    }


def read_series(path: Path) -> np.ndarray:
    """Rows (step, value...) of a ``fix ave/time ... file`` output."""
    rows = [
        [float(x) for x in line.split()]
        for line in path.read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    return np.asarray(rows)


LOOP_RE = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def run_liggghts(seed: int, mesh: str, revolutions: int, workroot: Path, **opts) -> dict:
    pos = initial_positions(seed)
    workdir = workroot / f"screw_liggghts_s{seed}_{mesh}"
    if workdir.exists():
        shutil.rmtree(workdir)
    info = write_liggghts_inputs(workdir, pos, mesh, revolutions, **opts)
    exe = liggghts_binary()
    cmd = [exe, "-in", str(DECK), "-var", "vars", "screw_vars.in", "-var", "data", "screw.data"]
    cmd += ["-log", "log.liggghts", "-echo", "none", "-nocite"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    (workdir / "screen.txt").write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        raise SystemExit(
            f"LIGGGHTS failed (rc {proc.returncode}) in {workdir}:\n"
            f"{(proc.stdout + proc.stderr)[-3000:]}"
        )
    log = (workdir / "log.liggghts").read_text()
    loops = [(float(m[0]), int(m[2])) for m in LOOP_RE.findall(log)]
    builds = [int(m) for m in re.findall(r"Neighbor list builds = (\d+)", log)]
    tq = read_series(workdir / "torque.txt")
    fl = read_series(workdir / "flow.txt")
    series = {
        "step": tq[:, 0].astype(int).tolist(),
        "drive_torque": tq[:, 1].tolist(),
        "mass_flow": np.interp(tq[:, 0], fl[:, 0], fl[:, 1]).tolist(),
    }
    return {
        "code": "liggghts",
        "code_version": liggghts_version(exe),
        "deck_version": DECK_VERSION,
        "device": "cpu",
        "processes": 1,
        "seed": seed,
        **info,
        "limit_force": opts.get("limit_force", True),
        "map_damping": opts.get("map_damping", True),
        "n_spheres": len(pos),
        "dt_s": DT,
        "steps": SETTLE_STEPS + rotation_steps(revolutions),
        "settle_steps": SETTLE_STEPS,
        "loop_times_s": [lt for lt, _ in loops],
        "neighbour_builds": builds,
        "sphere_steps_per_s": len(pos) * sum(s for _, s in loops) / sum(lt for lt, _ in loops),
        "wall_time_s": wall,
        "cpu_time_s": (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime),
        "series": series,
        "command_liggghts": " ".join(cmd),
        "workdir": str(workdir),
    }


# ---- warpscrew ---------------------------------------------------------------------------
def run_warpscrew(
    seed: int, revolutions: int, device: str, threads: int, overrides: dict | None = None
) -> dict:
    import warpscrew as ws

    overrides = dict(overrides or {})
    scene = base_scene(seed, revolutions=revolutions, overrides=overrides)
    t0 = time.perf_counter()
    sim = ws.Simulation(scene, device=device, threads=threads)
    build = time.perf_counter() - t0
    # the same initial state as the LIGGGHTS run of this seed (its data file)
    same_start = float(np.abs(sim.positions() - initial_positions(seed)).max())
    steps = SETTLE_STEPS + rotation_steps(revolutions)
    t1 = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - t1
    res = sim.results
    t = np.asarray(res["time"])
    series = {
        "step": np.round(t / DT).astype(int).tolist(),
        "drive_torque": np.asarray(res["drive_torque"]).tolist(),
        "mass_flow": np.asarray(res["mass_flow"]).tolist(),
    }
    return {
        "code": "warpscrew",
        "deck_version": DECK_VERSION,
        "device": sim.device,
        "threads": threads,
        "seed": seed,
        "overrides": {k: str(v) for k, v in overrides.items()},
        "initial_position_difference_m": same_start,
        "n_spheres": sim.model.particle_count,
        "dt_s": sim.dt,
        "steps": steps,
        "settle_steps": SETTLE_STEPS,
        "build_time_s": build,
        "wall_time_s": wall,
        "sphere_steps_per_s": sim.model.particle_count * steps / wall,
        "rebuilds": sim.rebuild_count,
        "series": series,
    }


# ---- analysis ----------------------------------------------------------------------------
def per_revolution(series: dict, revolutions: int = REVOLUTIONS) -> dict:
    """Means of drive torque [N m] and mass flow [kg/s] per revolution after the start: frame
    k (its torque a mean over steps (s_k - FRAME_STEPS, s_k]) belongs to the revolution that
    holds its midpoint."""
    step = np.asarray(series["step"], dtype=float)
    mid_t = (step - 0.5 * FRAME_STEPS) * DT - START_TIME
    out = {"torque": [], "flow": []}
    for k in range(revolutions):
        sel = (mid_t > k * REV_PERIOD) & (mid_t <= (k + 1) * REV_PERIOD) & (step > 0)
        out["torque"].append(float(np.mean(np.asarray(series["drive_torque"])[sel])))
        out["flow"].append(float(np.mean(np.asarray(series["mass_flow"])[sel])))
    return out


def load_records(results_dir: Path = RESULTS_DIR) -> list[dict]:
    recs = []
    for p in sorted(results_dir.glob(f"{BENCH}_*.json")):
        r = json.loads(p.read_text())
        if r.get("deck_version") == DECK_VERSION:
            r["results_file"] = str(p)
            recs.append(r)
    return recs


def label(rec: dict) -> str:
    if rec["code"] == "liggghts":
        tag = f"liggghts mesh={rec['mesh']}"
        if not rec.get("limit_force", True):
            tag += " limitForce=off"
        if not rec.get("map_damping", True):
            tag += " e=as-given"
        return tag
    s = rec.get("overrides") or {}
    return "warpscrew" + "".join(f" {k}={v}" for k, v in sorted(s.items()))


def summarise(records: list[dict], measured: tuple[int, ...] = (1, 2)) -> dict:
    """Per label: per-seed per-revolution values and their means over the measured
    revolutions (0-based indices; revolution 1, the start-up, is index 0)."""
    groups: dict[str, dict] = {}
    for r in records:
        pr = per_revolution(r["series"])
        g = groups.setdefault(label(r), {"seeds": [], "torque": [], "flow": [], "ms": []})
        g["seeds"].append(r["seed"])
        g["torque"].append(pr["torque"] + [float(np.mean([pr["torque"][k] for k in measured]))])
        g["flow"].append(pr["flow"] + [float(np.mean([pr["flow"][k] for k in measured]))])
        g["ms"].append(1e3 * r["n_spheres"] / r["sphere_steps_per_s"])
    for g in groups.values():
        for q in ("torque", "flow"):
            g[q] = np.asarray(g[q])  # (seeds, revolutions + 1): the last column is the mean
    return groups


def spread(values: np.ndarray) -> np.ndarray:
    """Seed-to-seed spread: the sample standard deviation over seeds / the mean (per column);
    0 for one seed."""
    if len(values) < 2:
        return np.zeros(values.shape[1])
    return values.std(axis=0, ddof=1) / np.abs(values.mean(axis=0))


def table(records: list[dict], measured: tuple[int, ...] = (1, 2)) -> str:
    """Markdown tables: every run per revolution, each code's seed spread, and the verdict of
    warpscrew against the LIGGGHTS runs with the medium mesh: |W - L| / L within
    max(5 %, 2 x the larger seed spread of the two codes), per revolution and for the mean."""
    groups = summarise(records, measured)
    nrev = REVOLUTIONS
    head = " | ".join(f"rev {k + 1}" for k in range(nrev))
    lines = [
        f"| code | seed | torque [N m]: {head} | mean | flow [kg/s]: {head} | mean | ms/step |",
        "|---|---|" + "---|" * (2 * nrev + 3),
    ]
    for name, g in groups.items():
        for i, seed in enumerate(g["seeds"]):
            lines.append(
                f"| {name} | {seed} | "
                + " | ".join(f"{v:.4f}" for v in g["torque"][i])
                + " | "
                + " | ".join(f"{v:.4f}" for v in g["flow"][i])
                + f" | {g['ms'][i]:.2f} |"
            )
    cols = [f"rev {k + 1}" for k in measured] + ["mean"]
    sel = list(measured) + [nrev]
    lines += [
        "",
        f"| code | seeds | quantity | {' | '.join(cols)} |",
        "|---|---|---|" + "---|" * len(cols),
    ]
    for name, g in groups.items():
        for q, unit in (("torque", "N m"), ("flow", "kg/s")):
            m = g[q].mean(axis=0)
            sp = spread(g[q])
            lines.append(
                f"| {name} | {len(g['seeds'])} | {q} [{unit}] (spread) | "
                + " | ".join(f"{m[k]:.4f} ({sp[k]:.1%})" for k in sel)
                + " |"
            )
    mesh_rows = [
        r
        for r in records
        if r["code"] == "liggghts" and r.get("limit_force", True) and r.get("map_damping", True)
    ]
    meshes = sorted({r["mesh"] for r in mesh_rows}, key=lambda m: -MESHES[m][0])
    if len(meshes) > 1:
        lines += [
            "",
            "| LIGGGHTS mesh | deg / radial / tip | flight triangles | facet error [um] "
            "| seeds | mean torque [N m] | mean flow [kg/s] |",
            "|---|---|---|---|---|---|---|",
        ]
        levels = []
        for mesh in meshes:
            rows = [r for r in mesh_rows if r["mesh"] == mesh]
            prs = [per_revolution(r["series"]) for r in rows]
            mt = np.mean([np.mean([pr["torque"][k] for k in measured]) for pr in prs])
            mq = np.mean([np.mean([pr["flow"][k] for k in measured]) for pr in prs])
            levels.append((mt, mq))
            r = rows[0]
            lines.append(
                f"| {mesh} | {r['mesh_dtheta_deg']:g} / {r['mesh_radial']} / "
                f"{r['mesh_tip']} | {r['triangles']} | {1e6 * r['max_facet_error_m']:.0f} | "
                f"{', '.join(str(x['seed']) for x in rows)} | {mt:.4f} | {mq:.4f} |"
            )
        if len(levels) == 3:
            # Richardson on three levels, each halving the element size: the observed order
            # p = log2((T1 - T2) / (T2 - T3)) and the limit T3 - (T2 - T3) / (2^p - 1)
            ext = []
            for j in (0, 1):
                t1, t2, t3 = (lv[j] for lv in levels)
                ratio = (t1 - t2) / (t2 - t3) if t2 != t3 else float("nan")
                if ratio > 1.0:
                    order = math.log2(ratio)
                    ext.append(f"p = {order:.2f}, limit {t3 - (t2 - t3) / (2**order - 1):.4f}")
                else:
                    ext.append(f"not monotone in the asymptotic range (ratio {ratio:.2f})")
            lines.append(f"| Richardson | | | | | {ext[0]} | {ext[1]} |")
    for ref in ("liggghts mesh=medium", "liggghts mesh=fine"):
        lines += verdict(groups, ref, "warpscrew", measured)
    return "\n".join(lines)


def verdict(groups: dict, ref: str, cand: str, measured: tuple[int, ...]) -> list[str]:
    """|W - L| / L per measured revolution and for the mean, within max(5 %, 2 x the larger
    seed spread); a code with one seed contributes no spread."""
    lines: list[str] = []
    nrev = REVOLUTIONS
    cols = [f"rev {k + 1}" for k in measured] + ["mean"]
    sel = list(measured) + [nrev]
    if ref in groups and cand in groups:
        lines += ["", f"| quantity | {' | '.join(cols)} |", "|---|" + "---|" * len(cols)]
        ok = True
        for q in ("torque", "flow"):
            L, W = groups[ref][q], groups[cand][q]
            diff = (W.mean(axis=0) - L.mean(axis=0)) / np.abs(L.mean(axis=0))
            tol = np.maximum(0.05, 2.0 * np.maximum(spread(L), spread(W)))
            cells = []
            for k in sel:
                good = abs(diff[k]) <= tol[k]
                ok &= bool(good)
                cells.append(f"{diff[k]:+.1%} (tol {tol[k]:.1%}) {'ok' if good else 'FAIL'}")
            lines.append(f"| {q}: W vs L | " + " | ".join(cells) + " |")
        lines.append("")
        nl, nw = len(groups[ref]["seeds"]), len(groups[cand]["seeds"])
        lines.append(
            f"verdict: {'PASS' if ok else 'FAIL'} ({cand}, {nw} seeds, against {ref}, {nl} seeds)"
        )
    return lines


# ---- CLI ---------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    pl = sub.add_parser("liggghts", help="run LIGGGHTS (one process)")
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--mesh", choices=sorted(MESHES), default="medium")
    pl.add_argument("--no-limit-force", action="store_true", help="LIGGGHTS' default attraction")
    pl.add_argument(
        "--restitution-as-given", action="store_true", help="LIGGGHTS' own beta(e), unmapped"
    )
    pw = sub.add_parser("warpscrew", help="run warpscrew")
    pw.add_argument("--seed", type=int, default=0)
    pw.add_argument("--device", default="cpu")
    pw.add_argument("--threads", type=int, default=1)
    pw.add_argument("--set", action="append", default=[], help="KEY=VALUE scene override")
    for p in (pl, pw):
        p.add_argument("--revolutions", type=int, default=REVOLUTIONS)
        p.add_argument("--no-write", action="store_true")
    pm = sub.add_parser("mesh", help="write the flight STL and print its faceting error")
    pm.add_argument("--mesh", choices=sorted(MESHES), default="medium")
    pm.add_argument("--out", type=Path, default=Path("flight.stl"))
    sub.add_parser("table", help="the per-revolution table of the stored records")
    args = ap.parse_args(argv)
    if args.what == "mesh":
        dth, nr, ntip = MESHES[args.mesh]
        tris = flight_mesh(dth, nr, ntip)
        write_stl(args.out, tris, "flight")
        print(json.dumps(mesh_error(tris)))
        return 0
    if args.what == "table":
        print(table(load_records()))
        return 0
    if args.what == "liggghts":
        rec = run_liggghts(
            args.seed,
            args.mesh,
            args.revolutions,
            RESULTS_DIR / "work",
            limit_force=not args.no_limit_force,
            map_damping=not args.restitution_as_given,
        )
    else:
        overrides = dict(kv.split("=", 1) for kv in args.set)
        rec = run_warpscrew(args.seed, args.revolutions, args.device, args.threads, overrides)
    pr = per_revolution(rec["series"], args.revolutions)
    print(
        f"{label(rec)} seed {rec['seed']}: torque per rev "
        + ", ".join(f"{v:.4f}" for v in pr["torque"])
        + " N m; flow per rev "
        + ", ".join(f"{v:.4f}" for v in pr["flow"])
        + f" kg/s; {1e3 * rec['n_spheres'] / rec['sphere_steps_per_s']:.2f} ms/step"
    )
    if not args.no_write:
        print("wrote", write_result(BENCH, rec))
    return 0


if __name__ == "__main__":
    sys.exit(main())
