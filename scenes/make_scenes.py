"""Generate the packaged scenes (``scenes/*.usda``) from SceneBuilder code, so they stay in sync.

Run ``python -m warpscrew.scenes.make_scenes`` (or ``python scenes/make_scenes.py``) after
changing a scene; ``tests/unit/test_usd_scenes.py`` checks the files equal what this builds.
Every value the paper (/work/shared/seed, Sections 4 and Tables 1-3) leaves unstated is chosen
here, and the justification is written into the file as USD ``doc`` metadata on the prim or
attribute that holds it.
"""

from __future__ import annotations

import sys
from pathlib import Path

from warpscrew.builder import SceneBuilder
from warpscrew.scene import Scene

HERE = Path(__file__).resolve().parent

# (prim path, attribute or None, doc): justifications written into the files
Docs = list[tuple[str, str | None, str]]


def flexible_screw() -> tuple[Scene, Docs]:
    """The paper's simulation set-up (Section 4.1, Tables 1-2)."""
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81), name="flexible_screw")
    b.description = (
        "Screw conveyor with a flexible discrete spiral blade of nylon fibres (the paper's "
        "Section 4 EDEM set-up): 70 mm spiral/tube diameter, 150 mm long, spiral angle 20 deg, "
        "400 rpm, 10,000 starch particles, vertical axis conveying upwards. Materials: Table 1; "
        "starch contacts: Table 2; values the paper leaves unstated are chosen and justified in "
        "the doc metadata of the attribute that holds them."
    )
    b.duration = 1.0
    # Table 1
    b.add_material("starch", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.add_material("nylon66", youngs_modulus=3.2e9, poisson_ratio=0.28, density=1130.0)
    b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
    # Table 2
    b.set_interaction("starch", "starch", restitution=0.1, friction=0.7, rolling_friction=0.01)
    b.set_interaction("starch", "nylon66", restitution=0.3, friction=0.5, rolling_friction=0.01)
    b.set_interaction("starch", "pvc", restitution=0.3, friction=0.5, rolling_friction=0.01)
    # not in the paper: fibres sweep the PVC wall, and touch the nylon shaft / each other
    b.set_interaction("nylon66", "pvc", restitution=0.5, friction=0.3, rolling_friction=0.0)
    b.set_interaction("nylon66", "nylon66", restitution=0.5, friction=0.2, rolling_friction=0.0)
    b.add_screw()  # the ScrewDesign defaults are the paper's set-up
    b.add_fill(count=10000, radius=0.0015, material="starch", region="screw", seed=1)
    b.set_time_step(restitution_tolerance=0.25)
    b.set_settings(
        neighbour_skin=0.8,
        fibre_step_safety=0.8,
        fibre_treatment="axial_scaled",
        fibre_axial_stiffness_scale=0.3,
    )
    s = b.build()
    sd = s.screw
    assert sd is not None
    ann = 0.25 * 3.141592653589793 * (sd.tube_diameter**2 - sd.shaft_diameter**2) * sd.length
    solid = 10000 * 4.0 / 3.0 * 3.141592653589793 * 0.0015**3
    docs: Docs = [
        (
            "/World/PhysicsScene",
            "warpscrew:timeStep:restitutionTolerance",
            "dt = None picks min(0.2 T_R, the stable bound, the restitution step). The stable "
            "bound here is the tangential-rotational limit of the starch/starch contact "
            "(e = 0.1, 1.06e-5 s = 0.15 T_R). Keeping e = 0.1 within the engine default 5 % "
            "would need 2.6e-6 s (4x the steps); at the bound the worst-phase error of e is "
            "22 % (0.1 -> 0.078-0.122) for a nearly plastic contact (Table 2: e = 0.1), so 25 % "
            "is accepted here to run at the bound. The trade-off study measures the effect of "
            "dt on torque and flow (docs/tradeoff.md).",
        ),
        (
            "/World/PhysicsScene",
            "warpscrew:settings:neighbourSkin",
            "0.8 r_max instead of the engine's 0.3: the fast particles near the blade outran "
            "the 0.3 skin every ~11 steps, and on a GPU each rebuild and host check is a step "
            "that cannot replay its CUDA graph (H200: 0.500 -> 0.325 ms per step; one CPU "
            "thread: 4.9 -> 4.1 ms with the fibre step below). The list is complete at any "
            "skin; the trade-off study found every design quantity within the seed noise "
            "(docs/tradeoff.md).",
        ),
        (
            "/World/PhysicsScene",
            "warpscrew:settings:fibreStepSafety",
            "0.8 of the fibres' damped explicit bound instead of the engine's 0.5: 10 fibre "
            "inner steps per particle step instead of 15 (plucked fibres diverge at 0.94-1.02; "
            "docs/fibres.md). The trade-off study found every design quantity within the seed "
            "noise (docs/tradeoff.md).",
        ),
        (
            "/World/PhysicsScene",
            "warpscrew:settings:fibreAxialStiffnessScale",
            "The fibres' axial and shear stiffness (E A, kappa G A) at 0.3 of nylon's, bending "
            "and twist kept: the axial mode sets the fibre step, so 6 inner steps per particle "
            "step instead of 10. A fibre this slender barely feels it: Timoshenko's shear "
            "deflection of a tip-loaded cantilever over the bending one is 3 E I/(kappa G A L^2) "
            "= (3/16)(E/(kappa G))(d/L)^2 = 0.09 % at full stiffness, 0.3 % at 0.3 (d = 1 mm, "
            "L = 26 mm). The trade-off study found every design quantity within the seed noise "
            "(mean torque 0.09 % against 0.13 % noise; docs/tradeoff.md); 0.1 "
            "moved the torque 0.5 %, and 0.01 17 %.",
        ),
        (
            "/World/Interactions/nylon66__pvc",
            None,
            "Not given by the paper (Table 2 lists only starch contacts); needed because the "
            "fibres are longer than the clearance and sweep the PVC tube wall. Chosen: dry "
            "nylon-on-PVC sliding friction ~0.3 (typical handbook range 0.2-0.4 for polymer on "
            "polymer), restitution 0.5 (polymer-polymer impacts at ~1 m/s), no rolling friction "
            "(fibre-wall contacts slide, they do not roll).",
        ),
        (
            "/World/Interactions/nylon66__nylon66",
            None,
            "Not given by the paper; needed for fibre-shaft (nylon shaft) contact and optional "
            "fibre-fibre contact. Chosen: nylon-on-nylon dry friction 0.2 (handbook 0.15-0.25), "
            "restitution 0.5, no rolling friction.",
        ),
        (
            "/World/Screw",
            "warpscrew:shaftDiameter",
            "Unstated in the paper; 20 mm chosen, leaving a 25 mm radial clearance in the 70 mm "
            "tube that the fibres span.",
        ),
        (
            "/World/Screw",
            "warpscrew:fibreDiameter",
            "Fibre diameter d_s: the paper studies 0.5-2.5 mm; 1 mm chosen as the base case.",
        ),
        (
            "/World/Screw",
            "warpscrew:fibreGap",
            "Fibre gap d_j: 'the maximum distance of each fiber is 1 mm' (Section 4.1).",
        ),
        (
            "/World/Screw",
            "warpscrew:fibreLength",
            "Fibre length l = clearance 25 mm + 1 mm interference: the paper says only that the "
            "fibres are 'slightly longer' than the clearance, so they bend against the wall.",
        ),
        (
            "/World/Screw",
            "warpscrew:fibreSegments",
            "Not in the paper (EDEM fibre model unstated): 8 bonded elements per fibre, enough to "
            "resolve the first bending mode of a cantilever.",
        ),
        (
            "/World/Screw",
            "warpscrew:fibreDamping",
            "Not in the paper: 5 % of critical damping of the bond modes (a common choice for "
            "bonded-particle fibres; nylon's loss factor is a few per cent).",
        ),
        (
            "/World/Screw",
            "warpscrew:inclinationDeg",
            "Vertical axis conveying upwards (the paper's Figures 9-11 show vertical transport).",
        ),
        (
            "/World/Screw",
            "warpscrew:tubeDiameter",
            "'the diameter of the spiral is 70 mm' (Section 4.1): spiral and tube inner diameter.",
        ),
        ("/World/Screw", "warpscrew:rpm", "400 rpm (Section 4.1)."),
        ("/World/Screw", "warpscrew:spiralAngleDeg", "Spiral angle 20 deg (Section 4.1)."),
        ("/World/Screw", "warpscrew:length", "'The spiral shaft is 150 mm long' (Section 4.1)."),
        (
            "/World/Fills/fill0",
            "warpscrew:radius",
            "Particle radius unstated in the paper; 1.5 mm chosen so the solid volume of the "
            f"10,000 particles ({solid * 1e6:.0f} cm^3) is {solid / ann:.2f} of the annulus "
            f"between shaft and tube ({ann * 1e6:.0f} cm^3), about a quarter (as a loose bed at "
            f"packing fraction 0.6 they occupy {solid / 0.6 / ann:.2f} of it), and the particles "
            "stay larger than the 1 mm fibres (the paper conveys particles "
            "bigger than the fibres).",
        ),
        ("/World/Fills/fill0", "warpscrew:count", "'The particle number is 10,000' (Section 4.1)."),
        (
            "/World/PhysicsScene",
            "warpscrew:duration",
            "1 s simulated: the paper does not state its simulated time; 1 s is 6.7 revolutions at "
            "400 rpm, long enough for the conveying rate to become steady.",
        ),
    ]
    return s, docs


def settling_bed() -> tuple[Scene, Docs]:
    """3000 soft spheres settling in an open box (a stability and packing test)."""
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81), name="settling_bed")
    b.description = (
        "3000 spheres (R = 1 mm, rho = 2500 kg/m^3, E = 5 MPa, nu = 0.3; e = 0.5, mu = 0.5, "
        "mu_r = 0.01) started on a lattice in a 30 mm x 30 mm open box and left to settle for "
        "0.2 s. The walls use the particle material so one interaction governs every contact."
    )
    b.duration = 0.2
    b.add_material("glass_soft", youngs_modulus=5e6, poisson_ratio=0.3, density=2500.0)
    b.set_interaction(
        "glass_soft", "glass_soft", restitution=0.5, friction=0.5, rolling_friction=0.01
    )
    b.add_box(lo=(0.0, 0.0, 0.0), hi=(0.03, 0.03, 0.09), material="glass_soft")
    b.add_fill(
        count=3000,
        radius=0.001,
        material="glass_soft",
        region="box",
        box_lo=(0.0, 0.0, 0.0),
        box_hi=(0.03, 0.03, 0.09),
        seed=0,
    )
    docs: Docs = [
        (
            "/World/Fills/fill0",
            "warpscrew:boxHi",
            "The fill box is the container: 30 x 30 mm holds 225 spheres of 2 mm per layer on a "
            "touching lattice, so 3000 spheres need ~14 layers (~27 mm; more with lattice "
            "jitter); 90 mm of height leaves ample room.",
        ),
        (
            "/World/Materials/glass_soft",
            "warpscrew:youngsModulus",
            "E = 5 MPa: a deliberately soft 'glass' so the Rayleigh time step is large and the "
            "test is fast (DEM practice: softened particles).",
        ),
    ]
    return b.build(), docs


