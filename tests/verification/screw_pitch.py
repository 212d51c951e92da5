"""Shared test scene: one periodic 20-degree pitch of the default screw (a helper module,
not a test file)."""

from __future__ import annotations

import math

import warpscrew as ws


def screw_pitch(count: int = 150, segments: int = 4, every_steps: int = 50, **settings) -> ws.Scene:
    """The default screw cut to one periodic pitch P = pi D tan(20 deg), ``segments`` fibre
    segments, ``count`` particles, probe frames every ``every_steps`` steps; ``settings``
    are ``settings.<key>`` overrides."""
    base = ws.load_scene("flexible_screw")
    pitch = math.pi * base.screw.tube_diameter * math.tan(math.radians(20.0))
    over = {
        "screw.length": pitch,
        "screw.fibre_segments": segments,
        "fills.0.count": count,
        "output.every_steps": every_steps,
    }
    over.update({f"settings.{k}": v for k, v in settings.items()})
    return base.with_overrides(over)
