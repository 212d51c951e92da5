"""Generate the paper-reproduction notebooks (``python notebooks/make_notebooks.py``).

The notebooks are written from the cell sources below with nbformat, without outputs or
execution counts and with fixed cell ids, so that a diff of this file is the review of the
notebooks and regenerating them is deterministic. ``tests/unit/test_notebooks.py`` checks that
the committed ``.ipynb`` files equal what this script writes, that they carry no outputs, and
executes each one at the reduced size.

Every notebook reads two environment variables in its first code cell:

* ``WARPSCREW_NOTEBOOK_SIZE``: ``reduced`` (default; a few hundred particles, short runs,
  about a minute on one CPU core) or ``paper`` (the paper's sizes and durations; meant for a
  GPU, and the device then defaults to ``cuda:0``);
* ``WARPSCREW_NOTEBOOK_DEVICE``: overrides the device (``cpu``, ``cuda:0``);
* ``WARPSCREW_NOTEBOOK_FIGURES``: where the PNG figures and ``NN_findings.json`` go
  (default ``figures/`` beside the notebook; it is generated output, ignored by git).
"""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent

SETUP = '''\
import json
import math
import os

import matplotlib.pyplot as plt
import numpy as np

import warpscrew as ws
from warpscrew.analytic import PowerModel

# The one setting to change: "reduced" (CPU, about a minute) or "paper" (the paper's size, GPU).
SIZE = os.environ.get("WARPSCREW_NOTEBOOK_SIZE", "reduced")
assert SIZE in ("reduced", "paper"), SIZE
DEVICE = os.environ.get("WARPSCREW_NOTEBOOK_DEVICE", "cpu" if SIZE == "reduced" else "cuda:0")
FIG_DIR = os.environ.get("WARPSCREW_NOTEBOOK_FIGURES", "figures")
os.makedirs(FIG_DIR, exist_ok=True)
FINDINGS = {"size": SIZE, "device": DEVICE}


def save(fig, name):
    """Save a figure as PNG into FIG_DIR and return its path."""
    path = os.path.join(FIG_DIR, name)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


print(f"SIZE = {SIZE!r}, DEVICE = {DEVICE!r}, figures in {FIG_DIR!r}")
'''

# The conveyor of the paper's Section 4 (the packaged scene flexible_screw) and its reduced
# section: one periodic pitch, 4 fibre segments instead of 8, particles in proportion to the
# section length (300 in one 20-degree pitch), shorter runs.
SCREW_SETUP = '''\
BASE = ws.load_scene("flexible_screw")  # the paper's Section 4 set-up (Tables 1-2)
D = BASE.screw.tube_diameter  # 70 mm tube / spiral diameter


def pitch_of(alpha_deg):
    """P = pi D tan(alpha) [m] (Eq. 9 solved for the pitch)."""
    return math.pi * D * math.tan(math.radians(alpha_deg))


if SIZE == "reduced":
    DURATION, FRAME = 0.2, 0.005  # s simulated, s between frames
    PARTICLES_PER_METRE = 300 / pitch_of(20.0)  # 300 particles in one 20-degree pitch
else:
    DURATION, FRAME = 1.0, 0.01  # 6.7 revolutions at 400 rpm


def make_scene(alpha_deg=20.0, rpm=400.0, fast_fibres=False, **extra):
    """The Section 4 conveyor at spiral angle alpha and speed rpm (plus dotted overrides).

    fast_fibres (reduced size only): the fibres' axial stiffness scaled by 0.01, which needs
    fewer fibre sub-steps; docs/tradeoff.md measured it below the run-to-run noise for the mass
    flow and the axial speed (but 17 % off in the torque, so never for torque studies)."""
    over = {"screw.spiral_angle_deg": alpha_deg, "screw.rpm": rpm,
            "output.every_time": FRAME}
    if SIZE == "reduced":
        # one periodic pitch of the same cross-section, coarser fibres, fewer particles
        p = pitch_of(alpha_deg)
        over.update({"screw.length": p, "screw.fibre_segments": 4,
                     "fills.0.count": int(round(PARTICLES_PER_METRE * p))})
        if fast_fibres:
            over.update({"settings.fibre_treatment": "axial_scaled",
                         "settings.fibre_axial_stiffness_scale": 0.01})
    over.update(extra)
    return BASE.with_overrides(over)
'''

TRACK = '''\
def run_tracked(scene, duration=None):
    """Run frame by frame; return the particles' axial transport distance over time and the
    speeds pooled over the steady second half of the run.

    Periodic sections re-enter particles at the other end: the axial displacement per frame is
    unwrapped by the section length (a particle moves far less than half a section per frame).
    """
    duration = DURATION if duration is None else duration
    sim = ws.Simulation(scene, device=DEVICE)
    axis = np.asarray(scene.screw.axis)
    origin = np.asarray(scene.screw.origin)
    # the periodic section's length (whole pitches): particles re-enter by exactly this; the
    # tube wall itself extends past the section on both sides, so its length is not it
    section = float(sim.screw.length)
    s_prev = (sim.positions() - origin) @ axis
    dist = np.zeros_like(s_prev)
    times, mean_dist = [0.0], [0.0]
    pooled = {"speed": [], "axial": [], "spin_rpm": [], "orbit_rpm": [], "radius": []}
    frames = int(round(duration / FRAME))
    for k in range(frames):
        sim.run(FRAME)
        x, v, w = sim.positions(), sim.velocities(), sim.angular_velocities()
        rel = x - origin
        s = rel @ axis
        ds = s - s_prev
        ds -= section * np.round(ds / section)
        dist += ds
        s_prev = s
        times.append(sim.time)
        mean_dist.append(float(dist.mean()))
        if k >= frames // 2:
            radial = rel - s[:, None] * axis
            rho = np.linalg.norm(radial, axis=1)
            e_theta = np.cross(axis, radial / rho[:, None])
            pooled["speed"].append(np.linalg.norm(v, axis=1))
            pooled["axial"].append(v @ axis)
            pooled["spin_rpm"].append(np.linalg.norm(w, axis=1) * 60.0 / (2.0 * math.pi))
            pooled["orbit_rpm"].append(np.einsum("ij,ij->i", v, e_theta) / rho
                                       * 60.0 / (2.0 * math.pi))
            pooled["radius"].append(rho)
    # orbit in the sense the shaft turns (the sign of its angle)
    sense = float(np.sign(sim.results["shaft_angle"][-1]))
    out = {k: np.concatenate(v) for k, v in pooled.items()}
    out["orbit_rpm"] = out["orbit_rpm"] * sense
    out["time"] = np.asarray(times)
    out["distance"] = np.asarray(mean_dist)
    half = len(times) // 2
    out["steady_axial_speed"] = float((mean_dist[-1] - mean_dist[half])
                                      / (times[-1] - times[half]))
    out["results"] = sim.results
    out["particles"] = sim.info()["particles"]
    out["fibres"] = sim.info()["fibres"]
    out["wall_time"] = sim.results.wall_time
    out["section_length"] = section
    return out


def band(values, lo=10, hi=90):
    """The range holding 'most' particles: the lo-th to hi-th percentile."""
    return float(np.percentile(values, lo)), float(np.percentile(values, hi))
'''

FINISH = """\
path = os.path.join(FIG_DIR, "{stem}_findings.json")
with open(path, "w") as fh:
    json.dump(FINDINGS, fh, indent=1, default=float)
print(json.dumps(FINDINGS, indent=1, default=float))
"""


