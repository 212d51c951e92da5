"""Scenes survive save -> load exactly (float64), in .usda, .usd and .usdc; stage units convert."""

from __future__ import annotations

import math
import string

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import warpscrew as ws
from warpscrew.usd_io import load_scene, save_scene

FORMATS = ("usda", "usd", "usdc")


def full_scene() -> ws.Scene:
    """Every entity kind, with awkward floats (not representable in float32) and names."""
    b = ws.SceneBuilder(gravity=(0.1, -0.2, -9.80665), name="every entity ä")
    b.description = 'line one\nline "two" with ünïcode and \\backslash'
    b.duration = 0.123456789012345
    b.add_material("glass", youngs_modulus=4.8e10, poisson_ratio=0.2, density=2800.0)
    b.add_material(
        "nylon 66/x".replace("/", "-"),
        youngs_modulus=3.2e9,
        poisson_ratio=0.28,
        density=1130.000000000001,
    )
    b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=-0.1, density=1400.0)
    mats = ["glass", "nylon 66-x", "pvc"]
    for i, a in enumerate(mats):
        for c in mats[i:]:
            b.set_interaction(
                a, c, restitution=0.1 + 0.1 * len(a + c) % 0.9, friction=0.7, rolling_friction=0.01
            )
    rng = np.random.default_rng(3)
    b.add_spheres(
        positions=rng.normal(size=(5, 3)),
        radii=rng.uniform(1e-3, 2e-3, 5),
        material="glass",
        velocities=rng.normal(size=(5, 3)),
        angular_velocities=rng.normal(size=(5, 3)),
    )
    b.add_sphere(
        position=(0.1, 0.2, 0.3),
        radius=0.1,
        material="pvc",
        velocity=(1e-300, 0, 0),
        angular_velocity=(0.0, 0.0, 1.0 / 3.0),
    )
    b.add_sphere(position=(1 / 3, 0, 0), radius=1 / 7, material="glass")
    b.add_box(lo=(-0.1, -0.1, 0.0), hi=(0.1, 0.1, 0.5), material="pvc", top=True)
    b.add_plane(point=(0.0, 0.0, -1.0), normal=(0.0, 0.0, -2.0), material="glass", name="down")
    b.add_plane(point=(1.0, 2.0, 3.0), normal=(1.0, 1.0, 1.0), material="glass", name="a/b 'c'")
    b.add_tube(
        origin=(0.1, 0.2, 0.3), axis=(0.0, 0.0, 3.0), radius=0.035, length=0.15, material="pvc"
    )
    b.add_tube(
        origin=(0.0, 0.0, 0.0),
        axis=(1.0, 0.0, 0.0),
        radius=0.01,
        length=0.2,
        material="pvc",
        name="horizontal",
    )
    b.add_shaft(
        origin=(0.0, 0.0, 0.0),
        axis=(0.0, 0.0, -1.0),
        radius=0.01,
        length=0.15,
        material="nylon 66-x",
        rpm=400.0,
    )
    b.add_shaft(
        origin=(0.0, 0.0, 0.0),
        axis=(0.3, 0.4, 0.5),
        radius=0.02,
        length=0.1,
        material="nylon 66-x",
        angular_velocity=-1.0 / 3.0,
        name="tilted",
    )
    b.add_fibre(
        (0.01, 0.0, 0.05),
        (1.0, 0.0, 0.0),
        0.026,
        0.001,
        "nylon 66-x",
        segments=12,
        damping=0.1,
        carrier="shaft0",
    )
    b.add_fibre(
        (0.0, 0.01, 0.05),
        (0.0, 1.0, 0.1),
        0.026,
        0.0015,
        "nylon 66-x",
        clamped=False,
        carrier="screw",
    )
    b.add_fibre((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), 0.01, 0.0005, "nylon 66-x")
    b.add_screw(
        tube_diameter=0.06,
        rpm=-250.5,
        pitch=0.0123,
        starts=2,
        handedness="left",
        blade="rigid",
        inclination_deg=30.0,
        origin=(0.1, 0.2, 0.3),
        ramp_time=0.25,
        tube_material="pvc",
        shaft_material="nylon 66-x",
        fibre_material="nylon 66-x",
    )
    b.add_fill(
        count=100,
        radius=0.0015,
        material="glass",
        region="screw",
        seed=7,
        radius_distribution="normal",
        radius_spread=0.0002,
    )
    b.add_fill(
        count=0,
        radius=0.001,
        material="pvc",
        box_lo=(-0.1, -0.1, 0.0),
        box_hi=(0.1, 0.1, 0.2),
        radius_distribution="uniform",
        radius_spread=1e-4,
    )
    b.set_time_step(dt=1.0e-6 / 3.0, rayleigh_fraction=0.15, max_impact_speed=2.5, force=True)
    b.set_settings(
        tangential_model="coulomb",
        rolling_model="none",
        precision="float64",
        neighbour_skin=0.25,
        rebuild_interval=10,
        contacts_per_particle=24,
        neighbour_layout="slot_major",
        youngs_softening=100.0,
        fibre_treatment="quasi_static",
        fibre_substeps=4,
        fibre_step_safety=0.7,
        fibre_axial_stiffness_scale=0.01,
        fibre_fibre_contact=True,
        fibre_kernel="per_fibre",
        fibre_list_skin=2.5,
        cuda_graphs=False,
        coarse_graining=2.5,
        particle_sort="morton",
        particle_sort_interval=250,
    )
    b.set_output(every_time=0.001, every_steps=50, flow_plane=0.75, speed_bins=40, speed_max=2.0)
    return b.build()


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_entity_round_trips_exactly(tmp_path, fmt):
    scene = full_scene()
    path = tmp_path / f"scene.{fmt}"
    scene.save(str(path))
    back = load_scene(str(path))
    # exact: Scene.__eq__ compares every field, arrays with np.array_equal (float64)
    assert back == scene
    assert back.content_hash() == scene.content_hash()
    if fmt == "usda":
        assert path.read_text().startswith("#usda 1.0")
    else:  # .usd defaults to the binary crate format
        assert path.read_bytes()[:8] == b"PXR-USDC"


