"""Scenes as USD files (``.usda`` text, ``.usdc`` binary, ``.usd`` either).

The schema is documented in ``scenes/README.md``. In short: the stage's default prim (``/World``)
holds fixed child scopes (``Materials``, ``Interactions``, ``Spheres``, ``Planes``, ``Tubes``,
``Shafts``, ``Fibres``, ``Fills``), an optional ``Screw`` and a ``PhysicsScene``. Geometry uses
USD's own schemas (``UsdGeom.Points``, ``Plane``, ``Cylinder``, ``BasisCurves``; ``UsdPhysics``
materials, rigid-body angular velocity, stage ``metersPerUnit`` / ``kilogramsPerUnit``) so that
usdview and other tools show the scene. What USD has no schema for lives in one namespace,
``warpscrew:``, as double-precision attributes, so every float64 survives save -> load exactly.

Where a USD schema attribute is single precision (``physics:density``, ``points``, ``widths``,
``physics:angularVelocity``, gravity, xforms used for display) the exact value is also written as
a ``warpscrew:`` double; on load the double wins, and the schema value, when authored, must agree
with it to single precision (else :class:`SceneError`: someone edited one and not the other). A
hand-written file may give only the schema attribute.

Units: every dimensional value is authored in the stage's units (length ``metersPerUnit`` m,
mass ``kilogramsPerUnit`` kg, time always seconds) and converted to SI on load with decimal
arithmetic, so ``70`` mm loads as exactly the double nearest 0.07 m. Angles ending ``Deg`` and
``rpm`` are not scaled; directions (normals, axes) are not scaled.

Safety: nothing read from a file is evaluated; only typed attributes are read. Sublayers,
references, payloads and value clips pointing outside the scene file's folder are refused before
the stage is composed, unless ``allow_external=True``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.resources
import math
import os
import re
import sys
from decimal import Decimal, localcontext
from pathlib import Path
from typing import Any

import numpy as np

from .errors import SceneError, WarpscrewError
from .scene import (
    Bonding,
    Fibre,
    Interaction,
    Material,
    MeshWall,
    Output,
    ParticleFill,
    Plane,
    Scene,
    ScrewDesign,
    Settings,
    Shaft,
    Spheres,
    TimeStep,
    Tube,
)

NS = "warpscrew:"
SCHEMA_VERSION = 1
SUFFIXES = (".usda", ".usd", ".usdc")

# dimensions as exponents of (length, mass); time is always seconds
_ONE = (0, 0)
_LEN = (1, 0)  # m, m/s, m/s^2: only the length unit differs between stages
_DENSITY = (-3, 1)  # kg/m^3
_STRESS = (-1, 1)  # Pa = kg/(m s^2)
_MASS_RATE = (0, 1)  # kg/s
_SURFACE_ENERGY = (0, 1)  # J/m^2 = kg/s^2
_STIFFNESS_PER_AREA = (-2, 1)  # N/m^3 = kg/(m^2 s^2)

# (dataclass field, attribute name without namespace, USD type, dimension). USD types:
# "double", "double?" (optional: absent = None), "int", "bool", "token", "token?" (optional),
# "point3d", "double|off" (absent = the default, ``<name>Off = true`` = None).
_FieldSpec = tuple[str, str, str, tuple[int, int]]

_MATERIAL_FIELDS: tuple[_FieldSpec, ...] = (
    ("youngs_modulus", "youngsModulus", "double", _STRESS),
    ("poisson_ratio", "poissonRatio", "double", _ONE),
)
_INTERACTION_FIELDS: tuple[_FieldSpec, ...] = (
    ("restitution", "restitution", "double", _ONE),
    ("friction", "friction", "double", _ONE),
    ("rolling_friction", "rollingFriction", "double", _ONE),
)
# written only where non-zero, so scenes without cohesion keep their files
_INTERACTION_COHESION: tuple[_FieldSpec, ...] = (
    ("cohesion_energy", "cohesionEnergy", "double", _SURFACE_ENERGY),
)
_BONDING_FIELDS: tuple[_FieldSpec, ...] = (
    ("normal_stiffness_per_area", "normalStiffnessPerArea", "double", _STIFFNESS_PER_AREA),
    ("shear_stiffness_per_area", "shearStiffnessPerArea", "double", _STIFFNESS_PER_AREA),
    ("normal_strength", "normalStrength", "double", _STRESS),
    ("shear_strength", "shearStrength", "double", _STRESS),
    ("radius_ratio", "radiusRatio", "double", _ONE),
    ("formation_time", "formationTime", "double", _ONE),
)
_SCREW_FIELDS: tuple[_FieldSpec, ...] = (
    ("tube_diameter", "tubeDiameter", "double", _LEN),
    ("shaft_diameter", "shaftDiameter", "double", _LEN),
    ("length", "length", "double", _LEN),
    ("spiral_angle_deg", "spiralAngleDeg", "double", _ONE),
    ("pitch", "pitch", "double?", _LEN),
    ("starts", "starts", "int", _ONE),
    ("handedness", "handedness", "token", _ONE),
    ("blade", "blade", "token", _ONE),
    ("fibre_diameter", "fibreDiameter", "double", _LEN),
    ("fibre_length", "fibreLength", "double", _LEN),
    ("fibre_gap", "fibreGap", "double", _LEN),
    ("fibre_segments", "fibreSegments", "int", _ONE),
    ("fibre_damping", "fibreDamping", "double", _ONE),
    ("blade_thickness", "bladeThickness", "double", _LEN),
    ("rigid_clearance", "rigidClearance", "double", _LEN),
    ("rpm", "rpm", "double", _ONE),
    ("ramp_time", "rampTime", "double", _ONE),
    ("start_time", "startTime", "double", _ONE),
    ("inclination_deg", "inclinationDeg", "double", _ONE),
    ("origin", "origin", "point3d", _LEN),
    ("feed", "feed", "token", _ONE),
    ("feed_rate", "feedRate", "double", _MASS_RATE),
    ("feed_fill_level", "feedFillLevel", "double", _ONE),
    ("feed_capacity", "feedCapacity", "int", _ONE),
    ("feed_interval", "feedInterval", "double", _ONE),
    ("feed_inlet_length", "feedInletLength", "double?", _LEN),
    ("feed_material", "feedMaterial", "token?", _ONE),
    ("feed_radius", "feedRadius", "double", _LEN),
    ("feed_radius_distribution", "feedRadiusDistribution", "token", _ONE),
    ("feed_radius_spread", "feedRadiusSpread", "double", _LEN),
    ("feed_seed", "feedSeed", "int", _ONE),
)
_SCREW_MATERIALS = (
    ("tube_material", "tubeMaterial"),
    ("shaft_material", "shaftMaterial"),
    ("fibre_material", "fibreMaterial"),
)
_FILL_FIELDS: tuple[_FieldSpec, ...] = (
    ("count", "count", "int", _ONE),
    ("radius", "radius", "double", _LEN),
    ("region", "region", "token", _ONE),
    ("box_lo", "boxLo", "point3d", _LEN),
    ("box_hi", "boxHi", "point3d", _LEN),
    ("radius_distribution", "radiusDistribution", "token", _ONE),
    ("radius_spread", "radiusSpread", "double", _LEN),
    ("seed", "seed", "int", _ONE),
)
_TIME_STEP_FIELDS: tuple[_FieldSpec, ...] = (
    ("dt", "timeStep:dt", "double?", _ONE),
    ("rayleigh_fraction", "timeStep:rayleighFraction", "double", _ONE),
    ("max_impact_speed", "timeStep:maxImpactSpeed", "double?", _LEN),
    ("force", "timeStep:force", "bool", _ONE),
    ("restitution_tolerance", "timeStep:restitutionTolerance", "double|off", _ONE),
)
_SETTINGS_FIELDS: tuple[_FieldSpec, ...] = (
    ("tangential_model", "settings:tangentialModel", "token", _ONE),
    ("rolling_model", "settings:rollingModel", "token", _ONE),
    ("precision", "settings:precision", "token", _ONE),
    ("neighbour_skin", "settings:neighbourSkin", "double", _ONE),
    ("rebuild_interval", "settings:rebuildInterval", "int", _ONE),
    ("contacts_per_particle", "settings:contactsPerParticle", "int", _ONE),
    ("pair_list", "settings:pairList", "token", _ONE),
    ("pair_pass", "settings:pairPass", "token", _ONE),
    ("neighbour_layout", "settings:neighbourLayout", "token", _ONE),
    ("youngs_softening", "settings:youngsSoftening", "double", _ONE),
    ("fibre_treatment", "settings:fibreTreatment", "token", _ONE),
    ("fibre_substeps", "settings:fibreSubsteps", "int", _ONE),
    ("fibre_step_safety", "settings:fibreStepSafety", "double", _ONE),
    ("fibre_axial_stiffness_scale", "settings:fibreAxialStiffnessScale", "double", _ONE),
    ("fibre_fibre_contact", "settings:fibreFibreContact", "bool", _ONE),
    ("fibre_kernel", "settings:fibreKernel", "token", _ONE),
    ("fibre_list_skin", "settings:fibreListSkin", "double", _ONE),
    ("fibre_candidate_search", "settings:fibreCandidateSearch", "token", _ONE),
    ("cuda_graphs", "settings:cudaGraphs", "bool", _ONE),
    ("coarse_graining", "settings:coarseGraining", "double", _ONE),
    ("particle_sort", "settings:particleSort", "token", _ONE),
    ("particle_sort_interval", "settings:particleSortInterval", "int", _ONE),
)
# settings written only where they differ from their default (a diagnostic switch, so that
# the packaged scenes need not carry it), read like the others
_SETTINGS_OPTIONAL_FIELDS: tuple[_FieldSpec, ...] = (
    ("energy_ledger", "settings:energyLedger", "bool", _ONE),
)
_OUTPUT_FIELDS: tuple[_FieldSpec, ...] = (
    ("every_time", "output:everyTime", "double", _ONE),
    ("every_steps", "output:everySteps", "int", _ONE),
    ("flow_plane", "output:flowPlane", "double", _ONE),
    ("speed_bins", "output:speedBins", "int", _ONE),
    ("speed_max", "output:speedMax", "double", _LEN),
)

# relative single-precision agreement between a warpscrew: double and its USD float twin
_FLOAT_RTOL = 1e-6


def _pxr() -> Any:
    from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, UsdShade, Vt

    return Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, UsdShade, Vt


# ============================================================================================
# saving
# ============================================================================================


def save_scene(scene: Scene, path: str | os.PathLike[str]) -> None:
    """Write ``scene`` as USD; the format follows the suffix (``.usda`` text, ``.usdc`` and
    ``.usd`` binary crate). Always authored in metres and kilograms (metersPerUnit = 1,
    kilogramsPerUnit = 1, upAxis Z), so every float64 is written unchanged."""
    path = os.fspath(path)
    if Path(path).suffix.lower() not in SUFFIXES:
        raise SceneError("scene", "path", path, "a file name ending .usda, .usd or .usdc")
    scene.validate()
    stage = _build_stage(scene)  # keep the stage alive: Python holds only a weak layer handle
    try:
        ok = stage.GetRootLayer().Export(path)
    except Exception as exc:  # pxr raises Tf.ErrorException with a C++ backtrace
        raise SceneError("scene", "path", path, f"a writable file ({_first_line(exc)})") from None
    if not ok:
        raise SceneError("scene", "path", path, "a writable file")


def _first_line(exc: BaseException) -> str:
    """The message of a pxr error without its C++ location ("Error in ... : 'message'")."""
    for line in str(exc).strip().splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("Error in") and " : " in line:
            line = line.split(" : ", 1)[1].strip().strip("'")
        return line
    return type(exc).__name__


class _Names:
    """Unique valid prim names under one parent."""

    def __init__(self) -> None:
        self.used: set[str] = set()

    def __call__(self, wanted: str) -> str:
        from pxr import Tf

        base = Tf.MakeValidIdentifier(wanted) if wanted else "_"
        name, k = base, 1
        while name in self.used:
            name, k = f"{base}_{k}", k + 1
        self.used.add(name)
        return name


def _set(prim: Any, name: str, usd_type: str, value: Any) -> None:
    from pxr import Gf, Sdf

    if usd_type in ("double?", "token?"):
        if value is None:
            return
        usd_type = usd_type[:-1]
    if usd_type == "double|off":  # None (the check is off) is written as ``<name>Off = true``
        if value is None:
            _set(prim, name + "Off", "bool", True)
            return
        usd_type = "double"
    vtn = {
        "double": Sdf.ValueTypeNames.Double,
        "int": Sdf.ValueTypeNames.Int,
        "bool": Sdf.ValueTypeNames.Bool,
        "token": Sdf.ValueTypeNames.Token,
        "string": Sdf.ValueTypeNames.String,
        "double3": Sdf.ValueTypeNames.Double3,
        "vector3d": Sdf.ValueTypeNames.Vector3d,
        "point3d": Sdf.ValueTypeNames.Point3d,
    }[usd_type]
    if usd_type in ("double3", "vector3d", "point3d"):
        value = Gf.Vec3d(*(float(v) for v in value))
    elif usd_type == "double":
        value = float(value)
    elif usd_type == "int":
        value = int(value)
        if not -(2**31) <= value < 2**31:  # USD int is 32-bit; int64 for large seeds/counts
            if not -(2**63) <= value < 2**63:
                raise SceneError(f"prim <{prim.GetPath()}>", NS + name, value, "a 64-bit integer")
            vtn = Sdf.ValueTypeNames.Int64
    prim.CreateAttribute(NS + name, vtn, custom=True).Set(value)


def _set_fields(prim: Any, obj: Any, specs: tuple[_FieldSpec, ...]) -> None:
    for fld, attr, usd_type, _dim in specs:
        _set(prim, attr, usd_type, getattr(obj, fld))


def _unit(v: Any) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


def _place(prim: Any, center: np.ndarray, direction: np.ndarray) -> None:
    """Display transform: translate to ``center``, rotate local +Z onto ``direction``."""
    from pxr import Gf, UsdGeom

    xf = UsdGeom.Xformable(prim)
    xf.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*center.tolist()))
    xf.AddOrientOp(UsdGeom.XformOp.PrecisionDouble).Set(_quat_z_to(direction))


def _quat_z_to(u: np.ndarray) -> Any:
    """The shortest rotation taking +Z to the unit vector ``u``, as a Gf.Quatd.

    q ~ (1 + u_z, -u_y, u_x, 0); near u = -Z, 1 + u_z is computed as (u_x^2 + u_y^2)/(1 - u_z)
    to avoid cancellation (Gf.Rotation snaps directions within ~1e-4 of -Z to exactly -Z)."""
    from pxr import Gf

    ux, uy, uz = (float(x) for x in u)
    w = 1.0 + uz if uz >= 0.0 else (ux * ux + uy * uy) / (1.0 - uz)
    n = math.sqrt(w * w + ux * ux + uy * uy)
    if n < 1e-150:  # u == -Z (or within underflow of it): half a turn about x
        return Gf.Quatd(0.0, Gf.Vec3d(1.0, 0.0, 0.0))
    return Gf.Quatd(w / n, Gf.Vec3d(-uy / n, ux / n, 0.0))


def _bind(prim: Any, material_prim: Any) -> None:
    from pxr import UsdShade

    api = UsdShade.MaterialBindingAPI.Apply(prim)
    api.Bind(UsdShade.Material(material_prim), materialPurpose="physics")


def _display_size(scene: Scene) -> float:
    """A plane's drawn size [m] (planes are infinite; this is only what viewers show)."""
    pts = [np.zeros(3)]
    if len(scene.spheres):
        pts.append(np.abs(scene.spheres.position).max(axis=0))
    for w in (*scene.planes,):
        pts.append(np.abs(np.asarray(w.point)))
    for c in (*scene.tubes, *scene.shafts):
        pts.append(np.abs(np.asarray(c.origin)) + c.length)
    for f in scene.fills:
        pts.append(np.maximum(np.abs(np.asarray(f.box_lo)), np.abs(np.asarray(f.box_hi))))
    if scene.screw is not None:
        pts.append(np.abs(np.asarray(scene.screw.origin)) + scene.screw.length)
    size = 2.0 * float(np.max(pts))
    return size if math.isfinite(size) and size > 0 else 1.0