# ------------------------------------------------------------------------------------------
# 01 fibre mechanics
# ------------------------------------------------------------------------------------------

NB01 = [
    (
        "md",
        """\
# 01 Fibre mechanics (Section 2 of the paper)

A nylon fibre of the flexible blade is a cantilever clamped in the shaft whose free end bends
against the tube wall. Section 2 gives its bend preload (Eq. 1, the Euler load of a fixed-free
column), the root bending stress (Eq. 2), the tip deflection (Eq. 3) and, from them, the
admissible fibre length for diameters d_s = 0.5-2.5 mm (Eqs. 4-7, Section 2.3).

This notebook

1. reproduces the numbers Section 2.3 prints (`warpscrew.analytic`; the printed and the
   dimensionally consistent forms side by side, see `docs/analytic.md` for every slip),
2. plots preload, stress and deflection over the paper's ranges of d_s and l,
3. draws the admissible design window,
4. loads a single DEM fibre (`SceneBuilder.add_fibre`) with a weight near its tip and compares
   the deflection with Euler-Bernoulli beam theory, w = P L^3 / (3 E I).

Set `WARPSCREW_NOTEBOOK_SIZE=paper` for the full sweep of DEM fibres (this notebook is cheap at
either size: the paper size runs 6 fibres instead of 1).""",
    ),
    ("code", SETUP),
    (
        "code",
        """\
from warpscrew.analytic import fibre as fb
from warpscrew.analytic import format_reproduction_table, reproduction_table

print(format_reproduction_table())
FINDINGS["section_2_3"] = [
    {"quantity": r.quantity, "d_s_mm": r.d_s * 1e3, "paper_mm": r.paper * 1e3,
     "printed_formula_mm": r.printed * 1e3, "consistent_formula_mm": r.consistent * 1e3}
    for r in reproduction_table()
]
""",
    ),
    (
        "md",
        """\
## Preload, stress and deflection over the paper's ranges

With the fibre's own Euler preload dN_1 (Eq. 1) and the axial wall friction f_3 = mu_1 dN_1,
the stress of Eq. 2 is sigma = mu_1 pi^2 E d_s / (8 l) and the deflection of Eq. 3 is
w = mu_1 pi^2 l / 12, whatever the diameter. Material: nylon 66, E = 3.2 GPa, mu_1 = 0.4
(Section 2.3's plastic-plastic friction), [sigma] = 12 MPa.""",
    ),
    (
        "code",
        """\
E = 3.2e9          # Pa, nylon 66 (Table 1)
MU = 0.4           # plastic/plastic friction (Section 2.3)
SIGMA_ALLOW = 12e6 # Pa
d_values = np.array([0.5, 1.0, 1.5, 2.0, 2.5]) * 1e-3  # m
l = np.linspace(5e-3, 60e-3, 200)                       # m

fig, axes = plt.subplots(1, 3, figsize=(14, 4))
for d in d_values:
    dN1 = fb.euler_preload(E, d, l)
    axes[0].semilogy(l * 1e3, dN1, label=f"d_s = {d * 1e3:g} mm")
    axes[1].semilogy(l * 1e3, fb.bending_stress(MU, dN1, l, d) / 1e6)
    axes[1].semilogy(l * 1e3, fb.bending_stress_printed(MU, dN1, l, d) / 1e6, ":",
                     color=axes[1].lines[-1].get_color())
    axes[2].plot(l * 1e3, fb.tip_deflection(MU * dN1, l, E, d) * 1e3,
                 label=f"d_s = {d * 1e3:g} mm")
axes[1].axhline(SIGMA_ALLOW / 1e6, color="k", lw=1, ls="--", label="[sigma] = 12 MPa")
axes[2].plot(l * 1e3, 0.1 * l * 1e3, "k--", lw=1, label="[w] = 0.1 l")
axes[0].set(xlabel="free fibre length l [mm]", ylabel="bend preload dN_1 (Eq. 1) [N]",
            title="Eq. 1")
axes[1].set(xlabel="free fibre length l [mm]", ylabel="root bending stress [MPa]",
            title="Eq. 2 (solid: pi d^3/32, dotted: printed 0.2 d^3)")
axes[2].set(xlabel="free fibre length l [mm]", ylabel="tip deflection w (Eq. 3) [mm]",
            title="Eq. 3 with f_3 = mu_1 dN_1 (all d_s coincide)")
axes[0].legend(fontsize=8)
axes[1].legend(fontsize=8)
axes[2].legend(fontsize=8)
fig.tight_layout()
save(fig, "01_preload_stress_deflection.png")

# sigma l / d_s and w / l are constants of the self-consistent design
sigma_l_over_d = MU * math.pi**2 * E / 8.0
FINDINGS["self_consistent"] = {
    "l_min_for_stress_per_mm_of_d_s": sigma_l_over_d / SIGMA_ALLOW,  # l >= 131.6 d_s
    "w_over_l": MU * math.pi**2 / 12.0,
}
print(f"sigma <= [sigma] needs l >= {sigma_l_over_d / SIGMA_ALLOW:.1f} d_s; "
      f"w / l = {MU * math.pi**2 / 12:.3f} for every d_s and l")
""",
    ),
    (
        "md",
        """\
## The admissible design window

Section 2.3 fixes the loads instead (dN_1 = 100 N, f_3 = 30 N) and bounds l by the stress
condition (Eq. 5) and the stiffness condition (Eq. 7, with an allowable deflection [w] it does
not state; here [w] = 0.1 l, the analytic model's default). Eq. 4 gives the length at which a
fibre of diameter d_s exerts the preload dN_1. A design is admissible where the Eq. 4 curve runs
below both bounds. The paper's printed l ranges are drawn as bars at the ends of the d_s range.""",
    ),
    (
        "code",
        """\
DN1, F3 = 100.0, 30.0
d = np.linspace(0.5e-3, 2.5e-3, 200)
l_eq4 = fb.length_from_preload(E, d, DN1)
l_eq4_printed = fb.length_from_preload_printed(E, d, DN1)
l_stress = fb.stress_length_limit(SIGMA_ALLOW, MU, DN1, d)
l_stress_printed = fb.stress_length_limit_printed(SIGMA_ALLOW, MU, DN1, d)
# [w] = 0.1 l in Eq. 6: 64 f3 l^3 / (3 pi E d^4) <= 0.1 l  ->  l <= sqrt(0.3 pi E d^4 / (64 f3))
l_stiff = np.sqrt(0.3 * math.pi * E * d**4 / (64.0 * F3))
upper = np.minimum(l_stress, l_stiff)

fig, ax = plt.subplots(figsize=(7, 5))
ax.fill_between(d * 1e3, 1e-3, upper * 1e3, color="tab:green", alpha=0.15,
                label="admissible: below both bounds")
ax.semilogy(d * 1e3, l_eq4 * 1e3, "b-", label="Eq. 4 (consistent): l at dN_1 = 100 N")
ax.semilogy(d * 1e3, l_eq4_printed * 1e3, "b:", label="Eq. 4 as printed")
ax.semilogy(d * 1e3, l_stress * 1e3, "r-", label="Eq. 5 stress bound (consistent)")
ax.semilogy(d * 1e3, l_stress_printed * 1e3, "r:", label="Eq. 5 stress bound as printed")
ax.semilogy(d * 1e3, l_stiff * 1e3, "m-", label="Eq. 6 stiffness bound, [w] = 0.1 l")
for (lo, hi), name, c in (((1.5625, 39.0), "paper Eq. 4", "b"),
                          ((1.5, 187.5), "paper Eq. 5", "r"),
                          ((6.5, 38.75), "paper Eq. 7", "m")):
    ax.plot([0.5, 2.5], [lo, hi], "o", color=c, ms=7, mfc="none", label=f"{name} printed range")
ax.plot([1.0], [26.0], "k*", ms=12, label="flexible_screw design (1 mm, 26 mm)")
ax.set(xlabel="fibre diameter d_s [mm]", ylabel="free fibre length l [mm]", ylim=(1e-3, 1e3),
       title="Section 2.3 design window (dN_1 = 100 N, f_3 = 30 N, [sigma] = 12 MPa)")
ax.legend(fontsize=7, loc="lower right")
fig.tight_layout()
save(fig, "01_design_window.png")

admissible = l_eq4 <= upper
FINDINGS["window"] = {
    "eq4_consistent_mm": [float(l_eq4[0] * 1e3), float(l_eq4[-1] * 1e3)],
    "eq4_printed_mm": [float(l_eq4_printed[0] * 1e3), float(l_eq4_printed[-1] * 1e3)],
    "stress_bound_mm": [float(l_stress[0] * 1e3), float(l_stress[-1] * 1e3)],
    "stiffness_bound_mm": [float(l_stiff[0] * 1e3), float(l_stiff[-1] * 1e3)],
    "any_admissible_d_s": bool(admissible.any()),
}
print(FINDINGS["window"])
""",
    ),
    (
        "md",
        """\
## A DEM fibre against beam theory

One fibre (`SceneBuilder.add_fibre`, clamped at the origin, pointing along +x) carries a sphere
resting on it at a = l - 0.5 mm from the root. Frictionless guide planes keep the sphere on the
fibre (side planes) and stop it sliding off the end (end plane); fibres do not touch planes, so
the only load on the fibre is the sphere's weight P = m g plus the fibre's own weight q per
length. Beam theory (Euler-Bernoulli, small deflection, superposition) gives the tip deflection

w_tip = P a^2 (3 l - a) / (6 E I) + q l^4 / (8 E I),   I = pi d_s^4 / 64,

which is P l^3 / (3 E I) for a load at the tip (a = l). The load is chosen for a tip deflection of
5 % of l (linear range); the sphere has twice the fibre's mass and gravity is scaled up to give
P, so that the oscillation is fast and damped within a few periods (the fibre's damping is a
fraction of critical of its own modes). The DEM deflection is the mean over the last third of
the run.""",
    ),
    (
        "code",
        '''\
RHO_NYLON = 1130.0  # kg/m^3 (Table 1)
R_WEIGHT = 2.5e-3   # m, the sphere
MASS_RATIO = 2.0    # sphere mass / fibre mass: keeps the loaded fibre's oscillation fast
if SIZE == "reduced":
    CASES = [(1.0e-3, 26e-3)]
    SETTLE = 0.06
else:
    CASES = [(0.5e-3, 26e-3), (1.0e-3, 26e-3), (1.5e-3, 26e-3), (2.5e-3, 26e-3),
             (1.0e-3, 15e-3), (1.0e-3, 39e-3)]
    SETTLE = 0.1


def beam(d_s, length, P, a, q, x):
    """Euler-Bernoulli deflection [m] at x of a cantilever (E I) under P at a and q per m."""
    EI = E * math.pi * d_s**4 / 64.0
    x = np.asarray(x, dtype=float)
    w_p = np.where(x <= a, P * x**2 * (3 * a - x), P * a**2 * (3 * x - a)) / (6 * EI)
    w_q = q * x**2 * (6 * length**2 - 4 * length * x + x**2) / (24 * EI)
    return w_p + w_q


def fibre_case(d_s, length):
    EI = E * math.pi * d_s**4 / 64.0
    a = length - 0.5e-3
    P = 6 * EI * (0.05 * length) / (a**2 * (3 * length - a))  # 5 % of l at the tip
    mass = MASS_RATIO * RHO_NYLON * math.pi * d_s**2 / 4.0 * length
    rho_weight = mass / (4.0 / 3.0 * math.pi * R_WEIGHT**3)
    g = P / mass
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -g), name="fibre_tip_load")
    b.add_material("nylon66", youngs_modulus=E, poisson_ratio=0.28, density=RHO_NYLON)
    b.add_material("weight", youngs_modulus=1e8, poisson_ratio=0.3, density=rho_weight)
    b.add_material("guide", youngs_modulus=1e8, poisson_ratio=0.3, density=1000.0)
    b.set_interaction("weight", "nylon66", restitution=0.3, friction=0.5)
    b.set_interaction("weight", "weight", restitution=0.3, friction=0.5)
    b.set_interaction("weight", "guide", restitution=0.3, friction=0.0)
    b.add_fibre((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), length, d_s, "nylon66", segments=8,
                damping=1.0)
    b.add_sphere(position=(a, 0.0, 0.5 * d_s + R_WEIGHT), radius=R_WEIGHT, material="weight")
    gap = 1.001 * R_WEIGHT
    b.add_plane(point=(0.0, -gap, 0.0), normal=(0.0, 1.0, 0.0), material="guide", name="side_lo")
    b.add_plane(point=(0.0, gap, 0.0), normal=(0.0, -1.0, 0.0), material="guide", name="side_hi")
    b.add_plane(point=(a + gap, 0.0, 0.0), normal=(-1.0, 0.0, 0.0), material="guide",
                name="end_stop")
    sim = ws.Simulation(b.build(), device=DEVICE)
    times, tips = [], []
    frames = 60
    for _ in range(frames):
        sim.run(SETTLE / frames)
        times.append(sim.time)
        tips.append(sim.fibre_nodes()[0].copy())
    nodes = np.asarray(tips)
    w_dem = -nodes[2 * frames // 3:, -1, 2].mean()
    q = RHO_NYLON * math.pi * d_s**2 / 4.0 * g
    w_theory = float(beam(d_s, length, P, a, q, length))
    return {"d_s_mm": d_s * 1e3, "l_mm": length * 1e3, "P_N": P, "g": g,
            "w_dem_mm": w_dem * 1e3, "w_theory_mm": w_theory * 1e3,
            "w_tip_load_only_PL3_3EI_mm": P * length**3 / (3 * EI) * 1e3,
            "ratio": w_dem / w_theory, "time": np.asarray(times),
            "tip_history_mm": -nodes[:, -1, 2] * 1e3, "shape": nodes[-1],
            "a": a, "q": q}


fibres = [fibre_case(d_s, length) for d_s, length in CASES]
print(f"{'d_s [mm]':>8} {'l [mm]':>7} {'P [N]':>9} {'DEM w [mm]':>11} {'beam w [mm]':>12} "
      f"{'DEM/beam':>9}")
for c in fibres:
    print(f"{c['d_s_mm']:8.2f} {c['l_mm']:7.1f} {c['P_N']:9.4f} {c['w_dem_mm']:11.4f} "
          f"{c['w_theory_mm']:12.4f} {c['ratio']:9.4f}")
FINDINGS["dem_fibre"] = [{k: v for k, v in c.items()
                          if k not in ("time", "tip_history_mm", "shape")} for c in fibres]
''',
    ),
    (
        "code",
        """\
fig, axes = plt.subplots(1, 2, figsize=(12, 4))
for c in fibres:
    lab = f"d_s = {c['d_s_mm']:g} mm, l = {c['l_mm']:g} mm"
    line, = axes[0].plot(c["time"] * 1e3, c["tip_history_mm"], label=lab)
    axes[0].axhline(c["w_theory_mm"], color=line.get_color(), ls="--", lw=1)
    shape = c["shape"]
    x = shape[:, 0]
    axes[1].plot(x * 1e3, -shape[:, 2] / (c["l_mm"] * 1e-3) * 100, "o", color=line.get_color(),
                 label="DEM nodes, " + lab)
    xs = np.linspace(0.0, c["l_mm"] * 1e-3, 100)
    axes[1].plot(xs * 1e3, beam(c["d_s_mm"] * 1e-3, c["l_mm"] * 1e-3, c["P_N"], c["a"], c["q"],
                                xs) / (c["l_mm"] * 1e-3) * 100, "-", color=line.get_color())
axes[0].set(xlabel="time [ms]", ylabel="tip deflection [mm]",
            title="DEM fibre settling (dashed: beam theory)")
axes[1].set(xlabel="position along the fibre x [mm]", ylabel="deflection / l [%]",
            title="deflected shape: DEM nodes vs Euler-Bernoulli")
axes[0].legend(fontsize=7)
axes[1].legend(fontsize=7)
fig.tight_layout()
save(fig, "01_dem_fibre_vs_beam.png")
""",
    ),
    ("code", FINISH.format(stem="01")),
]


