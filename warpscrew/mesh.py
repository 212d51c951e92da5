"""Triangle-mesh walls' orchestration: :func:`attach_meshes` gives a :class:`MeshSet` where the
scene has ``meshes`` (else None: nothing of it is compiled or launched, and a scene without
meshes runs exactly the kernels it ran before). Per force pass (:meth:`MeshSet.add_loads`,
after the wall, pair and bond loads): a moving mesh's points are placed at the current time
(kernels/mesh_contact.py ``mesh_move_points``) and its BVH refitted (``wp.Mesh.refit``), then
each mesh's contact kernel adds its loads and swaps its history slots.

Not yet supported with meshes (refused with a SceneError): an open feed, a particle sort that
renumbers particles (``settings.particle_sort`` other than off/auto; auto is off), the energy
ledger, JKR cohesion on a mesh's material pair. Checkpoints carry the history slots
(:meth:`MeshSet.state_arrays`). CUDA / CPU step graphs are off in a scene with meshes (the
refit is a host call).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from .errors import SceneError

if TYPE_CHECKING:
    from .simulation import Simulation


def _refuse(sim: Simulation) -> None:
    scene = sim.scene
    s = scene.settings
    if sim.model.feed is not None:
        raise SceneError("screw", "feed", "open", "'closed' in a scene with meshes")
    if s.particle_sort not in ("off", "auto"):
        raise SceneError(
            "settings", "particle_sort", s.particle_sort,
            "'off' or 'auto' in a scene with meshes (their contact slots are per particle)",
        )  # fmt: skip
    if s.energy_ledger:
        raise SceneError(
            "settings", "energy_ledger", True, "False in a scene with meshes (not accounted yet)"
        )
    mesh_materials = {m.material for m in scene.meshes}
    for it in scene.interactions:
        if it.cohesion_energy > 0.0 and mesh_materials & set(it.key):
            raise SceneError(
                f"interaction {it.material_a!r}/{it.material_b!r}", "cohesion_energy",
                it.cohesion_energy, "0 for a pair with a mesh's material (no JKR mesh law yet)",
            )  # fmt: skip


def attach_meshes(sim: Simulation) -> MeshSet | None:
    """The scene's mesh walls on the simulation's device, or None without meshes."""
    if not sim.scene.meshes:
        return None
    _refuse(sim)
    _check_wall_speed(sim)
    return MeshSet(sim)


def _check_wall_speed(sim: Simulation) -> None:
    """A moving mesh's fastest point, |omega| rho_max + |v| [m/s] (rho_max: the farthest vertex
    from the axis, the axis moving with v), may move at most MAX_STEP_FRACTION of the smallest
    sphere radius per step, the rule the particles' own guard applies (Simulation): a faster
    wall (a thin paddle at a high tip speed) could pass through a sphere within a step."""
    from .simulation import MAX_STEP_FRACTION

    if not sim.model.particle_count:
        return
    r_min = float(sim.model.particle_radius_min)
    for m in sim.scene.meshes:
        if not m.moving:
            continue
        a = np.asarray(m.axis, dtype=np.float64)
        rel = m.vertices - np.asarray(m.axis_point, dtype=np.float64)
        rho = float(np.linalg.norm(rel - np.outer(rel @ a, a), axis=1).max())
        speed = abs(m.angular_velocity) * rho + float(np.linalg.norm(m.velocity))
        if speed * sim.dt > MAX_STEP_FRACTION * r_min:
            raise SceneError(
                f"mesh {m.name!r}", "angular_velocity" if m.angular_velocity else "velocity",
                m.angular_velocity if m.angular_velocity else m.velocity,
                f"a wall speed (here {speed:.3g} m/s at its fastest point) that moves at most "
                f"{MAX_STEP_FRACTION} of the smallest radius {r_min:.3g} m per step of "
                f"{sim.dt:.3g} s, so that no sphere tunnels through it: lower time_step.dt "
                f"below {MAX_STEP_FRACTION * r_min / speed:.3g} s",
            )  # fmt: skip


class MeshSet:
    """Device meshes, their history slots and their per-particle axis moments."""

    def __init__(self, sim: Simulation) -> None:
        from .kernels.mesh_contact import MESH_SLOTS, MeshParams, make_mesh_contact_kernel

        scene, md = sim.scene, sim.model
        s = scene.settings
        n = md.particle_count
        self.walls = scene.meshes
        self.names = [m.name for m in scene.meshes]
        self.kernel = make_mesh_contact_kernel(
            s.tangential_model, s.rolling_model != "none", s.precision
        )
        self.meshes: list[wp.Mesh] = []
        self.params: list[MeshParams] = []
        self.rest: list[wp.array | None] = []
        self.slots: list[list[wp.array]] = []
        self.torque: list[wp.array] = []
        self.torque_sum: list[wp.array] = []
        with wp.ScopedDevice(sim.device):
            self.overflow = wp.zeros(1, dtype=int)
            for m in scene.meshes:
                points = wp.array(m.vertices.astype(np.float32), dtype=wp.vec3)
                indices = wp.array(m.triangles.astype(np.int32).ravel(), dtype=int)
                mesh = wp.Mesh(points=points, indices=indices)
                mp = MeshParams()
                mp.mesh = mesh.id
                mp.points = mesh.points
                mp.indices = mesh.indices
                mp.material = scene.material_index(m.material)
                mp.origin = wp.vec3(*m.axis_point)
                mp.axis = wp.vec3(*m.axis)
                mp.omega = float(m.angular_velocity)
                mp.velocity = wp.vec3(*m.velocity)
                mp.start_time = float(m.start_time)
                self.meshes.append(mesh)
                self.params.append(mp)
                self.rest.append(wp.array(m.vertices, dtype=wp.vec3d) if m.moving else None)
                k = max(n * MESH_SLOTS, 1)
                self.slots.append(
                    [
                        wp.full(k, -1, dtype=int),
                        wp.zeros(k, dtype=wp.vec3),
                        wp.full(k, -1, dtype=int),
                        wp.zeros(k, dtype=wp.vec3),
                    ]
                )
                self.torque.append(wp.zeros(max(n, 1), dtype=wp.float64))
                self.torque_sum.append(wp.zeros(max(n, 1), dtype=wp.float64))
                self._check_start(sim, m.name, mesh)

    def _check_start(self, sim: Simulation, name: str, mesh: wp.Mesh) -> None:
        """Refuse spheres (explicit or filled) that start more than the preflight's
        OVERLAP_TOLERANCE of their radius into a mesh, naming the worst one."""
        from .kernels.mesh_contact import mesh_start_overlap
        from .preflight import OVERLAP_TOLERANCE

        init = sim.model.init
        n = len(init.radius)
        if not n:
            return
        frac = wp.zeros(n, dtype=float)
        wp.launch(
            mesh_start_overlap,
            n,
            inputs=[
                mesh.id,
                wp.array(init.position.astype(np.float32), dtype=wp.vec3),
                wp.array(init.radius.astype(np.float32), dtype=float),
            ],
            outputs=[frac],
        )
        f = frac.numpy()
        bad = np.flatnonzero(f > OVERLAP_TOLERANCE)
        if bad.size:
            i = int(bad[np.argmax(f[bad])])
            raise SceneError(
                f"sphere {i}", "position", tuple(float(v) for v in init.position[i]),
                f"a sphere clear of the walls (at most {OVERLAP_TOLERANCE:.0%} of its radius "
                f"in contact); it starts {f[i]:.1%} of its radius {float(init.radius[i]):.3g} m "
                f"into mesh {name!r} ({bad.size} such sphere(s); move them, or keep fills "
                "clear of the mesh)",
            )  # fmt: skip

    def _place(self, sim: Simulation, k: int) -> None:
        """A moving mesh's points at the state's time, and its BVH refitted."""
        from .kernels.mesh_contact import mesh_move_points

        m, rest = self.walls[k], self.rest[k]
        if rest is None:
            return
        wp.launch(
            mesh_move_points,
            rest.shape[0],
            inputs=[
                rest,
                wp.vec3d(*m.axis_point),
                wp.vec3d(*m.axis),
                wp.float64(m.angular_velocity),
                wp.vec3d(*m.velocity),
                wp.float64(m.start_time),
                sim.state.time,
            ],
            outputs=[self.meshes[k].points],
            device=sim.device,
        )
        self.meshes[k].refit()

    def add_loads(self, sim: Simulation, dt: float) -> None:
        """Add every mesh's contact loads to the particle sums (module docstring)."""
        st, md = sim.state, sim.model
        n = md.particle_count
        if not n:
            return
        for k in range(len(self.meshes)):
            self._place(sim, k)
            tri_in, spring_in, tri_out, spring_out = self.slots[k]
            wp.launch(
                self.kernel,
                n,
                inputs=[
                    md.particle_radius,
                    md.particle_mass,
                    md.particle_material,
                    md.pairs,
                    self.params[k],
                    st.particle_position,
                    st.particle_velocity,
                    st.particle_angular_velocity,
                    st.time,
                    tri_in,
                    spring_in,
                    float(dt),
                ],
                outputs=[
                    tri_out,
                    spring_out,
                    st.particle_force,
                    st.particle_torque,
                    st.particle_rolling,
                    st.particle_contacts,
                    self.torque[k],
                    self.torque_sum[k],
                    self.overflow,
                ],
                device=sim.device,
            )
            self.slots[k] = [tri_out, spring_out, tri_in, spring_in]

    def index(self, name: str | int) -> int:
        if isinstance(name, int):
            return name
        if name not in self.names:
            raise SceneError("meshes", "name", name, "one of " + ", ".join(map(repr, self.names)))
        return self.names.index(name)

    def axis_moment(self, name: str | int = 0) -> float:
        """The particles' moment on mesh ``name`` about its axis [N m] at the last force pass
        (the shafts' convention: sum over contacts of ((c - o) x (-F)) . a, F the force on the
        sphere), summed in float64 in particle order; the drive must supply its negative."""
        return float(np.sum(self.torque[self.index(name)].numpy(), dtype=np.float64))

    def probe_values(self, steps: int) -> dict[str, float]:
        """Per turning mesh, ``mesh_drive_torque_<name>`` [N m]: the torque its drive delivers,
        minus the particles' mean axis moment over the last ``steps`` force passes (the shaft
        probe's rule, warpscrew/probes.py), in the sense of rotation (a resisting load is
        positive). The sums restart."""
        out: dict[str, float] = {}
        for k, m in enumerate(self.walls):
            if m.angular_velocity == 0.0:
                continue
            key = f"mesh_drive_torque_{m.name}"
            if not steps:  # the t = 0 frame: no pass averaged yet (as for the shaft)
                out[key] = 0.0
                continue
            acc = float(np.sum(self.torque_sum[k].numpy(), dtype=np.float64))
            self.torque_sum[k].zero_()
            sense = 1.0 if m.angular_velocity > 0 else -1.0
            out[key] = -sense * acc / steps + 0.0
        return out

    def state_arrays(self) -> dict[str, np.ndarray]:
        """What a checkpoint needs to resume bitwise: each mesh's current history slots
        (triangle, spring), its last axis moments and their frame sum, and the overflow count."""
        out = {"overflow": self.overflow.numpy()}
        for k in range(len(self.meshes)):
            out[f"mesh{k}_triangle"] = self.slots[k][0].numpy()
            out[f"mesh{k}_spring"] = self.slots[k][1].numpy()
            out[f"mesh{k}_torque"] = self.torque[k].numpy()
            out[f"mesh{k}_torque_sum"] = self.torque_sum[k].numpy()
        return out

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_arrays` (a moving mesh's points follow at the next force pass)."""
        self.overflow.assign(np.asarray(arrays["overflow"]))
        for k in range(len(self.meshes)):
            self.slots[k][0].assign(np.asarray(arrays[f"mesh{k}_triangle"]))
            self.slots[k][1].assign(np.asarray(arrays[f"mesh{k}_spring"]))
            self.torque[k].assign(np.asarray(arrays[f"mesh{k}_torque"]))
            self.torque_sum[k].assign(np.asarray(arrays[f"mesh{k}_torque_sum"]))

    def contacts_over_capacity(self) -> int:
        """Contact-steps that found every history slot taken (they ran with zero spring)."""
        return int(self.overflow.numpy()[0])