def _build_stage(scene: Scene) -> Any:
    Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, UsdShade, Vt = _pxr()
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    layer = stage.GetRootLayer()
    layer.documentation = scene.description or f"warpscrew scene {scene.name!r}"
    layer.customLayerData = {"warpscrew:schemaVersion": SCHEMA_VERSION}

    world = UsdGeom.Xform.Define(stage, "/World").GetPrim()
    stage.SetDefaultPrim(world)
    _set(world, "name", "string", scene.name)
    _set(world, "description", "string", scene.description)

    # physics scene: gravity, duration, time step, settings, output ---------------------------
    ps = UsdPhysics.Scene.Define(stage, "/World/PhysicsScene")
    g = np.asarray(scene.gravity, dtype=np.float64)
    gmag = float(np.linalg.norm(g))
    if gmag > 0.0:
        ps.CreateGravityDirectionAttr(Gf.Vec3f(*(g / gmag).tolist()))
    ps.CreateGravityMagnitudeAttr(gmag)
    psp = ps.GetPrim()
    _set(psp, "gravity", "vector3d", scene.gravity)
    _set(psp, "duration", "double", scene.duration)
    _set_fields(psp, scene.time_step, _TIME_STEP_FIELDS)
    _set_fields(psp, scene.settings, _SETTINGS_FIELDS)
    for fld, attr, usd_type, _dim in _SETTINGS_OPTIONAL_FIELDS:
        if getattr(scene.settings, fld) != getattr(Settings(), fld):
            _set(psp, attr, usd_type, getattr(scene.settings, fld))
    _set_fields(psp, scene.output, _OUTPUT_FIELDS)

    # materials ---------------------------------------------------------------------------
    UsdGeom.Scope.Define(stage, "/World/Materials")
    names = _Names()
    mat_prims: dict[str, Any] = {}
    for m in scene.materials:
        mp = UsdShade.Material.Define(stage, f"/World/Materials/{names(m.name)}").GetPrim()
        api = UsdPhysics.MaterialAPI.Apply(mp)
        api.CreateDensityAttr(float(m.density))  # float: for other tools; exact twin below
        _set(mp, "name", "string", m.name)
        _set(mp, "density", "double", m.density)
        _set_fields(mp, m, _MATERIAL_FIELDS)
        mat_prims[m.name] = mp

    UsdGeom.Scope.Define(stage, "/World/Interactions")
    names = _Names()
    for it in scene.interactions:
        ip = UsdGeom.Scope.Define(
            stage, f"/World/Interactions/{names(it.material_a + '__' + it.material_b)}"
        ).GetPrim()
        ip.CreateRelationship(NS + "materialA", custom=True).SetTargets(
            [mat_prims[it.material_a].GetPath()]
        )
        ip.CreateRelationship(NS + "materialB", custom=True).SetTargets(
            [mat_prims[it.material_b].GetPath()]
        )
        _set_fields(ip, it, _INTERACTION_FIELDS)
        if it.cohesion_energy != 0.0:
            _set_fields(ip, it, _INTERACTION_COHESION)
    if scene.bondings:  # parallel bonds (warpscrew/bonds.py); no scope without any
        UsdGeom.Scope.Define(stage, "/World/Bondings")
        names = _Names()
        for bd in scene.bondings:
            bp = UsdGeom.Scope.Define(
                stage, f"/World/Bondings/{names(bd.material_a + '__' + bd.material_b)}"
            ).GetPrim()
            bp.CreateRelationship(NS + "materialA", custom=True).SetTargets(
                [mat_prims[bd.material_a].GetPath()]
            )
            bp.CreateRelationship(NS + "materialB", custom=True).SetTargets(
                [mat_prims[bd.material_b].GetPath()]
            )
            _set_fields(bp, bd, _BONDING_FIELDS)

    # spheres: one Points prim per run of consecutive spheres of one material ---------------
    sph = scene.spheres
    if len(sph):
        UsdGeom.Scope.Define(stage, "/World/Spheres")
        mats = sph.material
        start = 0
        block = 0
        for i in range(1, len(sph) + 1):
            if i < len(sph) and mats[i] == mats[start]:
                continue
            sl = slice(start, i)
            pts = UsdGeom.Points.Define(stage, f"/World/Spheres/block{block}")
            pts.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(sph.position[sl].astype(np.float32)))
            pts.CreateWidthsAttr(Vt.FloatArray.FromNumpy((2.0 * sph.radius[sl]).astype(np.float32)))
            pp = pts.GetPrim()
            pp.CreateAttribute(NS + "positions", Sdf.ValueTypeNames.Point3dArray, custom=True).Set(
                Vt.Vec3dArray.FromNumpy(sph.position[sl])
            )
            pp.CreateAttribute(NS + "radii", Sdf.ValueTypeNames.DoubleArray, custom=True).Set(
                Vt.DoubleArray.FromNumpy(sph.radius[sl])
            )
            pp.CreateAttribute(
                NS + "velocities", Sdf.ValueTypeNames.Vector3dArray, custom=True
            ).Set(Vt.Vec3dArray.FromNumpy(sph.velocity[sl]))
            pp.CreateAttribute(
                NS + "angularVelocities", Sdf.ValueTypeNames.Vector3dArray, custom=True
            ).Set(Vt.Vec3dArray.FromNumpy(sph.angular_velocity[sl]))
            _bind(pp, mat_prims[mats[start]])
            start, block = i, block + 1

    # walls -------------------------------------------------------------------------------
    size = _display_size(scene)
    if scene.planes:
        UsdGeom.Scope.Define(stage, "/World/Planes")
    names = _Names()
    for p in scene.planes:
        plane = UsdGeom.Plane.Define(stage, f"/World/Planes/{names(p.name)}")
        plane.CreateAxisAttr(UsdGeom.Tokens.z)
        plane.CreateWidthAttr(size)
        plane.CreateLengthAttr(size)
        pp = plane.GetPrim()
        _place(pp, np.asarray(p.point, dtype=np.float64), _unit(p.normal))
        _set(pp, "name", "string", p.name)
        _set(pp, "point", "point3d", p.point)
        _set(pp, "normal", "vector3d", p.normal)
        _bind(pp, mat_prims[p.material])

    cyl_prims: dict[str, Any] = {}
    for scope, coll in (("Tubes", scene.tubes), ("Shafts", scene.shafts)):
        if coll:
            UsdGeom.Scope.Define(stage, f"/World/{scope}")
        names = _Names()
        for c in coll:
            cyl = UsdGeom.Cylinder.Define(stage, f"/World/{scope}/{names(c.name)}")
            cyl.CreateAxisAttr(UsdGeom.Tokens.z)
            cyl.CreateRadiusAttr(float(c.radius))
            cyl.CreateHeightAttr(float(c.length))
            cp = cyl.GetPrim()
            u = _unit(c.axis)
            _place(cp, np.asarray(c.origin, dtype=np.float64) + 0.5 * c.length * u, u)
            _set(cp, "name", "string", c.name)
            _set(cp, "origin", "point3d", c.origin)
            _set(cp, "axis", "vector3d", c.axis)
            _bind(cp, mat_prims[c.material])
            if isinstance(c, Shaft):
                rb = UsdPhysics.RigidBodyAPI.Apply(cp)
                rb.CreateKinematicEnabledAttr(True)
                rb.CreateAngularVelocityAttr(
                    Gf.Vec3f(*(u * math.degrees(c.angular_velocity)).tolist())
                )
                _set(cp, "angularVelocity", "double", c.angular_velocity)
                cyl_prims[c.name] = cp

    if scene.meshes:  # UsdGeom.Mesh; the float64 points twice (the schema's are float32)
        UsdGeom.Scope.Define(stage, "/World/Meshes")
    names = _Names()
    for m in scene.meshes:
        mesh = UsdGeom.Mesh.Define(stage, f"/World/Meshes/{names(m.name)}")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(m.vertices.astype(np.float32)))
        mesh.CreateFaceVertexCountsAttr(
            Vt.IntArray.FromNumpy(np.full(len(m.triangles), 3, np.int32))
        )
        mesh.CreateFaceVertexIndicesAttr(
            Vt.IntArray.FromNumpy(m.triangles.astype(np.int32).ravel())
        )
        mp = mesh.GetPrim()
        mp.CreateAttribute(NS + "points", Sdf.ValueTypeNames.Double3Array, custom=True).Set(
            Vt.Vec3dArray.FromNumpy(m.vertices)
        )
        _set(mp, "name", "string", m.name)
        _set(mp, "axisPoint", "point3d", m.axis_point)
        _set(mp, "axis", "vector3d", m.axis)
        _set(mp, "angularVelocity", "double", m.angular_velocity)
        _set(mp, "velocity", "vector3d", m.velocity)
        _set(mp, "startTime", "double", m.start_time)
        _set(mp, "closed", "bool", m.closed)
        _bind(mp, mat_prims[m.material])

    # fibres ------------------------------------------------------------------------------
    if scene.fibres:
        UsdGeom.Scope.Define(stage, "/World/Fibres")
    for i, f in enumerate(scene.fibres):
        crv = UsdGeom.BasisCurves.Define(stage, f"/World/Fibres/fibre{i}")
        crv.CreateTypeAttr(UsdGeom.Tokens.linear)
        crv.CreateCurveVertexCountsAttr([2])
        root = np.asarray(f.root, dtype=np.float64)
        tip = root + f.length * _unit(f.direction)
        crv.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.stack([root, tip]).astype(np.float32)))
        crv.CreateWidthsAttr(Vt.FloatArray([float(f.diameter)] * 2))
        cp = crv.GetPrim()
        _set(cp, "root", "point3d", f.root)
        _set(cp, "direction", "vector3d", f.direction)
        _set(cp, "length", "double", f.length)
        _set(cp, "diameter", "double", f.diameter)
        _set(cp, "segments", "int", f.segments)
        _set(cp, "damping", "double", f.damping)
        _set(cp, "clamped", "bool", f.clamped)
        _bind(cp, mat_prims[f.material])
        if f.carrier is not None:
            target = cyl_prims.get(f.carrier)
            path = target.GetPath() if target is not None else Sdf.Path("/World/Screw")
            cp.CreateRelationship(NS + "carrier", custom=True).SetTargets([path])

    # fills -------------------------------------------------------------------------------
    if scene.fills:
        UsdGeom.Scope.Define(stage, "/World/Fills")
    for i, fill in enumerate(scene.fills):
        fp = UsdGeom.Scope.Define(stage, f"/World/Fills/fill{i}").GetPrim()
        _set_fields(fp, fill, _FILL_FIELDS)
        fp.CreateRelationship(NS + "material", custom=True).SetTargets(
            [mat_prims[fill.material].GetPath()]
        )

    # screw -------------------------------------------------------------------------------
    if scene.screw is not None:
        s = scene.screw
        sp = UsdGeom.Xform.Define(stage, "/World/Screw").GetPrim()
        _set_fields(sp, s, _SCREW_FIELDS)
        for fld, attr in _SCREW_MATERIALS:
            sp.CreateRelationship(NS + attr, custom=True).SetTargets(
                [mat_prims[getattr(s, fld)].GetPath()]
            )
        # display only (regenerated on save, ignored on load): tube and shaft cylinders, the
        # fibres at t = 0 or the rigid flight, visible prims (the default purpose), so that
        # the stage shows in a viewer what the run builds
        u = np.asarray(s.axis, dtype=np.float64)
        built = _built_length(s)
        center = np.asarray(s.origin, dtype=np.float64) + 0.5 * built * u
        for child, radius in (("tube", 0.5 * s.tube_diameter), ("shaft", 0.5 * s.shaft_diameter)):
            cyl = UsdGeom.Cylinder.Define(stage, f"/World/Screw/{child}")
            cyl.CreateAxisAttr(UsdGeom.Tokens.z)
            cyl.CreateRadiusAttr(float(radius))
            cyl.CreateHeightAttr(float(built))
            if child == "tube":  # see-through: the shaft, fibres and fill stay visible
                cyl.CreateDisplayColorAttr([Gf.Vec3f(0.55, 0.63, 0.71)])
                cyl.CreateDisplayOpacityAttr([_DISPLAY_OPACITY])
            else:
                cyl.CreateDisplayColorAttr([Gf.Vec3f(0.82, 0.82, 0.78)])
            _place(cyl.GetPrim(), center, u)
            cyl.GetPrim().SetDocumentation(_DISPLAY_DOC)
            if child == "shaft":
                rb = UsdPhysics.RigidBodyAPI.Apply(cyl.GetPrim())
                rb.CreateKinematicEnabledAttr(True)
                rb.CreateAngularVelocityAttr(Gf.Vec3f(*(u * 6.0 * s.rpm).tolist()))
        _display_blade(stage, scene)
    for i, fill in enumerate(scene.fills):
        _display_fill_region(stage, scene, i, fill)
    return stage


