"""warpscrew: DEM of screw conveyors with flexible fibre blades, on NVIDIA Warp.

Public contract (see ``README.md``)::

    import warpscrew as ws
    scene = ws.load_scene("flexible_screw")
    sim = ws.Simulation(scene, device="cpu")
    sim.run(duration=0.01, record="run.rrd")
"""

from __future__ import annotations

from typing import Any

from .builder import SceneBuilder
from .errors import CapacityError, CheckpointError, SceneError, StabilityError, WarpscrewError
from .scene import (
    Fibre,
    Interaction,
    Material,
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


def _version() -> str:
    """The installed distribution's version: pyproject.toml's ``version``, the one place it is
    written."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("warpscrew")
    except PackageNotFoundError:  # pragma: no cover - a source tree that was never installed
        return "0+unknown"


__all__ = [
    "CapacityError",
    "CheckpointError",
    "Fibre",
    "Interaction",
    "Material",
    "Output",
    "ParticleFill",
    "Plane",
    "Scene",
    "SceneBuilder",
    "SceneError",
    "ScrewDesign",
    "Settings",
    "Shaft",
    "Simulation",
    "Spheres",
    "StabilityError",
    "TimeStep",
    "Tube",
    "WarpscrewError",
    "load_scene",
]


def load_scene(path_or_name: str, **kwargs: Any) -> Scene:
    """Load a packaged scene by name (``"flexible_screw"``) or a ``.usda/.usd/.usdc`` path."""
    from .usd_io import load_scene as _load

    return _load(path_or_name, **kwargs)


def __getattr__(name: str) -> Any:
    # Simulation imports Warp; keep `import warpscrew` light for scene work and the CLI.
    if name == "__version__":  # read from the package metadata once asked (0.1 s)
        value = globals()["__version__"] = _version()
        return value
    if name == "Simulation":
        from .simulation import Simulation

        return Simulation
    raise AttributeError(f"module 'warpscrew' has no attribute {name!r}")