def test_empty_scene_round_trips(tmp_path):
    scene = ws.SceneBuilder(gravity=(0.0, 0.0, 0.0), name="empty").build()
    save_scene(scene, tmp_path / "e.usda")
    assert load_scene(tmp_path / "e.usda") == scene


def test_save_overwrites_and_reload_sees_new_content(tmp_path):
    path = tmp_path / "s.usda"
    a = full_scene()
    a.save(str(path))
    assert load_scene(str(path)) == a
    b = a.with_overrides({"duration": 2.0})
    b.save(str(path))
    assert load_scene(str(path)) == b  # not a stale cached layer


def test_overrides_argument(tmp_path):
    path = tmp_path / "s.usdc"
    full_scene().save(str(path))
    s = load_scene(str(path), overrides={"screw.rpm": "600", "materials.glass.density": 2500})
    assert s.screw.rpm == 600.0 and s.material("glass").density == 2500.0


# --------------------------------------------------------------------------------------------
# randomised scenes
# --------------------------------------------------------------------------------------------

names = st.text(
    alphabet=string.ascii_letters + string.digits + " _-.äé'\"", min_size=1, max_size=12
).filter(lambda s: "/" not in s)
coord = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
vec = st.tuples(coord, coord, coord)
direction = vec.filter(lambda v: math.sqrt(sum(x * x for x in v)) > 1e-3)
pos = st.floats(1e-6, 1e3, allow_nan=False)
frac = st.floats(0.0, 1.0, allow_nan=False)