def _built_length(s: Any) -> float:
    """The screw section the run builds [m] (ScrewGeometry.length): a periodic screw's
    round(L / P) whole pitches, else L; the fibres' and flight's display spans it too."""
    pitch = s.helix_pitch
    return pitch * max(1, round(s.length / pitch)) if s.feed == "periodic" else float(s.length)


#: the opacity of the display-only see-through prims (tube, fill regions)
_DISPLAY_OPACITY = 0.25
_DISPLAY_DOC = "display only: regenerated from the scene on save, ignored on load"


def _display_blade(stage: Any, scene: Scene) -> None:
    """``/World/Screw/fibres`` (BasisCurves: each fibre's nodes at t = 0, pre-bent against
    the tube as the run starts them, width the fibre diameter) or ``/World/Screw/flight`` (a
    Mesh of the rigid helicoid's mid-surface), display only."""
    from pxr import Gf, UsdGeom, Vt

    from .screw import ScrewGeometry

    s = scene.screw
    try:
        geometry = ScrewGeometry(scene)
    except WarpscrewError:  # a design the run would refuse: nothing to show
        return
    if s.blade == "fibre" and len(geometry.fibre_nodes0):
        nodes = np.asarray(geometry.fibre_nodes0, dtype=np.float64)
        crv = UsdGeom.BasisCurves.Define(stage, "/World/Screw/fibres")
        crv.CreateTypeAttr(UsdGeom.Tokens.linear)
        crv.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
        crv.CreateCurveVertexCountsAttr(Vt.IntArray([nodes.shape[1]] * nodes.shape[0]))
        crv.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(nodes.reshape(-1, 3).astype(np.float32)))
        crv.CreateWidthsAttr(Vt.FloatArray([float(s.fibre_diameter)]))
        crv.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        crv.CreateDisplayColorAttr([Gf.Vec3f(0.94, 0.90, 0.78)])
        crv.GetPrim().SetDocumentation(_DISPLAY_DOC + " (the fibres' nodes at t = 0)")
    elif s.blade == "rigid":
        from .rigid_blade import RigidBlade

        try:
            blade = RigidBlade.from_screw(geometry)
        except WarpscrewError:
            return
        turns = blade.length / abs(blade.lead * 2.0 * math.pi) if blade.lead else 0.0
        n_theta = max(8, int(math.ceil(48 * turns)))
        r = np.linspace(blade.r_inner, blade.r_outer, 4)
        theta = np.linspace(0.0, 2.0 * math.pi * turns, n_theta + 1)
        if blade.lead < 0:
            theta = -theta
        verts, faces = [], []
        for sheet in range(s.starts):
            grid = blade.sheet_point(r[None, :], theta[:, None], sheet=sheet)  # (T, R, 3)
            base = sum(len(v) for v in verts)
            verts.append(grid.reshape(-1, 3))
            nr = len(r)
            for i in range(len(theta) - 1):
                for j in range(nr - 1):
                    a = base + i * nr + j
                    faces.append((a, a + 1, a + nr + 1, a + nr))
        mesh = UsdGeom.Mesh.Define(stage, "/World/Screw/flight")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.concatenate(verts).astype(np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4] * len(faces)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([k for f in faces for k in f]))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDoubleSidedAttr(True)
        mesh.CreateDisplayColorAttr([Gf.Vec3f(0.78, 0.71, 0.47)])
        mesh.GetPrim().SetDocumentation(_DISPLAY_DOC + " (the flight's mid-surface at t = 0)")


