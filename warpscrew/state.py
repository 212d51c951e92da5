"""State: everything that changes during a run, as device arrays.

Shapes: N particles, K contact capacity per particle, W wall history slots, S shafts.
particle_position (N,) vec3, or vec3d with ``settings.precision = "float64"`` [m], and
position_at_build (N,) of the same type (the positions at the last neighbour build);
particle_velocity/angular_velocity (N,) vec3 [m/s, rad/s] (float32 in both precisions:
kernels/precision.py);
neighbour_index (N*K,) int (3 j + image + 1), neighbour_count (N,),
neighbour_spring (N*K,) vec3 [m], particle-major (entry k of particle i at i K + k) or
slot-major (at k N + i; ``settings.neighbour_layout``, kernels/neighbours.py ``list_slot``);
checkpoints and host code see them particle-major through :func:`list_rows`;
wall_spring (N*W,) vec3 [m]; shaft_torque (N*S,) float64 [N m s / dt] accumulated per step;
time (1,) float64 [s] (the device's sum of dt, for ramps and the rigid helicoid's angle; the
host keeps step_count * dt).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from .model import Model


def slot_stride(capacity: int, rows: int, slot_major: bool) -> wp.vec2i:
    """The ``slot_stride`` of a contact list of ``rows`` particles and ``capacity`` entries
    each (kernels/neighbours.py ``list_slot``): (K, 1) particle-major, (1, N) slot-major."""
    return wp.vec2i(1, rows) if slot_major else wp.vec2i(capacity, 1)


def list_rows(flat: np.ndarray, rows: int, capacity: int, slot_major: bool) -> np.ndarray:
    """A contact-list array (rows * capacity, ...) as (rows, capacity, ...), whichever its
    layout (a view where it can be)."""
    rest = flat.shape[1:]
    if slot_major:
        return flat[: rows * capacity].reshape(capacity, rows, *rest).swapaxes(0, 1)
    return flat[: rows * capacity].reshape(rows, capacity, *rest)


def list_flat(rows_array: np.ndarray, slot_major: bool) -> np.ndarray:
    """Inverse of :func:`list_rows`: (rows, capacity, ...) to the flat array of the layout."""
    a = rows_array.swapaxes(0, 1) if slot_major else rows_array
    return np.ascontiguousarray(a).reshape(-1, *rows_array.shape[2:])


class State:
    def __init__(self, model: Model, capacity: int) -> None:
        n = model.particle_count
        init = model.init
        with wp.ScopedDevice(model.device):
            self.particle_position = wp.array(
                init.position.astype(model.position_dtype), dtype=model.position_vec
            )
            self.particle_velocity = wp.array(init.velocity.astype(np.float32), dtype=wp.vec3)
            self.particle_angular_velocity = wp.array(
                init.angular_velocity.astype(np.float32), dtype=wp.vec3
            )
            self.particle_force = wp.zeros(n, dtype=wp.vec3)
            self.particle_torque = wp.zeros(n, dtype=wp.vec3)
            self.particle_rolling = wp.zeros(n, dtype=float)
            self.particle_contacts = wp.zeros(n, dtype=int)
            self.position_at_build = wp.zeros(n, dtype=model.position_vec)
            self.capacity = capacity
            self.neighbour_index = wp.zeros(max(n * capacity, 1), dtype=int)
            self.neighbour_count = wp.zeros(max(n, 1), dtype=int)
            self.neighbour_spring = wp.zeros(max(n * capacity, 1), dtype=wp.vec3)
            slots = model.walls.slot_count
            self.wall_spring = wp.zeros(max(n * slots, 1), dtype=wp.vec3)
            shafts = max(model.walls.shaft_count, 1)
            self.shaft_torque = wp.zeros(max(n * shafts, 1), dtype=wp.float64)
            self.time = wp.zeros(1, dtype=wp.float64)
            self.guard = wp.zeros(2, dtype=int)
            # (largest count past the capacity, a particle index, 1 where a count passed
            # 3/4 of the capacity: the lagged list reads grow the list at the next build)
            self.overflow = wp.zeros(3, dtype=int)
            self.rebuild_flag = wp.zeros(1, dtype=int)

    def arrays(self) -> dict[str, wp.array]:
        """All state arrays by name (for checkpoints)."""
        return {k: v for k, v in vars(self).items() if isinstance(v, wp.array)}


def row_array(owner: Any, key: Any) -> Any:
    """The array a :func:`particle_rows` entry names: ``owner[key]`` for a list owner (the
    fibre coupling's double buffers), else ``getattr(owner, key)``."""
    return owner[key] if isinstance(owner, list) else getattr(owner, key)


def particle_rows(sim: Any) -> list[tuple[str, Any, Any, int, int]]:
    """(name, owner, attribute or list index, rows per particle, fill value) of every array
    with a fixed number of entries per particle, in particle order: what an open feed's
    compaction (warpscrew/feed.py) and a spatial sort (Simulation._sort_particles) must move
    with the particles. The contact list (its partners are renamed too) is handled apart."""
    md, st = sim.model, sim.state
    out: list[tuple[str, Any, Any, int, int]] = [
        (f"model/{k}", md, k, 1, 0)
        for k in ("particle_radius", "particle_mass", "particle_inertia", "particle_material")
    ]
    out += [
        (k, st, k, 1, 0)
        for k in (
            "particle_position",
            "particle_velocity",
            "particle_angular_velocity",
            "particle_force",
            "particle_torque",
            "particle_rolling",
            "particle_contacts",
            "position_at_build",
        )
    ]
    out.append(("wall_spring", st, "wall_spring", md.walls.slot_count, 0))
    out.append(("shaft_torque", st, "shaft_torque", max(md.walls.shaft_count, 1), 0))
    cp = sim.fibres
    if cp is not None:
        for k in range(2):
            out.append((f"coupling/slot_segment_{k}", cp.slot_segment, k, cp.capacity, -1))
            out.append((f"coupling/spring_{k}", cp.spring, k, cp.capacity, 0))
    return out