def drop() -> tuple[Scene, Docs]:
    """The contract example: one glass sphere dropped on a glass plane."""
    b = SceneBuilder(gravity=(0.0, 0.0, -9.81), name="drop")
    b.description = (
        "One glass sphere (R = 10 mm, E = 48 GPa, nu = 0.2, rho = 2800 kg/m^3; e = 0.9, "
        "mu = 0.3) dropped from 0.1 m onto a plane of the same glass."
    )
    b.duration = 0.3
    b.add_material("glass", youngs_modulus=4.8e10, poisson_ratio=0.2, density=2800.0)
    b.set_interaction("glass", "glass", restitution=0.9, friction=0.3)
    b.add_sphere(position=(0.0, 0.0, 0.1), radius=0.01, material="glass")
    b.add_plane(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material="glass", name="floor")
    docs: Docs = [
        (
            "/World/PhysicsScene",
            "warpscrew:duration",
            "0.3 s: the fall of 0.09 m takes sqrt(2 * 0.09 / 9.81) = 0.135 s, so the run shows "
            "the impact and most of the first rebound (apex 0.9^2 * 0.09 m after another 0.12 s).",
        ),
    ]
    return b.build(), docs


SCENES = {"flexible_screw": flexible_screw, "settling_bed": settling_bed, "drop": drop}


def write(name: str, folder: Path = HERE) -> Path:
    """Build scene ``name``, save it to ``folder/<name>.usda`` and add the justifications."""
    from pxr import Sdf

    scene, docs = SCENES[name]()
    path = folder / f"{name}.usda"
    scene.save(str(path))
    layer = Sdf.Layer.FindOrOpen(str(path))
    layer.Reload(force=True)
    for prim_path, attr, doc in docs:
        spec_path = Sdf.Path(prim_path)
        if attr is not None:
            spec_path = spec_path.AppendProperty(attr)
        spec = layer.GetObjectAtPath(spec_path)
        if spec is None:
            raise KeyError(f"{name}: no spec at {spec_path} to document")
        spec.documentation = doc
    layer.Save()
    return path


def main(argv: list[str] | None = None) -> int:
    names = (argv if argv else None) or list(SCENES)
    for name in names:
        print(write(name))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