def _display_fill_region(stage: Any, scene: Scene, index: int, fill: ParticleFill) -> None:
    """``/World/Fills/fill<i>/region``: where the fill's particles are placed, display only:
    the box of ``region="box"`` (a Cube), the annulus between shaft and tube for
    ``region="screw"`` (a Cylinder of the tube's radius over the section the run builds),
    see-through."""
    from pxr import Gf, UsdGeom

    path = f"/World/Fills/fill{index}/region"
    color = Gf.Vec3f(0.85, 0.55, 0.25)
    if fill.region == "box":
        lo = np.asarray(fill.box_lo, dtype=np.float64)
        hi = np.asarray(fill.box_hi, dtype=np.float64)
        cube = UsdGeom.Cube.Define(stage, path)
        cube.CreateSizeAttr(1.0)
        cube.AddTranslateOp().Set(Gf.Vec3d(*(0.5 * (lo + hi)).tolist()))
        cube.AddScaleOp().Set(Gf.Vec3f(*(hi - lo).tolist()))
        prim = cube
    elif fill.region == "screw" and scene.screw is not None:
        s = scene.screw
        u = np.asarray(s.axis, dtype=np.float64)
        cyl = UsdGeom.Cylinder.Define(stage, path)
        cyl.CreateAxisAttr(UsdGeom.Tokens.z)
        cyl.CreateRadiusAttr(0.5 * float(s.tube_diameter))
        built = _built_length(s)
        cyl.CreateHeightAttr(float(built))
        _place(cyl.GetPrim(), np.asarray(s.origin, dtype=np.float64) + 0.5 * built * u, u)
        prim = cyl
    else:
        return
    prim.CreateDisplayColorAttr([color])
    prim.CreateDisplayOpacityAttr([0.15])
    prim.GetPrim().SetDocumentation(
        _DISPLAY_DOC + f" (the region fill {index}'s {fill.count} particles are placed in)"
    )


# ============================================================================================
# loading
# ============================================================================================


def _resolve_name(path_or_name: str | os.PathLike[str]) -> Path:
    text = os.fspath(path_or_name)
    if not text:
        raise SceneError("scene", "path", text, "a scene name or a .usda/.usd/.usdc path")
    p = Path(text)
    if not p.suffix and "/" not in text and os.sep not in text:
        res = importlib.resources.files("warpscrew.scenes").joinpath(f"{text}.usda")
        if not res.is_file():
            known = sorted(
                x.name[: -len(".usda")]
                for x in importlib.resources.files("warpscrew.scenes").iterdir()
                if x.name.endswith(".usda")
            )
            raise SceneError("scene", "name", text, "a packaged scene: " + ", ".join(known))
        return Path(str(res))
    if p.suffix.lower() not in SUFFIXES:
        raise SceneError("scene", "path", text, "a file ending .usda, .usd or .usdc")
    if not p.is_file():
        raise SceneError("scene", "path", text, "an existing file")
    return p


def load_scene(
    path_or_name: str | os.PathLike[str],
    *,
    allow_external: bool = False,
    overrides: dict[str, Any] | None = None,
) -> Scene:
    """Read a scene from a ``.usda``/``.usd``/``.usdc`` file, or a packaged scene by bare name
    (``"flexible_screw"`` loads ``scenes/flexible_screw.usda``).

    Composition arcs (sublayers, references, payloads, value clips) that point outside the
    file's folder are refused unless ``allow_external``. ``overrides`` are applied with
    :meth:`Scene.with_overrides`. Every problem raises :class:`SceneError` naming the file, the
    prim, the attribute, the value and what was expected.
    """
    path = _resolve_name(path_or_name)
    source = str(path)
    check_file_claims(path, source)  # before usd-core (or pxr's import) sees the file
    try:
        # usd-core prints its parser's warnings straight to the process's stderr; what
        # matters of them comes back as an exception, which becomes the one-line SceneError
        with _quiet_native_stderr():
            stage = _open_stage(path, allow_external)
            scene = _Reader(stage, source).read()
    except SceneError as err:
        raise err.with_source(source) from None
    except Exception as exc:  # noqa: BLE001
        # pxr raises Tf.ErrorException for composition problems of a mangled file (e.g. a
        # binding that is not a relationship); that is the file's fault, not ours
        if not type(exc).__module__.startswith("pxr"):
            raise
        raise SceneError(
            "scene",
            None,
            None,
            source=source,
            message=f"not a readable warpscrew scene ({_first_line(exc)})",
        ) from None
    try:
        scene.validate()
        if overrides:
            scene = scene.with_overrides(overrides)
    except SceneError as err:
        raise err.with_source(source) from None
    return scene


# --- safety: check composition arcs before composing -------------------------------------


def _layer_arcs(layer: Any) -> list[tuple[str, str]]:
    """(where, asset path) of every external arc in ``layer``: sublayers, references,
    payloads, value clips (including inside variants)."""
    from pxr import Sdf

    arcs = [("subLayers", p) for p in layer.subLayerPaths]
    specs: list[Any] = []

    def visit(p: Any) -> None:
        if p.IsPrimPath() or p.IsPrimVariantSelectionPath():
            spec = layer.GetPrimAtPath(p)
            if spec is not None:
                specs.append(spec)

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    for spec in specs:
        where = str(spec.path)
        for item in spec.referenceList.GetAddedOrExplicitItems():
            if item.assetPath:
                arcs.append((f"{where} references", item.assetPath))
        for item in spec.payloadList.GetAddedOrExplicitItems():
            if item.assetPath:
                arcs.append((f"{where} payload", item.assetPath))
        if spec.HasInfo("clips"):
            for clip_set, info in dict(spec.GetInfo("clips")).items():
                info = dict(info)
                assets = list(info.get("assetPaths", []))
                if info.get("manifestAssetPath") is not None:
                    assets.append(info["manifestAssetPath"])
                for a in assets:
                    ap = str(getattr(a, "path", a))
                    if ap:
                        arcs.append((f"{where} clips:{clip_set}", ap))
    return arcs


# --- safety: bound what a file claims before usd-core reads it ----------------------------