@st.composite
def random_scene(draw) -> ws.Scene:
    mat_names = draw(st.lists(names, min_size=1, max_size=4, unique=True))
    b = ws.SceneBuilder(gravity=draw(vec), name=draw(names))
    b.description = draw(
        st.text(max_size=40, alphabet=st.characters(blacklist_categories=("Cs", "Cc")))
    )
    b.duration = draw(pos)
    for m in mat_names:
        b.add_material(
            m,
            youngs_modulus=draw(st.floats(1e3, 1e12)),
            poisson_ratio=draw(st.floats(-0.99, 0.49)),
            density=draw(pos),
        )
    for i, a in enumerate(mat_names):
        for c in mat_names[i:]:
            b.set_interaction(
                a,
                c,
                restitution=draw(st.floats(0.005, 1.0)),
                friction=draw(st.floats(0, 2)),
                rolling_friction=draw(st.floats(0, 1)),
            )
    mat = st.sampled_from(mat_names)
    for _ in range(draw(st.integers(0, 6))):
        b.add_sphere(
            position=draw(vec),
            radius=draw(pos),
            material=draw(mat),
            velocity=draw(vec),
            angular_velocity=draw(vec),
        )
    for _ in range(draw(st.integers(0, 3))):
        b.add_plane(point=draw(vec), normal=draw(direction), material=draw(mat))
    for _ in range(draw(st.integers(0, 2))):
        b.add_tube(
            origin=draw(vec),
            axis=draw(direction),
            radius=draw(pos),
            length=draw(pos),
            material=draw(mat),
        )
    n_shafts = draw(st.integers(0, 2))
    for _ in range(n_shafts):
        b.add_shaft(
            origin=draw(vec),
            axis=draw(direction),
            radius=draw(pos),
            length=draw(pos),
            material=draw(mat),
            angular_velocity=draw(st.floats(-1e4, 1e4)),
        )
    has_screw = draw(st.booleans())
    if has_screw:
        D = draw(st.floats(0.01, 1.0))
        dz = D * draw(st.floats(0.05, 0.9))
        screw = dict(
            tube_diameter=D,
            shaft_diameter=dz,
            length=draw(pos),
            spiral_angle_deg=draw(st.floats(0.1, 89.9)),
            pitch=draw(st.none() | pos),
            starts=draw(st.integers(1, 4)),
            handedness=draw(st.sampled_from(["right", "left"])),
            blade=draw(st.sampled_from(["fibre", "rigid"])),
            fibre_diameter=draw(pos),
            fibre_length=draw(pos),
            fibre_gap=draw(pos),
            fibre_segments=draw(st.integers(1, 20)),
            fibre_damping=draw(frac),
            blade_thickness=draw(pos),
            rigid_clearance=0.5 * (D - dz) * draw(st.floats(0.0, 0.99)),
            rpm=draw(st.floats(-2000, 2000)),
            ramp_time=draw(st.floats(0, 10)),
            inclination_deg=draw(st.floats(0, 90)),
            origin=draw(vec),
            tube_material=draw(mat),
            shaft_material=draw(mat),
            fibre_material=draw(mat),
        )
        # starts whose flights would touch (pitch / starts within one blade) are refused by
        # the validation: keep the most that fit, as a user would
        blade = screw["fibre_diameter"] if screw["blade"] == "fibre" else screw["blade_thickness"]
        pitch = screw["pitch"] or math.pi * D * math.tan(math.radians(screw["spiral_angle_deg"]))
        assume(pitch > blade)
        screw["starts"] = min(screw["starts"], max(1, math.ceil(pitch / blade) - 1))
        b.add_screw(**screw)
    carriers = [None] + [f"shaft{i}" for i in range(n_shafts)] + (["screw"] if has_screw else [])
    for _ in range(draw(st.integers(0, 3))):
        b.add_fibre(
            draw(vec),
            draw(direction),
            draw(pos),
            draw(pos),
            draw(mat),
            segments=draw(st.integers(1, 30)),
            damping=draw(frac),
            clamped=draw(st.booleans()),
            carrier=draw(st.sampled_from(carriers)),
        )
    for _ in range(draw(st.integers(0, 2))):
        r = draw(st.floats(1e-5, 1e-2))
        lo = draw(vec)
        hi = tuple(x + 2.5 * r + draw(st.floats(0, 1)) for x in lo)
        dist = draw(st.sampled_from(["mono", "uniform", "normal"]))
        b.add_fill(
            count=draw(st.integers(0, 10**6)),
            radius=r,
            material=draw(mat),
            region=draw(st.sampled_from(["box", "screw"] if has_screw else ["box"])),
            box_lo=lo,
            box_hi=hi,
            radius_distribution=dist,
            radius_spread=r * draw(st.floats(0, 0.49)),
            seed=draw(st.integers(0, 2**31)),
        )
    b.set_time_step(
        dt=draw(st.none() | pos),
        rayleigh_fraction=draw(st.floats(1e-3, 1.0)),
        max_impact_speed=draw(st.none() | pos),
        force=draw(st.booleans()),
    )
    b.set_settings(
        tangential_model=draw(st.sampled_from(["mindlin", "coulomb"])),
        neighbour_skin=draw(st.floats(0, 2)),
        contacts_per_particle=draw(st.integers(1, 64)),
        fibre_axial_stiffness_scale=draw(st.floats(1e-3, 1.0)),
        fibre_fibre_contact=draw(st.booleans()),
        fibre_kernel=draw(
            st.sampled_from(["auto", "per_fibre", "per_node", "per_block", "per_warp"])
        ),
        cuda_graphs=draw(st.booleans()),
        fibre_list_skin=draw(st.floats(0.0, 10.0)),
        fibre_candidate_search=draw(st.sampled_from(["auto", "grid", "all_segments"])),
        neighbour_layout=draw(st.sampled_from(["auto", "particle_major", "slot_major"])),
        coarse_graining=draw(st.floats(1.0, 100.0)),
        particle_sort=draw(st.sampled_from(["auto", "off", "cells", "morton"])),
        particle_sort_interval=draw(st.integers(1, 10**6)),
    )
    b.set_output(
        every_time=draw(pos),
        every_steps=draw(st.integers(0, 1000)),
        flow_plane=draw(frac),
        speed_bins=draw(st.integers(1, 100)),
        speed_max=draw(pos),
    )
    return b.build()