# ------------------------------------------------------------------------------------------
# 02 spiral angle
# ------------------------------------------------------------------------------------------

NB02 = [
    (
        "md",
        """\
# 02 Spiral angle (Section 4.1, Figs. 9-10)

The paper's EDEM study: a vertical flexible screw conveyor, 70 mm spiral diameter, 150 mm long,
fibre gap 1 mm, 400 rpm, 10,000 starch particles, spiral angles alpha = 10, 20 and 30 degrees.
It reports that most particles move at 100-480 mm/s (10 deg), 400-860 mm/s (20 deg) and
800-1200 mm/s (30 deg) (Fig. 9) and that a larger spiral angle transports the material further in
the same time (Fig. 10).

Here the same conveyor is the packaged scene `flexible_screw` (the paper's Tables 1-2; values the
paper leaves open are documented in the scene). "Most particles" is read as the 10th-90th
percentile of the speeds, pooled over the steady second half of the run. The analytic reference
is the velocity triangle of Section 3.1 (Eqs. 10-13): V_A the particle's absolute speed and
V_L (Eq. 13) its axial (upward) speed.

**Sizes.** `paper`: 10,000 particles in the 150 mm screw (a periodic section of whole pitches:
155, 160 and 127 mm for 10, 20, 30 deg), 8 fibre segments, 1 s. `reduced`: one periodic pitch of
the same cross-section, 145/300/476 particles (the same number per metre of screw), 4 fibre
segments with their axial stiffness scaled by 0.01 (fewer fibre sub-steps; see `make_scene`),
0.2 s (1.3 revolutions). The reduced run has a far lower fill (about 1.5 % of the annulus
instead of 27 %) and starts from rest with the particles spread over the whole pitch, so they
first fall onto the blade (up to 0.13 s for one 80 mm pitch): its speeds are those of sparse
particles still spinning up, not the paper's steady bulk.""",
    ),
    ("code", SETUP),
    ("code", SCREW_SETUP),
    ("code", TRACK),
    (
        "code",
        """\
ALPHAS = (10.0, 20.0, 30.0)
PAPER_FIG9 = {10.0: (100, 480), 20.0: (400, 860), 30.0: (800, 1200)}  # mm/s
runs = {}
for alpha in ALPHAS:
    if SIZE == "paper":
        scene = make_scene(alpha, 400.0, **{"fills.0.count": 10000})
    else:
        scene = make_scene(alpha, 400.0, fast_fibres=True)
    run = run_tracked(scene)
    kin = PowerModel.from_scene(scene).kinematics()
    run["V_A"], run["V_L"] = kin["V_A"], kin["V_L"]
    runs[alpha] = run
    lo, hi = band(run["speed"] * 1e3)
    print(f"alpha = {alpha:4.1f} deg: {run['particles']} particles, {run['fibres']} fibres, "
          f"section {run['section_length'] * 1e3:.1f} mm, wall {run['wall_time']:.1f} s; "
          f"speeds p10-p90 {lo:.0f}-{hi:.0f} mm/s (paper {PAPER_FIG9[alpha]}); "
          f"axial {run['steady_axial_speed'] * 1e3:.1f} mm/s vs Eq. 13 V_L "
          f"{run['V_L'] * 1e3:.1f} mm/s")
""",
    ),
    (
        "code",
        """\
fig, axes = plt.subplots(1, 3, figsize=(15, 4), sharey=True)
edges = np.linspace(0.0, 1500.0, 31)  # mm/s
for ax, alpha in zip(axes, ALPHAS):
    run = runs[alpha]
    ax.hist(run["speed"] * 1e3, bins=edges, density=True, color="tab:blue", alpha=0.7,
            label="DEM (steady half, pooled)")
    lo, hi = PAPER_FIG9[alpha]
    ax.axvspan(lo, hi, color="tab:red", alpha=0.15, label="paper: most particles")
    p10, p90 = band(run["speed"] * 1e3)
    ax.axvline(p10, color="tab:blue", ls=":")
    ax.axvline(p90, color="tab:blue", ls=":", label="DEM p10-p90")
    ax.axvline(run["V_A"] * 1e3, color="k", ls="--", label="Eq. 12 V_A")
    ax.set(title=f"alpha = {alpha:g} deg, 400 rpm", xlabel="particle speed [mm/s]")
axes[0].set_ylabel("probability density [s/mm]")
axes[0].legend(fontsize=7)
fig.suptitle(f"Fig. 9: particle speed distributions ({SIZE} size)")
fig.tight_layout()
save(fig, "02_fig9_speed_distributions.png")
""",
    ),
    (
        "code",
        """\
fig, ax = plt.subplots(figsize=(7, 4.5))
for alpha in ALPHAS:
    run = runs[alpha]
    line, = ax.plot(run["time"], run["distance"] * 1e3, label=f"DEM alpha = {alpha:g} deg")
    ax.plot(run["time"], run["V_L"] * run["time"] * 1e3, "--", color=line.get_color(),
            lw=1, label=f"Eq. 13: V_L t = {run['V_L'] * 1e3:.0f} mm/s x t")
ax.set(xlabel="time [s]", ylabel="mean axial transport distance [mm]",
       title=f"Fig. 10: transport distance, 400 rpm ({SIZE} size)")
ax.legend(fontsize=7)
fig.tight_layout()
save(fig, "02_fig10_transport_distance.png")

FINDINGS["alpha"] = {}
for alpha in ALPHAS:
    run = runs[alpha]
    p10, p90 = band(run["speed"] * 1e3)
    FINDINGS["alpha"][f"{alpha:g}"] = {
        "paper_most_mm_s": PAPER_FIG9[alpha], "dem_p10_p90_mm_s": [p10, p90],
        "dem_median_mm_s": float(np.median(run["speed"] * 1e3)),
        "dem_axial_speed_mm_s": run["steady_axial_speed"] * 1e3,
        "eq13_V_L_mm_s": run["V_L"] * 1e3, "eq12_V_A_mm_s": run["V_A"] * 1e3,
        "distance_at_end_mm": float(run["distance"][-1] * 1e3),
        "particles": run["particles"], "fibres": run["fibres"],
        "wall_time_s": run["wall_time"],
    }
d = [FINDINGS["alpha"][f"{a:g}"]["distance_at_end_mm"] for a in ALPHAS]
FINDINGS["distance_increases_with_alpha"] = bool(d[0] < d[1] < d[2])
print("transport distance at the end [mm]:", [round(x, 2) for x in d],
      "increases with alpha:", FINDINGS["distance_increases_with_alpha"])
""",
    ),
    ("code", FINISH.format(stem="02")),
]