@contextlib.contextmanager
def _quiet_native_stderr() -> Any:
    """File descriptor 2 sent to /dev/null for the block (C++ diagnostics of usd-core);
    a no-op where stderr has no descriptor (pytest's capsys)."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, ValueError, OSError):
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "wb") as sink:
            os.dup2(sink.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


#: the largest scene file read [bytes] (its arrays are bounded by its size; see budget.py)
MAX_FILE_BYTES = 2**30
#: usd-core's parsed layer and the reader's arrays, as a multiple of the file's size (an
#: upper estimate: text numbers become doubles in Sdf and again in numpy)
LAYER_EXPANSION = 8
#: the most sections a crate's table of contents may list (usd-core writes 6)
CRATE_MAX_SECTIONS = 64
#: LZ4's largest expansion (a run of one byte; 255:1) and the integer coding's (2 bits an
#: int): a section of S bytes cannot decode to more than these multiples of S
_LZ4_RATIO = 256
_INT_PER_BYTE = 4 * _LZ4_RATIO
_CRATE_MAGIC = b"PXR-USDC"
_BOOTSTRAP = 88  # ident[8], version[8], tocOffset int64, reserved int64[8]


def _claim_error(source: str, section: str, field: str, value: Any, expected: str) -> SceneError:
    return SceneError(f"crate section {section}", field, value, expected, source=source)


def check_crate_header(path: str | os.PathLike[str], source: str | None = None) -> None:
    """Refuse a binary crate (.usdc, or .usd starting ``PXR-USDC``) whose header claims more
    than the file holds, before usd-core opens it (a claimed 1 GiB of tokens in a 1 KiB file
    otherwise keeps usd-core busy for minutes).

    Checked: the bootstrap (magic, version, TOC offset inside the file); the table of contents
    (section count at most ``CRATE_MAX_SECTIONS`` and fitting the file, each section's name
    printable, start >= the bootstrap, start + size within the file, sections disjoint); and
    the counts at the head of the known sections against what their bytes can decode to:
    TOKENS (numTokens <= uncompressedSize <= 256 x compressedSize, compressedSize <= the
    section), STRINGS (4 bytes an index), FIELDS, FIELDSETS, PATHS, SPECS (at most 1024
    integers a byte of LZ4-compressed integer coding)."""
    import struct

    path = os.fspath(path)
    source = source or path
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as fh:
            boot = fh.read(_BOOTSTRAP)
            if not boot.startswith(_CRATE_MAGIC):
                return
            if len(boot) < _BOOTSTRAP:
                raise _claim_error(source, "bootstrap", "size", len(boot), f"{_BOOTSTRAP} bytes")
            version = tuple(boot[8:11])
            (toc,) = struct.unpack_from("<q", boot, 16)
            if version[0] != 0 or version[1] > 20:
                raise _claim_error(source, "bootstrap", "version", version, "a crate version 0.x")
            if not (_BOOTSTRAP <= toc <= size - 8):
                raise _claim_error(
                    source, "bootstrap", "tocOffset", toc, f"an offset inside the file ({size} B)"
                )
            fh.seek(toc)
            (count,) = struct.unpack("<Q", fh.read(8))
            if count > CRATE_MAX_SECTIONS or toc + 8 + 32 * count > size:
                raise _claim_error(
                    source,
                    "toc",
                    "numSections",
                    count,
                    f"at most {CRATE_MAX_SECTIONS} sections of 32 B within the file "
                    f"({size - toc - 8} B after the offset)",
                )
            raw = fh.read(32 * count)
            sections: dict[str, tuple[int, int]] = {}
            spans = []
            for k in range(count):
                name_b, start, length = struct.unpack_from("<16sqq", raw, 32 * k)
                name = name_b.split(b"\0", 1)[0].decode("ascii", "replace")
                if not name.isprintable() or not name:
                    raise _claim_error(source, f"#{k}", "name", name_b, "a printable name")
                if not (_BOOTSTRAP <= start and 0 <= length and start + length <= size):
                    raise _claim_error(
                        source,
                        name,
                        "start/size",
                        (start, length),
                        f"a section inside the file ({size} B)",
                    )
                sections[name] = (start, length)
                spans.append((start, start + length, name))
            spans.sort()
            for (_a0, a1, an), (b0, _b1, bn) in zip(spans, spans[1:]):
                if b0 < a1:
                    raise _claim_error(source, bn, "start", b0, f"a section after {an} (ends {a1})")

            def head(name: str, n: int) -> tuple[int, ...] | None:
                if name not in sections:
                    return None
                start, length = sections[name]
                if length < 8 * n:
                    return None
                fh.seek(start)
                return struct.unpack(f"<{n}Q", fh.read(8 * n))

            if version >= (0, 4, 0):
                tok = head("TOKENS", 3)
                if tok is not None:
                    n_tok, raw_size, packed = tok
                    room = sections["TOKENS"][1] - 24
                    if packed > room:
                        raise _claim_error(
                            source, "TOKENS", "compressedSize", packed, f"at most {room} B"
                        )
                    if raw_size > _LZ4_RATIO * packed + 64:
                        raise _claim_error(
                            source,
                            "TOKENS",
                            "uncompressedSize",
                            raw_size,
                            f"at most {_LZ4_RATIO} x its {packed} compressed bytes",
                        )
                    if n_tok > raw_size:
                        raise _claim_error(
                            source,
                            "TOKENS",
                            "numTokens",
                            n_tok,
                            f"at most one token a byte of its {raw_size} bytes",
                        )
            strings = head("STRINGS", 1)
            if strings is not None and 8 + 4 * strings[0] > sections["STRINGS"][1]:
                raise _claim_error(
                    source,
                    "STRINGS",
                    "count",
                    strings[0],
                    f"at most {(sections['STRINGS'][1] - 8) // 4} (4 B each)",
                )
            for name in ("FIELDS", "FIELDSETS", "PATHS", "SPECS"):
                h = head(name, 1)
                if h is not None and h[0] > _INT_PER_BYTE * sections[name][1] + 64:
                    raise _claim_error(
                        source,
                        name,
                        "count",
                        h[0],
                        f"at most {_INT_PER_BYTE} a byte of its {sections[name][1]} B",
                    )
    except (OSError, struct.error) as exc:
        raise SceneError(
            "layer", "file", path, f"a readable USD crate ({exc})", source=source
        ) from None


#: ``bool name = value`` / ``int name = value`` in a .usda (usd-core reads nan, 1e300 and 2 as
#: true, 2.5 as the int 2: the text is checked first)
_USDA_SCALAR = re.compile(
    rb"^[ \t]*(?:custom[ \t]+)?(?:uniform[ \t]+)?(bool|int|int64|uint)[ \t]+"
    rb"(\"?[\w:.]+\"?)[ \t]*=[ \t]*([^\s(]+)",
    re.MULTILINE,
)
_BOOL_TEXT = {"0", "1", "true", "false"}
_INT_TEXT = re.compile(r"[-+]?\d{1,40}")
_INT_RANGE = {"int": (-(2**31), 2**31 - 1), "int64": (-(2**63), 2**63 - 1), "uint": (0, 2**32 - 1)}


def check_usda_text(path: str | os.PathLike[str], source: str | None = None) -> None:
    """Refuse a text layer whose bool or int attributes hold what usd-core would read
    leniently (``bool = nan`` as true, ``int = 2.5`` as 2): a SceneError naming the line, the
    attribute and the value. The file is scanned through a memory map (no copy)."""
    import mmap

    path = os.fspath(path)
    source = source or path
    with open(path, "rb") as fh:
        if os.fstat(fh.fileno()).st_size == 0:
            return
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            if not data[:64].lstrip().startswith(b"#usda"):
                return
            for m in _USDA_SCALAR.finditer(data):
                kind = m.group(1).decode()
                name = m.group(2).decode("utf-8", "replace").strip('"')
                value = m.group(3).decode("utf-8", "replace").rstrip(",;)")
                if kind == "bool":
                    ok = value in _BOOL_TEXT  # USD spells them 0/1 or lower-case true/false
                else:
                    lo, hi = _INT_RANGE[kind]
                    ok = bool(_INT_TEXT.fullmatch(value)) and lo <= int(value) <= hi
                if not ok:
                    line = data[: m.start()].count(b"\n") + 1
                    raise SceneError(
                        f"line {line}",
                        name,
                        value,
                        "true or false (1 or 0)"
                        if kind == "bool"
                        else f"a whole number in the range of {kind}",
                        source=source,
                    )


def check_file_claims(path: str | os.PathLike[str], source: str | None = None) -> None:
    """Before usd-core opens ``path``: its size at most ``MAX_FILE_BYTES``, a crate's header
    within the file (:func:`check_crate_header`), a text layer's bools and ints strict
    (:func:`check_usda_text`)."""
    path = os.fspath(path)
    source = source or path
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise SceneError("layer", "file", path, f"a readable file ({exc})", source=source) from None
    if size > MAX_FILE_BYTES:
        raise SceneError("layer", "file size", size, f"at most {MAX_FILE_BYTES} B", source=source)
    from .budget import _fmt_bytes, budget_bytes

    limit, where = budget_bytes("cpu")
    if limit is not None and size * LAYER_EXPANSION > limit:
        raise SceneError(
            "layer",
            "file size",
            size,
            f"a file whose parsed layer (~{LAYER_EXPANSION} x its size, "
            f"{_fmt_bytes(size * LAYER_EXPANSION)}) fits the memory budget of "
            f"{_fmt_bytes(limit)} ({where})",
            source=source,
        )
    try:
        with open(path, "rb") as fh:
            magic = fh.read(8)
    except OSError as exc:
        raise SceneError("layer", "file", path, f"a readable file ({exc})", source=source) from None
    if magic == _CRATE_MAGIC:
        check_crate_header(path, source)
    else:
        check_usda_text(path, source)


def _open_layer(path: str, source: str) -> Any:
    from pxr import Sdf

    if os.path.isfile(path):
        check_file_claims(path, source)
    try:
        existing = Sdf.Layer.Find(path)
        layer = Sdf.Layer.FindOrOpen(path)
        if existing is not None and layer is not None:
            layer.Reload(force=True)
    except Exception as exc:
        raise SceneError(
            "layer", "file", path, f"a readable USD file ({_first_line(exc)})", source=source
        ) from None
    if layer is None:
        raise SceneError("layer", "file", path, "a readable USD file", source=source)
    return layer


def _check_arcs(root: Path, allow_external: bool) -> Any:
    from pxr import Sdf

    source = str(root)
    folder = Path(os.path.realpath(root.parent))
    root_layer = _open_layer(str(root), source)
    todo = [root_layer]
    seen = {root_layer.identifier}
    while todo:
        layer = todo.pop()
        for where, asset in _layer_arcs(layer):
            if "://" in asset or asset.startswith("@"):
                resolved = None
            else:
                resolved = Sdf.ComputeAssetPathRelativeToLayer(layer, asset)
            inside = resolved is not None and _is_inside(resolved, folder)
            if not inside and not allow_external:
                raise SceneError(
                    f"layer {layer.realPath or layer.identifier}",
                    where,
                    asset,
                    f"a file inside the scene's folder {folder} (pass allow_external=True to "
                    "load scenes that compose files from elsewhere)",
                    source=source,
                )
            if resolved and inside and os.path.isfile(resolved):
                sub = _open_layer(resolved, source)
                if sub.identifier not in seen:
                    seen.add(sub.identifier)
                    todo.append(sub)
    return root_layer


def _is_inside(path: str, folder: Path) -> bool:
    real = Path(os.path.realpath(path))
    return real == folder or folder in real.parents


def _open_stage(path: Path, allow_external: bool) -> Any:
    from pxr import Usd

    source = str(path)
    layer = _check_arcs(path, allow_external)
    try:
        stage = Usd.Stage.Open(layer, Usd.Stage.LoadAll)
    except Exception as exc:
        raise SceneError(
            "stage", "file", source, f"a composable USD stage ({_first_line(exc)})", source=source
        ) from None
    if stage is None:
        raise SceneError("stage", "file", source, "a composable USD stage", source=source)
    errors = stage.GetCompositionErrors() if hasattr(stage, "GetCompositionErrors") else []
    if errors:
        raise SceneError(
            "stage", "composition", str(errors[0]), "no composition errors", source=source
        )
    if not allow_external:
        folder = Path(os.path.realpath(path.parent))
        for used in stage.GetUsedLayers():
            if used.anonymous or not used.realPath:
                continue
            if not _is_inside(used.realPath, folder):
                raise SceneError(
                    "stage",
                    "used layer",
                    used.realPath,
                    f"a file inside the scene's folder {folder}",
                    source=source,
                )
    return stage


# --- reading ------------------------------------------------------------------------------


class _Units:
    """Conversion of authored values to SI by exact decimal arithmetic."""

    def __init__(self, meters_per_unit: float, kilograms_per_unit: float) -> None:
        self.m = Decimal(repr(float(meters_per_unit)))
        self.kg = Decimal(repr(float(kilograms_per_unit)))
        self.identity = self.m == 1 and self.kg == 1

    def factor(self, dim: tuple[int, int]) -> Decimal | None:
        if self.identity or dim == _ONE:
            return None
        with localcontext() as ctx:
            ctx.prec = 60
            f = Decimal(1)
            for base, exp in ((self.m, dim[0]), (self.kg, dim[1])):
                f = f * base**exp if exp >= 0 else f / base ** (-exp)
        return None if f == 1 else f

    def scale(self, x: float, dim: tuple[int, int]) -> float:
        f = self.factor(dim)
        if f is None:
            return float(x)
        with localcontext() as ctx:
            ctx.prec = 60
            return float(Decimal(repr(float(x))) * f)

    def scale_array(self, a: np.ndarray, dim: tuple[int, int]) -> np.ndarray:
        f = self.factor(dim)
        a = np.asarray(a, dtype=np.float64)
        if f is None:
            return a.copy()
        with localcontext() as ctx:
            ctx.prec = 60
            flat = [float(Decimal(repr(float(v))) * f) for v in a.ravel()]
        return np.asarray(flat, dtype=np.float64).reshape(a.shape)


class _Reader:
    def __init__(self, stage: Any, source: str) -> None:
        self.stage = stage
        self.source = source
        _, Sdf, _, _, UsdGeom, UsdPhysics, _, _ = _pxr()
        self.Sdf = Sdf
        self.units = _Units(
            UsdGeom.GetStageMetersPerUnit(stage), UsdPhysics.GetStageKilogramsPerUnit(stage)
        )
        for what, val in (
            ("metersPerUnit", UsdGeom.GetStageMetersPerUnit(stage)),
            ("kilogramsPerUnit", UsdPhysics.GetStageKilogramsPerUnit(stage)),
        ):
            if not (math.isfinite(val) and val > 0):
                raise SceneError("stage", what, val, "a number > 0")
        up = UsdGeom.GetStageUpAxis(stage)
        if up != UsdGeom.Tokens.z:
            raise SceneError(
                "stage",
                "upAxis",
                str(up),
                "'Z' (warpscrew scenes are Z-up; gravity is given explicitly)",
            )
        self.materials_by_path: dict[str, str] = {}
        self.read_names: dict[str, set[str]] = {}

    # -- typed attribute access ----------------------------------------------------------
    def err(self, prim: Any, attr: str | None, value: Any, expected: str) -> SceneError:
        return SceneError(f"prim <{prim.GetPath()}>", attr, value, expected)

    def _attr(self, prim: Any, name: str) -> Any:
        self.read_names.setdefault(str(prim.GetPath()), set()).add(name)
        attr = prim.GetAttribute(name)
        if not attr or not attr.HasAuthoredValue():
            return None
        return attr

    def get(
        self,
        prim: Any,
        name: str,
        usd_type: str,
        *,
        required: bool = True,
        default: Any = None,
        dim: tuple[int, int] = _ONE,
    ) -> Any:
        """Read attribute ``name`` of ``usd_type`` ("double", "int", "bool", "token",
        "string", "double3", "float", "float3"), scaled to SI by ``dim``."""
        Sdf = self.Sdf
        attr = self._attr(prim, name)
        if attr is None:
            if required:
                raise self.err(prim, name, None, f"an authored '{usd_type}' attribute")
            return default
        tn = attr.GetTypeName()
        allowed = {
            "double": (Sdf.ValueTypeNames.Double,),
            "float": (Sdf.ValueTypeNames.Float, Sdf.ValueTypeNames.Double),
            "int": (Sdf.ValueTypeNames.Int, Sdf.ValueTypeNames.Int64, Sdf.ValueTypeNames.UInt),
            "bool": (Sdf.ValueTypeNames.Bool,),
            "token": (Sdf.ValueTypeNames.Token, Sdf.ValueTypeNames.String),
            "string": (Sdf.ValueTypeNames.String, Sdf.ValueTypeNames.Token),
            "double3": (Sdf.ValueTypeNames.Double3,),
            "float3": (Sdf.ValueTypeNames.Float3, Sdf.ValueTypeNames.Double3),
        }[usd_type]
        if tn.type not in {a.type for a in allowed}:
            raise self.err(prim, name, f"<{tn}>", f"an attribute of type '{allowed[0]}'")
        try:
            value = attr.Get()
        except Exception as exc:
            raise self.err(
                prim, name, "<unreadable>", f"a readable value ({_first_line(exc)})"
            ) from None
        if value is None:
            if required:
                raise self.err(prim, name, None, f"a '{usd_type}' value at the default time")
            return default
        if usd_type in ("double", "float"):
            try:
                v = float(value)
            except (TypeError, ValueError):  # e.g. Sdf's UnregisteredValue from a mangled file
                raise self.err(
                    prim, name, f"<{type(value).__name__}>", f"a '{usd_type}' value"
                ) from None
            if not math.isfinite(v):
                raise self.err(prim, name, v, "a finite number")
            return self.units.scale(v, dim)
        if usd_type in ("double3", "float3"):
            try:
                vec = tuple(float(x) for x in value)
            except (TypeError, ValueError):  # e.g. Sdf's UnregisteredValue from a mangled file
                raise self.err(
                    prim, name, f"<{type(value).__name__}>", f"a '{usd_type}' value"
                ) from None
            if not all(math.isfinite(x) for x in vec):
                raise self.err(prim, name, vec, "three finite numbers")
            return tuple(self.units.scale(x, dim) for x in vec)
        if usd_type == "int":
            return int(value)
        if usd_type == "bool":
            return bool(value)
        return str(value)

    def get_array(
        self, prim: Any, name: str, width: int, *, double: bool, dim: tuple[int, int] = _ONE
    ) -> np.ndarray | None:
        """A double (or float) array of shape (n,) or (n, 3); None if not authored."""
        Sdf = self.Sdf
        attr = self._attr(prim, name)
        if attr is None:
            return None
        tn = attr.GetTypeName()
        if width == 1:
            allowed = [Sdf.ValueTypeNames.DoubleArray]
            if not double:
                allowed.append(Sdf.ValueTypeNames.FloatArray)
        else:
            allowed = [Sdf.ValueTypeNames.Double3Array]
            if not double:
                allowed.append(Sdf.ValueTypeNames.Float3Array)
        if tn.type not in {a.type for a in allowed}:
            raise self.err(prim, name, f"<{tn}>", f"an attribute of type '{allowed[0]}'")
        try:
            value = attr.Get()
            arr = np.asarray(value, dtype=np.float64).reshape((-1,) if width == 1 else (-1, 3))
        except (TypeError, ValueError):  # e.g. Sdf's UnregisteredValue from a mangled file
            raise self.err(
                prim, name, f"<{type(value).__name__}>", f"an array of type '{allowed[0]}'"
            ) from None
        if not np.isfinite(arr).all():
            bad = int(np.flatnonzero(~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1))[0])
            raise self.err(prim, f"{name}[{bad}]", arr[bad].tolist(), "finite numbers")
        return self.units.scale_array(arr, dim)

    def fields(self, prim: Any, cls: type, specs: tuple[_FieldSpec, ...], **extra: Any) -> Any:
        defaults = {
            f.name: f.default
            for f in dataclasses.fields(cls)
            if f.default is not dataclasses.MISSING
        }
        kw: dict[str, Any] = {}
        for fld, attr, usd_type, dim in specs:
            required = fld not in defaults
            if usd_type in ("double?", "token?"):
                kw[fld] = self.get(
                    prim, NS + attr, usd_type[:-1], required=False, default=None, dim=dim
                )
                continue
            if usd_type == "double|off":  # absent: the default; ``<attr>Off = true``: None
                off = self.get(prim, NS + attr + "Off", "bool", required=False, default=False)
                kw[fld] = (
                    None
                    if off
                    else self.get(
                        prim,
                        NS + attr,
                        "double",
                        required=False,
                        default=defaults.get(fld),
                        dim=dim,
                    )
                )
                continue
            if usd_type == "point3d":
                usd_type = "double3"
            kw[fld] = self.get(
                prim, NS + attr, usd_type, required=required, default=defaults.get(fld), dim=dim
            )
        kw.update(extra)
        return cls(**kw)

    def agree(self, prim: Any, name: str, exact: Any, authored: Any, twin: str) -> None:
        """The float twin ``twin`` of an exact warpscrew: value must match it."""
        a = np.asarray(exact, dtype=np.float64)
        b = np.asarray(authored, dtype=np.float64)
        scale = float(np.max(np.abs(a))) if a.size else 0.0
        if a.shape != b.shape or not np.allclose(
            a, b, rtol=_FLOAT_RTOL, atol=_FLOAT_RTOL * scale + 1e-30
        ):
            raise self.err(
                prim,
                twin,
                b.tolist(),
                f"agreement with {name} = {a.tolist()} (edit both, or remove {twin})",
            )

    def rel_target(self, prim: Any, name: str, *, required: bool = True) -> Any:
        self.read_names.setdefault(str(prim.GetPath()), set()).add(name)
        rel = prim.GetRelationship(name)
        targets = rel.GetTargets() if rel else []
        if not targets:
            if required:
                raise self.err(prim, name, None, "a relationship to one prim")
            return None
        if len(targets) != 1:
            raise self.err(prim, name, [str(t) for t in targets], "exactly one target")
        target = self.stage.GetPrimAtPath(targets[0])
        if not target:
            raise self.err(prim, name, str(targets[0]), "a path to an existing prim")
        return target

    def material_ref(self, prim: Any, name: str) -> str:
        target = self.rel_target(prim, name)
        key = str(target.GetPath())
        if key not in self.materials_by_path:
            raise self.err(prim, name, key, "a material under /World/Materials")
        return self.materials_by_path[key]

    def bound_material(self, prim: Any) -> str:
        from pxr import UsdShade

        self.read_names.setdefault(str(prim.GetPath()), set()).add("material:binding:physics")
        binding = UsdShade.MaterialBindingAPI(prim).GetDirectBinding(materialPurpose="physics")
        key = str(binding.GetMaterialPath())
        if not binding.GetMaterialPath() or key not in self.materials_by_path:
            raise self.err(
                prim,
                "material:binding:physics",
                key or None,
                "a binding to a material under /World/Materials",
            )
        return self.materials_by_path[key]

    def check_unknown(self, prim: Any) -> None:
        read = self.read_names.get(str(prim.GetPath()), set())
        for prop in prim.GetAuthoredProperties():
            n = prop.GetName()
            if n.startswith(NS) and n not in read:
                known = sorted(x for x in read if x.startswith(NS))
                raise self.err(
                    prim, n, "<authored>", "one of the known attributes " + ", ".join(known)
                )

    def children(self, world: Any, scope: str, type_name: str) -> list[Any]:
        p = world.GetChild(scope)
        if not p:
            return []
        out = []
        for c in p.GetChildren():
            if c.GetTypeName() != type_name:
                raise self.err(
                    c,
                    None,
                    c.GetTypeName() or "<typeless>",
                    f"a '{type_name}' prim (everything under {p.GetPath()} is one)",
                )
            out.append(c)
        return out

    def name(self, prim: Any) -> str:
        return self.get(prim, NS + "name", "string", required=False, default=prim.GetName())

    def placement(self, prim: Any, center: np.ndarray, direction: np.ndarray) -> None:
        """The display transform must agree with the exact geometry (in authored units)."""
        from pxr import Gf, Usd, UsdGeom

        xf = UsdGeom.Xformable(prim)
        if not xf.GetOrderedXformOps():
            return
        m = xf.ComputeLocalToWorldTransform(Usd.TimeCode.Default())
        axis_attr = prim.GetAttribute("axis")
        axis = str(axis_attr.Get()) if axis_attr and axis_attr.Get() else "Z"
        local = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0)}.get(axis, (0.0, 0.0, 1.0))
        c = np.array(m.Transform(Gf.Vec3d(0.0, 0.0, 0.0)))
        d = np.array(m.TransformDir(Gf.Vec3d(*local)))
        dn = np.linalg.norm(d)
        tol = 1e-6 * max(1.0, float(np.max(np.abs(center))))
        if not (
            np.allclose(c, center, rtol=0, atol=tol)
            and dn > 0
            and np.allclose(d / dn, direction, rtol=0, atol=1e-6)
        ):
            raise self.err(
                prim,
                "xformOpOrder",
                f"centre {c.tolist()}, axis {(d / dn).tolist()}",
                f"the placement given by the warpscrew: attributes (centre "
                f"{center.tolist()}, axis {direction.tolist()}); edit both or remove "
                "the xformOps",
            )

    # -- the scene -----------------------------------------------------------------------
    def read(self) -> Scene:
        stage = self.stage
        world = stage.GetDefaultPrim()
        if not world:
            raise SceneError("stage", "defaultPrim", None, "a default prim (e.g. /World)")
        kw: dict[str, Any] = {}
        kw["name"] = self.get(world, NS + "name", "string", required=False, default=world.GetName())
        kw["description"] = self.get(
            world, NS + "description", "string", required=False, default=""
        )
        self.check_unknown(world)

        # physics scene
        ps = world.GetChild("PhysicsScene")
        if ps:
            if ps.GetTypeName() != "PhysicsScene":
                raise self.err(ps, None, ps.GetTypeName(), "a 'PhysicsScene' prim")
            kw.update(self.read_physics_scene(ps))

        # materials (first: everything else refers to them)
        materials = []
        for mp in self.children(world, "Materials", "Material"):
            m = self.read_material(mp)
            self.materials_by_path[str(mp.GetPath())] = m.name
            materials.append(m)
        kw["materials"] = tuple(materials)
        interactions = []
        for ip in self.children(world, "Interactions", "Scope"):
            it = self.fields(
                ip,
                Interaction,
                _INTERACTION_FIELDS + _INTERACTION_COHESION,
                material_a=self.material_ref(ip, NS + "materialA"),
                material_b=self.material_ref(ip, NS + "materialB"),
            )
            self.check_unknown(ip)
            interactions.append(it)
        kw["interactions"] = tuple(interactions)
        bondings = []
        for bp in self.children(world, "Bondings", "Scope"):
            bd = self.fields(
                bp,
                Bonding,
                _BONDING_FIELDS,
                material_a=self.material_ref(bp, NS + "materialA"),
                material_b=self.material_ref(bp, NS + "materialB"),
            )
            self.check_unknown(bp)
            bondings.append(bd)
        kw["bondings"] = tuple(bondings)
        kw["spheres"] = self.read_spheres(world)
        kw["planes"] = tuple(self.read_plane(p) for p in self.children(world, "Planes", "Plane"))
        kw["tubes"] = tuple(
            self.read_cylinder(p, Tube) for p in self.children(world, "Tubes", "Cylinder")
        )
        kw["shafts"] = tuple(
            self.read_cylinder(p, Shaft) for p in self.children(world, "Shafts", "Cylinder")
        )
        kw["meshes"] = tuple(self.read_mesh(p) for p in self.children(world, "Meshes", "Mesh"))
        screw_prim = world.GetChild("Screw")
        kw["fibres"] = tuple(
            self.read_fibre(p, screw_prim) for p in self.children(world, "Fibres", "BasisCurves")
        )
        fills = []
        for fp in self.children(world, "Fills", "Scope"):
            fills.append(
                self.fields(
                    fp, ParticleFill, _FILL_FIELDS, material=self.material_ref(fp, NS + "material")
                )
            )
            self.check_unknown(fp)
        kw["fills"] = tuple(fills)
        if screw_prim:
            mats = {fld: self.material_ref(screw_prim, NS + attr) for fld, attr in _SCREW_MATERIALS}
            kw["screw"] = self.fields(screw_prim, ScrewDesign, _SCREW_FIELDS, **mats)
            self.check_unknown(screw_prim)
        return Scene(**kw)

    def read_physics_scene(self, ps: Any) -> dict[str, Any]:
        out: dict[str, Any] = {}
        g = self.get(ps, NS + "gravity", "double3", required=False, dim=_LEN)
        gdir = self.get(ps, "physics:gravityDirection", "float3", required=False)
        gmag = self.get(ps, "physics:gravityMagnitude", "float", required=False, dim=_LEN)
        twin = None
        if gdir is not None and gmag is not None and math.isfinite(gmag) and gmag >= 0:
            n = math.sqrt(sum(x * x for x in gdir))
            if n > 0:
                twin = tuple(gmag * x / n for x in gdir)
        if g is not None:
            if twin is not None:
                self.agree(ps, NS + "gravity", g, twin, "physics:gravityDirection/Magnitude")
            out["gravity"] = g
        elif twin is not None:
            out["gravity"] = twin
        dur = self.get(ps, NS + "duration", "double", required=False)
        if dur is not None:
            out["duration"] = dur
        out["time_step"] = self.fields(ps, TimeStep, _TIME_STEP_FIELDS)
        out["settings"] = self.fields(ps, Settings, _SETTINGS_FIELDS + _SETTINGS_OPTIONAL_FIELDS)
        out["output"] = self.fields(ps, Output, _OUTPUT_FIELDS)
        self.check_unknown(ps)
        return out

    def read_material(self, mp: Any) -> Material:
        density = self.get(mp, NS + "density", "double", required=False, dim=_DENSITY)
        twin = self.get(mp, "physics:density", "float", required=False, dim=_DENSITY)
        if density is None and twin is None:
            raise self.err(
                mp,
                "physics:density",
                None,
                "an authored density (physics:density or warpscrew:density)",
            )
        if density is not None and twin is not None:
            self.agree(mp, NS + "density", density, twin, "physics:density")
        m = self.fields(
            mp,
            Material,
            _MATERIAL_FIELDS,
            name=self.name(mp),
            density=density if density is not None else twin,
        )
        self.check_unknown(mp)
        return m

    def read_spheres(self, world: Any) -> Spheres:
        pos, rad, vel, ang, mat = [], [], [], [], []
        for bp in self.children(world, "Spheres", "Points"):
            p = self.get_array(bp, NS + "positions", 3, double=True, dim=_LEN)
            p_twin = self.get_array(bp, "points", 3, double=False, dim=_LEN)
            r = self.get_array(bp, NS + "radii", 1, double=True, dim=_LEN)
            w_twin = self.get_array(bp, "widths", 1, double=False, dim=_LEN)
            if p is None:
                p = p_twin
            elif p_twin is not None:
                self.agree(bp, NS + "positions", p, p_twin, "points")
            if p is None:
                raise self.err(bp, NS + "positions", None, "authored positions (or points)")
            n = len(p)
            if r is None:
                if w_twin is None:
                    raise self.err(bp, NS + "radii", None, "authored radii (or widths)")
                r = 0.5 * w_twin
            elif w_twin is not None:
                self.agree(bp, NS + "radii", 2.0 * r, w_twin, "widths")
            v = self.get_array(bp, NS + "velocities", 3, double=True, dim=_LEN)
            if v is None:
                v = self.get_array(bp, "velocities", 3, double=False, dim=_LEN)
            w = self.get_array(bp, NS + "angularVelocities", 3, double=True)
            v = np.zeros((n, 3)) if v is None else v
            w = np.zeros((n, 3)) if w is None else w
            for nm, arr in (("radii", r), ("velocities", v), ("angularVelocities", w)):
                if len(arr) != n:
                    raise self.err(bp, NS + nm, f"{len(arr)} values", f"{n} (one per point)")
            m = self.bound_material(bp)
            self.check_unknown(bp)
            pos.append(p)
            rad.append(r)
            vel.append(v)
            ang.append(w)
            mat.extend([m] * n)
        if not mat:
            return Spheres.empty()
        return Spheres(
            np.concatenate(pos),
            np.concatenate(rad),
            np.concatenate(vel),
            np.concatenate(ang),
            tuple(mat),
        )

    def read_plane(self, pp: Any) -> Plane:
        # placement is checked in authored units, before scaling
        point_u = self.get(pp, NS + "point", "double3")
        normal = self.get(pp, NS + "normal", "double3")
        n = np.asarray(normal)
        if np.linalg.norm(n) < 1e-12:
            raise self.err(pp, NS + "normal", normal, "a non-zero direction")
        self.placement(pp, np.asarray(point_u), n / np.linalg.norm(n))
        point = tuple(self.units.scale(x, _LEN) for x in point_u)
        plane = Plane(point, normal, self.bound_material(pp), self.name(pp))
        self.check_unknown(pp)
        return plane

    def read_mesh(self, mp: Any) -> MeshWall:
        """A UsdGeom.Mesh under /World/Meshes (points, faceVertexCounts, faceVertexIndices;
        polygons fan-triangulated) or, with ``warpscrew:meshFile``, an STL / OBJ file in the
        scene file's folder tree (resolved relative to it; anything outside is refused). Both
        are in the stage's length unit, which must then be authored (USD's fallback, 0.01 m,
        would silently scale a CAD file in metres or millimetres). No xformOps: the points
        are the geometry (warpscrew/mesh_io.py)."""
        from pxr import UsdGeom

        from .mesh_io import read_mesh_file, triangulate

        ent = f"mesh <{mp.GetPath()}>"
        if not UsdGeom.StageHasAuthoredMetersPerUnit(self.stage):
            raise SceneError(
                "stage", "metersPerUnit", None,
                "an authored metersPerUnit in a scene with meshes (mesh points and STL/OBJ "
                "files carry no unit; USD's fallback of 0.01 m would scale them silently)",
            )  # fmt: skip
        if UsdGeom.Xformable(mp).GetOrderedXformOps():
            raise self.err(mp, "xformOpOrder", "<authored>", "no transform (bake it into points)")
        attr = self._attr(mp, NS + "meshFile")
        if attr is not None:
            asset = attr.Get()
            rel = getattr(asset, "path", asset)
            if not isinstance(rel, str) or not rel:
                raise self.err(mp, NS + "meshFile", rel, "an asset path to a .stl or .obj file")
            folder = Path(self.source).resolve().parent
            path = (folder / rel).resolve()
            if not path.is_relative_to(folder):
                raise self.err(
                    mp, NS + "meshFile", rel, f"a file inside the scene's folder {folder}"
                )
            vertices_u, triangles = read_mesh_file(str(path), ent)
            vertices = self.units.scale_array(vertices_u, _LEN)
        else:
            vertices = self.get_array(mp, "points", 3, double=False, dim=_LEN)
            exact = self.get_array(mp, NS + "points", 3, double=True, dim=_LEN)
            if exact is not None:  # the writer's float64 twin wins (module docstring)
                if vertices is None or exact.shape != vertices.shape:
                    raise self.err(mp, NS + "points", exact.shape, "the shape of points")
                vertices = exact
            counts = self._attr(mp, "faceVertexCounts")
            indices = self._attr(mp, "faceVertexIndices")
            if vertices is None or counts is None or indices is None:
                raise self.err(
                    mp, "points", None,
                    "authored points, faceVertexCounts and faceVertexIndices (or "
                    "warpscrew:meshFile)",
                )  # fmt: skip
            triangles = triangulate(np.asarray(counts.Get()), np.asarray(indices.Get()), ent)
        omega = self.get(mp, NS + "angularVelocity", "double", required=False, default=0.0)
        rpm = self.get(mp, NS + "rpm", "double", required=False)
        if rpm is not None:
            omega = 2.0 * math.pi * rpm / 60.0
        mesh = MeshWall(
            vertices=np.asarray(vertices, dtype=np.float64),
            triangles=np.asarray(triangles, dtype=np.int64),
            material=self.bound_material(mp),
            name=self.name(mp),
            axis_point=self.get(
                mp, NS + "axisPoint", "double3", required=False, default=(0.0, 0.0, 0.0), dim=_LEN
            ),
            axis=self.get(mp, NS + "axis", "double3", required=False, default=(0.0, 0.0, 1.0)),
            angular_velocity=omega,
            velocity=self.get(
                mp, NS + "velocity", "double3", required=False, default=(0.0, 0.0, 0.0), dim=_LEN
            ),
            start_time=self.get(mp, NS + "startTime", "double", required=False, default=0.0),
            closed=self.get(mp, NS + "closed", "bool", required=False, default=False),
        )
        self.check_unknown(mp)
        mesh.validate()  # names the bad triangle by index
        return mesh

    def read_cylinder(self, cp: Any, cls: type) -> Tube | Shaft:
        origin_u = self.get(cp, NS + "origin", "double3")
        axis = self.get(cp, NS + "axis", "double3")
        radius = self.get(cp, "radius", "double", dim=_LEN)
        length_u = self.get(cp, "height", "double")
        a = np.asarray(axis)
        if np.linalg.norm(a) < 1e-12:
            raise self.err(cp, NS + "axis", axis, "a non-zero direction")
        u = a / np.linalg.norm(a)
        self.placement(cp, np.asarray(origin_u) + 0.5 * length_u * u, u)
        origin = tuple(self.units.scale(x, _LEN) for x in origin_u)
        kw = dict(
            origin=origin,
            axis=axis,
            radius=radius,
            length=self.units.scale(length_u, _LEN),
            material=self.bound_material(cp),
            name=self.name(cp),
        )
        if cls is Shaft:
            omega = self.get(cp, NS + "angularVelocity", "double", required=False)
            twin = self.get(cp, "physics:angularVelocity", "float3", required=False)
            if twin is not None:
                t = np.asarray(twin)
                along = float(t @ u)
                if np.linalg.norm(t - along * u) > 1e-5 * max(1.0, abs(along)):
                    raise self.err(
                        cp,
                        "physics:angularVelocity",
                        twin,
                        f"a rotation about the shaft axis {u.tolist()} [deg/s]",
                    )
                if omega is None:
                    omega = math.radians(along)
                else:
                    self.agree(
                        cp,
                        NS + "angularVelocity",
                        math.degrees(omega),
                        along,
                        "physics:angularVelocity",
                    )
            kw["angular_velocity"] = 0.0 if omega is None else omega
        obj = cls(**kw)
        self.check_unknown(cp)
        return obj

    def read_fibre(self, fp: Any, screw_prim: Any) -> Fibre:
        root_u = self.get(fp, NS + "root", "double3")
        direction = self.get(fp, NS + "direction", "double3")
        length_u = self.get(fp, NS + "length", "double")
        d = np.asarray(direction)
        if np.linalg.norm(d) < 1e-12:
            raise self.err(fp, NS + "direction", direction, "a non-zero direction")
        twin = self.get_array(fp, "points", 3, double=False)
        if twin is not None:
            r = np.asarray(root_u)
            expect = np.stack([r, r + length_u * d / np.linalg.norm(d)])
            self.agree(fp, NS + "root/direction/length", expect, twin, "points")
        defaults = Fibre.__dataclass_fields__
        carrier_prim = self.rel_target(fp, NS + "carrier", required=False)
        carrier = None
        if carrier_prim is not None:
            if screw_prim and carrier_prim.GetPath() == screw_prim.GetPath():
                carrier = "screw"
            elif carrier_prim.GetParent().GetName() == "Shafts":
                carrier = self.name(carrier_prim)
            else:
                raise self.err(
                    fp,
                    NS + "carrier",
                    str(carrier_prim.GetPath()),
                    "a shaft under /World/Shafts or /World/Screw",
                )
        f = Fibre(
            root=tuple(self.units.scale(x, _LEN) for x in root_u),
            direction=direction,
            length=self.units.scale(length_u, _LEN),
            diameter=self.get(fp, NS + "diameter", "double", dim=_LEN),
            material=self.bound_material(fp),
            segments=self.get(
                fp, NS + "segments", "int", required=False, default=defaults["segments"].default
            ),
            damping=self.get(
                fp, NS + "damping", "double", required=False, default=defaults["damping"].default
            ),
            clamped=self.get(
                fp, NS + "clamped", "bool", required=False, default=defaults["clamped"].default
            ),
            carrier=carrier,
        )
        self.check_unknown(fp)
        return f