@settings(
    max_examples=50,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(scene=random_scene(), fmt=st.sampled_from(FORMATS))
def test_random_scenes_round_trip_exactly(tmp_path, scene, fmt):
    path = tmp_path / f"r.{fmt}"
    save_scene(scene, path)
    assert load_scene(path) == scene


# --------------------------------------------------------------------------------------------
# units: a scene authored in millimetres and tonnes loads to the same SI scene
# --------------------------------------------------------------------------------------------

MM_SCENE = """#usda 1.0
(
    defaultPrim = "World"
    metersPerUnit = 0.001
    kilogramsPerUnit = 1000
    upAxis = "Z"
)
def Xform "World"
{
    custom string warpscrew:name = "units"
    def PhysicsScene "PhysicsScene"
    {
        custom vector3d warpscrew:gravity = (0, 0, -9810)
        custom double warpscrew:duration = 0.5
        custom double warpscrew:timeStep:maxImpactSpeed = 2500
        custom double warpscrew:output:speedMax = 1500
    }
    def Scope "Materials"
    {
        def Material "starch" (prepend apiSchemas = ["PhysicsMaterialAPI"])
        {
            custom double warpscrew:density = 1.5e-9
            custom double warpscrew:youngsModulus = 20
            custom double warpscrew:poissonRatio = 0.25
        }
        def Material "pvc" (prepend apiSchemas = ["PhysicsMaterialAPI"])
        {
            float physics:density = 1.4e-9
            custom double warpscrew:density = 1.4e-9
            custom double warpscrew:youngsModulus = 3
            custom double warpscrew:poissonRatio = 0.35
        }
    }
    def Scope "Interactions"
    {
        def Scope "a"
        {
            custom rel warpscrew:materialA = </World/Materials/starch>
            custom rel warpscrew:materialB = </World/Materials/starch>
            custom double warpscrew:restitution = 0.1
            custom double warpscrew:friction = 0.7
            custom double warpscrew:rollingFriction = 0.01
        }
        def Scope "b"
        {
            custom rel warpscrew:materialA = </World/Materials/starch>
            custom rel warpscrew:materialB = </World/Materials/pvc>
            custom double warpscrew:restitution = 0.3
            custom double warpscrew:friction = 0.5
            custom double warpscrew:rollingFriction = 0.01
        }
        def Scope "c"
        {
            custom rel warpscrew:materialA = </World/Materials/pvc>
            custom rel warpscrew:materialB = </World/Materials/pvc>
            custom double warpscrew:restitution = 0.5
            custom double warpscrew:friction = 0.3
        }
    }
    def Scope "Spheres"
    {
        def Points "s" (prepend apiSchemas = ["MaterialBindingAPI"])
        {
            rel material:binding:physics = </World/Materials/starch>
            custom point3d[] warpscrew:positions = [(1.5, 2.5, 30.1), (-7, 0, 12.25)]
            custom double[] warpscrew:radii = [1.5, 0.7]
            custom vector3d[] warpscrew:velocities = [(100, 0, -250), (0, 3.3, 0)]
            custom vector3d[] warpscrew:angularVelocities = [(0, 0, 41.8879), (1, 2, 3)]
        }
    }
    def Scope "Planes"
    {
        def Plane "floor" (prepend apiSchemas = ["MaterialBindingAPI"])
        {
            rel material:binding:physics = </World/Materials/pvc>
            custom point3d warpscrew:point = (0, 0, -5)
            custom vector3d warpscrew:normal = (0, 0, 1)
        }
    }
    def Scope "Tubes"
    {
        def Cylinder "tube" (prepend apiSchemas = ["MaterialBindingAPI"])
        {
            rel material:binding:physics = </World/Materials/pvc>
            double radius = 35
            double height = 150
            custom point3d warpscrew:origin = (0, 0, 0)
            custom vector3d warpscrew:axis = (0, 0, 1)
        }
    }
    def Scope "Shafts"
    {
        def Cylinder "shaft" (prepend apiSchemas = ["MaterialBindingAPI", "PhysicsRigidBodyAPI"])
        {
            rel material:binding:physics = </World/Materials/pvc>
            double radius = 10
            double height = 150
            vector3f physics:angularVelocity = (0, 0, 2400)
            custom point3d warpscrew:origin = (0, 0, 0)
            custom vector3d warpscrew:axis = (0, 0, 1)
        }
    }
    def Scope "Fibres"
    {
        def BasisCurves "f" (prepend apiSchemas = ["MaterialBindingAPI"])
        {
            rel material:binding:physics = </World/Materials/pvc>
            custom point3d warpscrew:root = (10, 0, 75)
            custom vector3d warpscrew:direction = (1, 0, 0)
            custom double warpscrew:length = 26
            custom double warpscrew:diameter = 1
            custom rel warpscrew:carrier = </World/Shafts/shaft>
        }
    }
    def Scope "Fills"
    {
        def Scope "fill"
        {
            custom rel warpscrew:material = </World/Materials/starch>
            custom int warpscrew:count = 10000
            custom double warpscrew:radius = 1.5
            custom token warpscrew:region = "screw"
            custom double warpscrew:radiusSpread = 0.25
            custom token warpscrew:radiusDistribution = "uniform"
            custom int warpscrew:seed = 1
        }
    }
    def Xform "Screw"
    {
        custom rel warpscrew:tubeMaterial = </World/Materials/pvc>
        custom rel warpscrew:shaftMaterial = </World/Materials/pvc>
        custom rel warpscrew:fibreMaterial = </World/Materials/pvc>
        custom double warpscrew:tubeDiameter = 70
        custom double warpscrew:shaftDiameter = 20
        custom double warpscrew:length = 150
        custom double warpscrew:pitch = 80.04
        custom double warpscrew:fibreDiameter = 1
        custom double warpscrew:fibreGap = 1
        custom double warpscrew:fibreLength = 26
        custom double warpscrew:bladeThickness = 2
        custom double warpscrew:rigidClearance = 1
        custom point3d warpscrew:origin = (0, 0, -3)
    }
}
"""


def si_scene() -> ws.Scene:
    """MM_SCENE written in SI by hand: m, kg/m^3, Pa, m/s, rad/s (tonne-mm-s stresses are MPa)."""
    b = ws.SceneBuilder(gravity=(0.0, 0.0, -9.81), name="units")
    b.duration = 0.5
    b.add_material("starch", youngs_modulus=2e7, poisson_ratio=0.25, density=1500.0)
    b.add_material("pvc", youngs_modulus=3e6, poisson_ratio=0.35, density=1400.0)
    b.set_interaction("starch", "starch", restitution=0.1, friction=0.7, rolling_friction=0.01)
    b.set_interaction("starch", "pvc", restitution=0.3, friction=0.5, rolling_friction=0.01)
    b.set_interaction("pvc", "pvc", restitution=0.5, friction=0.3)
    b.add_sphere(
        position=(0.0015, 0.0025, 0.0301),
        radius=0.0015,
        material="starch",
        velocity=(0.1, 0.0, -0.25),
        angular_velocity=(0.0, 0.0, 41.8879),
    )
    b.add_sphere(
        position=(-0.007, 0.0, 0.01225),
        radius=0.0007,
        material="starch",
        velocity=(0.0, 0.0033, 0.0),
        angular_velocity=(1.0, 2.0, 3.0),
    )
    b.add_plane(point=(0.0, 0.0, -0.005), normal=(0.0, 0.0, 1.0), material="pvc", name="floor")
    b.add_tube(
        origin=(0.0, 0.0, 0.0),
        axis=(0, 0, 1),
        radius=0.035,
        length=0.15,
        material="pvc",
        name="tube",
    )
    # 2400 deg/s (exact in float32) = 40 pi / 3 rad/s
    b.add_shaft(
        origin=(0.0, 0.0, 0.0),
        axis=(0, 0, 1),
        radius=0.01,
        length=0.15,
        material="pvc",
        angular_velocity=math.radians(2400.0),
        name="shaft",
    )
    b.add_fibre((0.01, 0.0, 0.075), (1.0, 0.0, 0.0), 0.026, 0.001, "pvc", carrier="shaft")
    b.add_fill(
        count=10000,
        radius=0.0015,
        material="starch",
        region="screw",
        radius_distribution="uniform",
        radius_spread=0.00025,
        seed=1,
    )
    b.add_screw(
        pitch=0.08004,
        origin=(0.0, 0.0, -0.003),
        tube_material="pvc",
        shaft_material="pvc",
        fibre_material="pvc",
    )
    b.set_time_step(max_impact_speed=2.5)
    b.set_output(speed_max=1.5)
    return b.build()


def test_millimetre_tonne_scene_loads_to_the_same_si_scene(tmp_path):
    (tmp_path / "mm.usda").write_text(MM_SCENE)
    si = si_scene()
    save_scene(si, tmp_path / "m.usda")
    in_m = load_scene(tmp_path / "m.usda")
    in_mm = load_scene(tmp_path / "mm.usda")
    # decimal conversion: 70 mm loads as the double nearest 0.07 m, so equality is exact
    assert in_mm == in_m == si
    assert in_mm.material("starch").density == 1500.0  # 1.5e-9 t/mm^3 = 1500 kg/m^3
    assert in_mm.material("starch").youngs_modulus == 2e7  # 20 t/(mm s^2) = 20 MPa
    assert in_mm.gravity == (0.0, 0.0, -9.81)  # 9810 mm/s^2


def test_schema_only_attributes_load(tmp_path):
    """A hand-written file may give only USD's own (single-precision) attributes."""
    text = MM_SCENE.replace(
        "custom point3d[] warpscrew:positions = [(1.5, 2.5, 30.1), (-7, 0, 12.25)]",
        "point3f[] points = [(1.5, 2.5, 30.5), (-7, 0, 12.25)]",
    ).replace("custom double[] warpscrew:radii = [1.5, 0.7]", "float[] widths = [3, 1.5]")
    text = text.replace("custom double warpscrew:density = 1.4e-9\n", "")
    (tmp_path / "s.usda").write_text(text)
    s = load_scene(tmp_path / "s.usda")
    # float32 literals that are exact binary fractions: 30.5 mm, widths 3 mm and 1.5 mm
    assert s.spheres.position[0, 2] == 0.0305 and s.spheres.radius.tolist() == [0.0015, 0.00075]
    # physics:density = 1.4e-9 t/mm^3 in float32 -> 1400 kg/m^3 within float32 precision
    assert s.material("pvc").density == pytest.approx(1400.0, rel=1e-7)


@pytest.mark.parametrize("feed", ["closed", "open"])
def test_screw_feed_keys_round_trip(feed, tmp_path):
    """The feed kind and every open-feed key survive save -> load (an open conveyor must not
    come back as a periodic section)."""
    over = {"screw.feed": feed}
    if feed == "open":
        over.update(
            {
                "screw.feed_rate": 0.2,
                "screw.feed_material": "starch",
                "screw.feed_radius": 0.0015,
                "screw.feed_radius_distribution": "normal",
                "screw.feed_radius_spread": 1e-4,
                "screw.feed_seed": 3,
                "screw.feed_capacity": 20000,
                "screw.feed_inlet_length": 0.02,
                "screw.feed_interval": 0.004,
                "screw.feed_fill_level": 0.3,
            }
        )
    scene = load_scene("flexible_screw").with_overrides(over)
    save_scene(scene, tmp_path / "feed.usda")
    back = load_scene(tmp_path / "feed.usda")
    assert back.screw.feed == feed
    assert back == scene