# ------------------------------------------------------------------------------------------
# 03 rotary speed
# ------------------------------------------------------------------------------------------

NB03 = [
    (
        "md",
        """\
# 03 Rotary speed (Section 4.2, Figs. 11-12)

The paper runs the 20-degree conveyor at 200, 600 and 800 rpm and reports the "rotary speeds" of
most particles as 100-2000 rpm (200 rpm), 100-5000 rpm (600 rpm) and 1000-8000 rpm (800 rpm)
(Fig. 11), and that the transport increases with the screw speed (Fig. 12). It does not say what
a particle's rotary speed in rpm is; two readings are measured here: the particle's **spin**
|omega_p| and its **orbit** about the screw axis v_theta / r (both in rpm), beside the particle
speed in mm/s. Analytic reference: Eq. 13's axial speed V_L, proportional to the screw speed.

Sizes as in notebook 02 (`reduced`: one periodic 20-degree pitch, 300 particles, 4 fibre
segments with scaled axial stiffness, 0.2 s; `paper`: 10,000 particles, 150 mm, 1 s).
Reduced-size numbers are sparse particles spinning up from rest, not the paper's filled
screw.""",
    ),
    ("code", SETUP),
    ("code", SCREW_SETUP),
    ("code", TRACK),
    (
        "code",
        """\
RPMS = (200.0, 600.0, 800.0)
PAPER_FIG11 = {200.0: (100, 2000), 600.0: (100, 5000), 800.0: (1000, 8000)}  # "rpm"
runs = {}
for rpm in RPMS:
    extra = {"fills.0.count": 10000} if SIZE == "paper" else {}
    scene = make_scene(20.0, rpm, fast_fibres=True, **extra)
    run = run_tracked(scene)
    kin = PowerModel.from_scene(scene).kinematics()
    run["V_A"], run["V_L"] = kin["V_A"], kin["V_L"]
    runs[rpm] = run
    s10, s90 = band(run["spin_rpm"])
    o10, o90 = band(run["orbit_rpm"])
    print(f"{rpm:4.0f} rpm: spin p10-p90 {s10:.0f}-{s90:.0f} rpm, orbit {o10:.0f}-{o90:.0f} rpm "
          f"(paper {PAPER_FIG11[rpm]}); axial {run['steady_axial_speed'] * 1e3:.1f} mm/s vs "
          f"V_L {run['V_L'] * 1e3:.1f} mm/s; wall {run['wall_time']:.1f} s")
""",
    ),
    (
        "code",
        """\
fig, axes = plt.subplots(2, 3, figsize=(15, 7))
for k, rpm in enumerate(RPMS):
    run = runs[rpm]
    lo, hi = PAPER_FIG11[rpm]
    ax = axes[0, k]
    edges = np.linspace(0.0, 10000.0, 41)
    ax.hist(run["spin_rpm"], bins=edges, density=True, alpha=0.6, label="DEM spin |omega_p|")
    ax.hist(np.abs(run["orbit_rpm"]), bins=edges, density=True, alpha=0.6,
            label="DEM orbit |v_theta / r|")
    ax.axvspan(lo, hi, color="tab:red", alpha=0.12, label="paper: most particles")
    ax.axvline(rpm, color="k", ls="--", lw=1, label="screw speed")
    ax.set(title=f"screw {rpm:g} rpm", xlabel="particle rotary speed [rpm]",
           ylabel="probability density [1/rpm]")
    ax = axes[1, k]
    ax.hist(run["speed"] * 1e3, bins=np.linspace(0.0, 3000.0, 31), density=True,
            color="tab:green", alpha=0.7, label="DEM speed")
    ax.axvline(run["V_A"] * 1e3, color="k", ls="--", label="Eq. 12 V_A")
    ax.set(xlabel="particle speed [mm/s]", ylabel="probability density [s/mm]")
axes[0, 0].legend(fontsize=7)
axes[1, 0].legend(fontsize=7)
fig.suptitle(f"Fig. 11: particle rotary speeds and speeds at 20 deg ({SIZE} size)")
fig.tight_layout()
save(fig, "03_fig11_rotary_speeds.png")
""",
    ),
    (
        "code",
        """\
fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
for rpm in RPMS:
    run = runs[rpm]
    line, = axes[0].plot(run["time"], run["distance"] * 1e3, label=f"DEM {rpm:g} rpm")
    axes[0].plot(run["time"], run["V_L"] * run["time"] * 1e3, "--", color=line.get_color(),
                 lw=1, label=f"Eq. 13 V_L t ({rpm:g} rpm)")
axes[0].set(xlabel="time [s]", ylabel="mean axial transport distance [mm]",
            title="Fig. 12: transport at 20 deg")
axes[0].legend(fontsize=7)
rpm_line = np.linspace(0.0, 900.0, 50)
vl = [runs[r]["V_L"] / r for r in RPMS]
axes[1].plot(rpm_line, np.mean(vl) * rpm_line * 1e3, "k--", label="Eq. 13 V_L")
axes[1].plot(RPMS, [runs[r]["steady_axial_speed"] * 1e3 for r in RPMS], "o-",
             label="DEM mean axial speed (steady half)")
axes[1].set(xlabel="screw speed [rpm]", ylabel="axial particle speed [mm/s]",
            title="axial speed vs screw speed")
axes[1].legend(fontsize=8)
fig.tight_layout()
save(fig, "03_fig12_speed_vs_rpm.png")

FINDINGS["rpm"] = {}
for rpm in RPMS:
    run = runs[rpm]
    FINDINGS["rpm"][f"{rpm:g}"] = {
        "paper_most_rpm": PAPER_FIG11[rpm], "dem_spin_p10_p90_rpm": band(run["spin_rpm"]),
        "dem_orbit_p10_p90_rpm": band(run["orbit_rpm"]),
        "dem_speed_p10_p90_mm_s": band(run["speed"] * 1e3),
        "dem_axial_speed_mm_s": run["steady_axial_speed"] * 1e3,
        "eq13_V_L_mm_s": run["V_L"] * 1e3,
        "distance_at_end_mm": float(run["distance"][-1] * 1e3),
        "particles": run["particles"], "wall_time_s": run["wall_time"],
    }
d = [FINDINGS["rpm"][f"{r:g}"]["distance_at_end_mm"] for r in RPMS]
FINDINGS["distance_increases_with_rpm"] = bool(d[0] < d[1] < d[2])
print("transport distance at the end [mm]:", [round(x, 2) for x in d],
      "increases with rpm:", FINDINGS["distance_increases_with_rpm"])
""",
    ),
    ("code", FINISH.format(stem="03")),
]


# ------------------------------------------------------------------------------------------
# 04 power
# ------------------------------------------------------------------------------------------

NB04 = [
    (
        "md",
        """\
# 04 Power and torque (Section 3.2, Fig. 17, conclusions 2-3)

The paper's power model is P = P_1 + P_2 + P_3 (Eq. 25): P_1 the material's friction on the
blade, P_2 its friction on the wall, P_3 the elastic work of the fibres bent against the wall.
Conclusion 3: the power increases with the screw speed and the spiral diameter; the abstract
adds that it increases with the fibre diameter. Fig. 17 compares, at 300 rpm, the measured and
simulated torque over time with the model's constant value.

Here the DEM drive torque (shaft contacts plus fibre root reactions, `Results["drive_torque"]`)
and power are set beside `PowerModel` (the consistent forms of Eqs. 14-25, evaluated from the
same scene: the same fibre count, fill and friction) for fibre diameters d_s and screw speeds,
and the torque over time at 300 rpm with and without material. One closed form that is **not**
in the paper's model is drawn beside them: the Coulomb friction of the N fibre tips pressed on
the wall with the Eq. 1 preload, torque N f_3 D/2 with f_3 = mu_1 dN_1 (the model's P_3 is only
the elastic energy stored in the fibres, once per revolution). Without material the DEM torque
is the fibres sweeping the tube wall, the model's P_3 alone; the paper's no-load figure
(0.40e4 N m, Section 5.2) is the test rig's motor and is not comparable.

Sizes: `reduced` one periodic 20-degree pitch (300 particles, 4 fibre segments, 0.03 s a run,
0.05 s at 300 rpm);
`paper` 10,000 particles, 150 mm, 8 segments, 0.5 s a run (1 s at 300 rpm).""",
    ),
    ("code", SETUP),
    ("code", SCREW_SETUP),
    (
        "code",
        """\
if SIZE == "reduced":
    D_S = (0.5e-3, 1.0e-3, 2.5e-3)     # m
    RPMS = (200.0, 400.0, 800.0)
    RUN, RUN_300 = 0.03, 0.05          # s simulated (the fibre torque is steady within ms)
    FRAME_P = 0.0025
else:
    D_S = (0.5e-3, 1.0e-3, 1.5e-3, 2.0e-3, 2.5e-3)
    RPMS = (200.0, 300.0, 400.0, 600.0, 800.0)
    RUN, RUN_300 = 0.5, 1.0
    FRAME_P = 0.01


def power_scene(d_s=1.0e-3, rpm=400.0, loaded=True):
    extra = {"screw.fibre_diameter": d_s, "output.every_time": FRAME_P}
    if SIZE == "paper":
        extra["fills.0.count"] = 10000
    if not loaded:
        extra["fills.0.count"] = 0
    return make_scene(20.0, rpm, **extra)


def run_power(scene, duration):
    sim = ws.Simulation(scene, device=DEVICE)
    res = sim.run(duration)
    s = res.summary()
    pm = PowerModel.from_scene(scene)
    model = pm.power()
    inp = pm.inputs
    # not in the paper's model: the Coulomb work of the N preloaded fibre tips sliding on the
    # wall, torque N f_3 D / 2 with f_3 = mu_1 dN_1 (Eq. 1 preload, fibre/tube friction mu_1)
    tip_torque = inp.N_fibres * inp.f3 * inp.D / 2.0
    return {"scene": scene, "results": res, "dem_torque": s["mean_torque"],
            "dem_torque_std": s["torque_std"], "dem_power": s["mean_power"],
            "P1": model["P1"], "P2": model["P2"], "P3": model["P3"], "P": model["P"],
            "model_torque": model["torque"], "tip_friction_torque": tip_torque,
            "tip_friction_power": tip_torque * inp.omega, "fibres": sim.info()["fibres"],
            "particles": sim.info()["particles"], "wall_time": res.wall_time}


by_d = {d: run_power(power_scene(d_s=d), RUN) for d in D_S}
by_rpm = {r: (by_d[1.0e-3] if r == 400.0 else run_power(power_scene(rpm=r), RUN))
          for r in RPMS}
head = (f"{'case':>14} {'fibres':>6} {'DEM T [N m]':>12} {'DEM P [W]':>10} {'P1 [W]':>9} "
        f"{'P2 [W]':>9} {'P3 [W]':>9} {'model P [W]':>11} {'DEM/model':>9} "
        f"{'N f3 D/2 [N m]':>14} {'DEM T/tip':>9}")
print(head)
for label, runs in (("d_s {:g} mm", by_d), ("{:g} rpm", by_rpm)):
    for key, r in runs.items():
        name = label.format(key * 1e3 if "d_s" in label else key)
        print(f"{name:>14} {r['fibres']:6d} {r['dem_torque']:12.4g} {r['dem_power']:10.4g} "
              f"{r['P1']:9.3g} {r['P2']:9.3g} {r['P3']:9.3g} {r['P']:11.4g} "
              f"{r['dem_power'] / r['P']:9.3f} {r['tip_friction_torque']:14.4g} "
              f"{r['dem_torque'] / r['tip_friction_torque']:9.3f}")
""",
    ),
    (
        "code",
        """\
fig, axes = plt.subplots(1, 2, figsize=(13, 4.5))
for ax, runs, xs, xlabel in ((axes[0], by_d, [d * 1e3 for d in D_S], "fibre diameter d_s [mm]"),
                             (axes[1], by_rpm, list(RPMS), "screw speed [rpm]")):
    vals = list(runs.values())
    ax.semilogy(xs, [r["dem_power"] for r in vals], "ko-", label="DEM drive power")
    ax.semilogy(xs, [r["P"] for r in vals], "s--", color="tab:purple",
                label="model P = P1 + P2 + P3")
    ax.semilogy(xs, [r["P1"] for r in vals], ":", color="tab:blue", label="model P1 (blade)")
    ax.semilogy(xs, [r["P2"] for r in vals], ":", color="tab:orange", label="model P2 (wall)")
    ax.semilogy(xs, [r["P3"] for r in vals], ":", color="tab:green", label="model P3 (fibres)")
    ax.semilogy(xs, [r["tip_friction_power"] for r in vals], "^-.", color="tab:red",
                label="N f_3 omega D/2: fibre tip friction (not in the paper's model)")
    ax.set(xlabel=xlabel, ylabel="power [W]")
axes[0].set_title("power vs fibre diameter (400 rpm, 20 deg)")
axes[1].set_title("power vs screw speed (d_s = 1 mm, 20 deg)")
axes[0].legend(fontsize=7)
fig.tight_layout()
save(fig, "04_power_vs_diameter_and_speed.png")
""",
    ),
    (
        "code",
        """\
loaded = run_power(power_scene(rpm=300.0), RUN_300)
empty = run_power(power_scene(rpm=300.0, loaded=False), RUN_300)
fig, ax = plt.subplots(figsize=(8, 4.5))
for r, name, c in ((loaded, "DEM with material", "tab:red"),
                   (empty, "DEM no load (fibres sweeping the wall)", "tab:gray")):
    res = r["results"]
    ax.plot(res["time"], res["drive_torque"], color=c, label=name)
ax.axhline(loaded["model_torque"], color="tab:purple", ls="--",
           label=f"model torque (P/omega) = {loaded['model_torque']:.3g} N m")
ax.axhline(empty["model_torque"], color="tab:green", ls=":",
           label=f"model no-load torque (P3/omega) = {empty['model_torque']:.3g} N m")
ax.axhline(empty["tip_friction_torque"], color="tab:red", ls="-.",
           label=f"fibre tip friction N f_3 D/2 = {empty['tip_friction_torque']:.3g} N m")
ax.set(xlabel="time [s]", ylabel="drive torque [N m]",
       title=f"Fig. 17: torque at 300 rpm ({SIZE} size)")
ax.legend(fontsize=7)
fig.tight_layout()
save(fig, "04_fig17_torque_300rpm.png")
print(f"300 rpm: DEM torque {loaded['dem_torque']:.4g} N m (no load {empty['dem_torque']:.4g}); "
      f"model {loaded['model_torque']:.4g} N m (no load {empty['model_torque']:.4g})")
""",
    ),
    (
        "code",
        """\
def increasing(values):
    return bool(all(b > a for a, b in zip(values, values[1:])))


FINDINGS["power_vs_d_s"] = {f"{d * 1e3:g}": {k: by_d[d][k] for k in
                            ("dem_torque", "dem_power", "P1", "P2", "P3", "P", "fibres",
                             "tip_friction_torque")}
                            for d in D_S}
FINDINGS["power_vs_rpm"] = {f"{r:g}": {k: by_rpm[r][k] for k in
                            ("dem_torque", "dem_power", "P1", "P2", "P3", "P", "fibres",
                             "tip_friction_torque")}
                            for r in RPMS}
FINDINGS["dem_power_increases_with_d_s"] = increasing([by_d[d]["dem_power"] for d in D_S])
FINDINGS["model_power_increases_with_d_s"] = increasing([by_d[d]["P"] for d in D_S])
FINDINGS["dem_power_increases_with_rpm"] = increasing([by_rpm[r]["dem_power"] for r in RPMS])
FINDINGS["model_power_increases_with_rpm"] = increasing([by_rpm[r]["P"] for r in RPMS])
FINDINGS["torque_300rpm"] = {
    "dem_loaded_N_m": loaded["dem_torque"], "dem_no_load_N_m": empty["dem_torque"],
    "model_loaded_N_m": loaded["model_torque"], "model_no_load_N_m": empty["model_torque"],
    "tip_friction_N_m": empty["tip_friction_torque"],
    "dem_loaded_max_N_m": float(np.max(loaded["results"]["drive_torque"])),
    "paper_no_load_N_m": 0.40e4,
}
""",
    ),
    ("code", FINISH.format(stem="04")),
]


# ------------------------------------------------------------------------------------------
# 05 rigid vs flexible
# ------------------------------------------------------------------------------------------

NB05 = [
    (
        "md",
        """\
# 05 Rigid helicoid vs flexible fibre blade

The paper's motivation (Introduction): a rigid screw leaves a clearance between the flight and
the tube in which sticky material gathers; fibres that sweep the wall leave none. This notebook
runs the same conveyor (the 20-degree, 400 rpm Section 4 set-up) with a rigid helicoid flight
(`screw.blade = "rigid"`, 2 mm thick, 1 mm clearance to the wall) and with the fibre blade, and
compares the throughput (axial mass flow), the drive torque and the material held near the
wall (particle centres within 2.5 particle radii, 3.75 mm, of the tube wall: the outer band
whose edge the rigid flight reaches to within 1 mm). warpscrew models no cohesion, so the
gathering of *sticky* material is not reproduced: this compares free-flowing starch.

Sizes: `reduced` one periodic pitch, 300 particles, 4 fibre segments, 0.2 s (the particles
start spread over the pitch and first fall onto the blade: a start-up, not a steady state);
`paper` 10,000 particles, 150 mm, 1 s.

**Status of the rigid blade: see the check cell below.** `HELICOID_STATUS`""",
    ),
    ("code", SETUP),
    ("code", SCREW_SETUP),
    (
        "code",
        '''\
def held_band_run(scene):
    """Run; per frame the fraction of particles near the wall and their mean axial speed."""
    sim = ws.Simulation(scene, device=DEVICE)
    axis = np.asarray(scene.screw.axis)
    origin = np.asarray(scene.screw.origin)
    R = 0.5 * scene.screw.tube_diameter
    r_p = scene.fills[0].radius
    times, held, held_axial = [], [], []
    for _ in range(int(round(DURATION / FRAME))):
        sim.run(FRAME)
        rel = sim.positions() - origin
        s = rel @ axis
        rho = np.linalg.norm(rel - s[:, None] * axis, axis=1)
        near = rho > R - 2.5 * r_p
        times.append(sim.time)
        held.append(float(near.mean()))
        va = sim.velocities() @ axis
        held_axial.append(float(va[near].mean()) if near.any() else float("nan"))
    res = sim.results
    s = res.summary()
    return {"results": res, "summary": s, "time": np.asarray(times), "held": np.asarray(held),
            "held_axial": np.asarray(held_axial), "particles": sim.info()["particles"],
            "fibres": sim.info()["fibres"]}


extra = {"fills.0.count": 10000} if SIZE == "paper" else {}
runs = {blade: held_band_run(make_scene(20.0, 400.0, **{"screw.blade": blade, **extra}))
        for blade in ("rigid", "fibre")}
for blade, r in runs.items():
    s = r["summary"]
    half = len(r["held"]) // 2
    print(f"{blade:6s}: {r['particles']} particles, {r['fibres']} fibres; mass flow "
          f"{s['mass_flow'] * 1e3:.3f} g/s, mean axial speed {s['mean_axial_speed'] * 1e3:.1f} "
          f"mm/s, torque {s['mean_torque']:.4g} N m, near-wall fraction "
          f"{np.mean(r['held'][half:]):.3f} moving at "
          f"{np.nanmean(r['held_axial'][half:]) * 1e3:.1f} mm/s along the axis")
''',
    ),
    (
        "md",
        """\
## Does the rigid flight hold the material?

A vertical screw whose flight does not act lets the material fall: its mean axial velocity goes
negative and keeps growing. The check below reports what the rigid run did; if the flight is
not acting, the rigid columns of the comparison are **not** a rigid screw conveyor and must not be
read as one.""",
    ),
    (
        "code",
        """\
rigid = runs["rigid"]
vax_rigid = rigid["summary"]["mean_axial_speed"]
flight_acts = vax_rigid > 0.0
FINDINGS["rigid_flight_acts"] = bool(flight_acts)
if flight_acts:
    print(f"rigid flight conveys: mean axial speed {vax_rigid * 1e3:.1f} mm/s > 0")
else:
    print(f"WARNING: in the rigid run the material falls (mean axial speed "
          f"{vax_rigid * 1e3:.1f} mm/s): the helicoid flight does not hold the particles in "
          f"this warpscrew version; the rigid results below are not a rigid screw conveyor.")
""",
    ),
    (
        "code",
        """\
fig, axes = plt.subplots(1, 3, figsize=(15, 4))
for blade, c in (("rigid", "tab:gray"), ("fibre", "tab:blue")):
    r = runs[blade]
    res = r["results"]
    axes[0].plot(res["time"], np.asarray(res["mass_flow"]) * 1e3, color=c, label=blade)
    axes[1].plot(res["time"], res["drive_torque"], color=c, label=blade)
    axes[2].plot(r["time"], r["held"] * 100, color=c, label=blade)
axes[0].set(xlabel="time [s]", ylabel="axial mass flow [g/s]", title="throughput")
axes[1].set(xlabel="time [s]", ylabel="drive torque [N m]", title="torque")
axes[2].set(xlabel="time [s]", ylabel="particles within 2.5 r_p of the wall [%]",
            title="material near the wall")
for ax in axes:
    ax.legend(fontsize=8)
fig.suptitle(f"rigid helicoid vs fibre blade, 20 deg, 400 rpm ({SIZE} size)"
             + ("" if flight_acts else " - RIGID FLIGHT NOT ACTING"))
fig.tight_layout()
save(fig, "05_rigid_vs_flexible.png")

FINDINGS["blades"] = {}
for blade, r in runs.items():
    s = r["summary"]
    half = len(r["held"]) // 2
    FINDINGS["blades"][blade] = {
        "mass_flow_g_s": s["mass_flow"] * 1e3, "mean_axial_speed_mm_s": s["mean_axial_speed"] * 1e3,
        "mean_torque_N_m": s["mean_torque"], "near_wall_fraction": float(np.mean(r["held"][half:])),
        "near_wall_axial_speed_mm_s": float(np.nanmean(r["held_axial"][half:]) * 1e3),
        "particles": r["particles"], "fibres": r["fibres"],
    }
""",
    ),
    ("code", FINISH.format(stem="05")),
]

HELICOID_PENDING = (
    "When this notebook was written (warpscrew 0.1.0, before the rigid-helicoid contact "
    'kernel landed) `blade="rigid"` validated but the particles passed through the flight: '
    "the rigid run then shows material falling through the screw, and its throughput, torque "
    "and near-wall numbers are those of an empty tube with a rotating shaft, not of a rigid "
    "screw conveyor. The check cell decides at run time."
)


# ------------------------------------------------------------------------------------------
# 06 speed vs accuracy
# ------------------------------------------------------------------------------------------

NB06 = [
    (
        "md",
        """\
# 06 Speed vs accuracy (the trade-off study)

`warpscrew.tradeoff.run_tradeoff` runs a reference (every knob at its most accurate setting),
repeats it with other fill seeds to measure the run-to-run noise, and runs one-knob-at-a-time
variants (time-step fraction, stiffness softening, tangential and rolling models, neighbour
skin, fibre treatment and segments...). Each variant gets its speed-up (wall time per simulated
second, relative to the reference) and its relative error in the quantities a designer uses:
mean drive torque, its fluctuation, mass flow, mean axial speed and the speed distribution
(Wasserstein-1 distance of the speed histograms, relative to the mean speed). Knobs the engine
does not implement are reported as such, never run as if they were.

Sizes: `reduced` one periodic 20-degree pitch, 150 particles, 4 fibre segments, 0.01 s per run,
a few variants, 2 reference seeds (a smoke test: at 0.01 s most errors are below the noise);
`paper` the full `flexible_screw` scene, every default variant, 3 seeds, 0.05 s per run.
`docs/tradeoff.md` holds a measured table and the stability map.""",
    ),
    ("code", SETUP),
    ("code", SCREW_SETUP),
    (
        "code",
        """\
from warpscrew.tradeoff import QUANTITIES, default_variants, run_tradeoff

if SIZE == "reduced":
    scene = make_scene(20.0, 400.0, **{"fills.0.count": 150})
    keep = {"rayleigh_0.2", "coulomb", "rolling_none", "fibre_segments_2"}
    variants = [v for v in default_variants(scene) if v.name in keep]
    DUR, REPEAT = 0.01, 2
else:
    scene = BASE
    variants = None
    DUR, REPEAT = 0.05, 3
result = run_tradeoff(scene, variants, duration=DUR, repeat=REPEAT, device=DEVICE, log=print)
print(result.format_table())
""",
    ),
    (
        "code",
        """\
fig, ax = plt.subplots(figsize=(8, 5))
markers = dict(zip(QUANTITIES, "osD^v"))
for q in QUANTITIES:
    xs, ys, names = [], [], []
    for r in result.rows:
        if r["status"] != "ok" or r["variant"].startswith("reference"):
            continue
        e = r.get(q + "_error", float("nan"))
        if math.isfinite(r["speed_up"]) and math.isfinite(e):
            xs.append(r["speed_up"])
            ys.append(max(e, 1e-6))
            names.append(r["variant"])
    pts = ax.scatter(xs, ys, marker=markers[q], label=q, alpha=0.8)
    noise = result.noise.get(q, float("nan"))
    if math.isfinite(noise) and noise > 0:
        ax.axhline(noise, ls="--", lw=0.8, color=pts.get_facecolor()[0])
    if q == "mean_torque":
        for x, y, n in zip(xs, ys, names):
            ax.annotate(n, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
ax.set_xscale("log")
ax.set_yscale("log")
ax.set(xlabel="speed-up over the reference (ratio of wall s per simulated s) [-]",
       ylabel="relative error vs the reference [-] (dashed: run-to-run noise)",
       title=f"Pareto: {scene.name}, {DUR:g} s per run ({SIZE} size, {DEVICE})")
ax.legend(fontsize=8)
fig.tight_layout()
save(fig, "06_pareto.png")

FINDINGS["rows"] = [
    {k: r.get(k) for k in ("variant", "status", "dt", "wall_per_sim_s", "speed_up",
                           *(q + "_error" for q in QUANTITIES))}
    for r in result.rows
]
FINDINGS["noise"] = result.noise
""",
    ),
    ("code", FINISH.format(stem="06")),
]


NOTEBOOKS = {
    "01_fibre_mechanics.ipynb": NB01,
    "02_spiral_angle.ipynb": NB02,
    "03_rotary_speed.ipynb": NB03,
    "04_power.ipynb": NB04,
    "05_rigid_vs_flexible.ipynb": NB05,
    "06_speed_vs_accuracy.ipynb": NB06,
}

#: the rigid-helicoid contact kernel landed in commit 021af41 (before this notebook was run)
HELICOID_LANDED = True


def build(name: str) -> nbformat.NotebookNode:
    """The notebook ``name`` as an nbformat v4 node: no outputs, fixed cell ids."""
    nb = nbformat.v4.new_notebook()
    nb.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
    }
    cells = []
    stem = name.split("_")[0]
    for k, (kind, src) in enumerate(NOTEBOOKS[name]):
        src = textwrap.dedent(src).rstrip("\n")
        if "`HELICOID_STATUS`" in src:
            status = (
                "The rigid-helicoid contact kernel (closest point on the finite-thickness "
                "helicoid, Hertz-Mindlin contact, reaction moment in the drive torque) "
                "landed in commit 021af41, before this notebook was run; the check cell "
                "verifies at run time that the flight actually conveys."
                if HELICOID_LANDED
                else HELICOID_PENDING
            )
            src = src.replace("`HELICOID_STATUS`", status)
        if kind == "md":
            cell = nbformat.v4.new_markdown_cell(src)
        else:
            cell = nbformat.v4.new_code_cell(src)
        cell.id = f"nb{stem}-cell{k:02d}"
        cells.append(cell)
    nb.cells = cells
    return nb


def render(name: str) -> str:
    """The notebook's file text exactly as written to disk."""
    return nbformat.writes(build(name)) + "\n"


def main(argv: list[str] | None = None) -> int:
    out = Path(argv[0]) if argv else HERE
    for name in NOTEBOOKS:
        nbformat.validate(build(name))
        (out / name).write_text(render(name))
        print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
