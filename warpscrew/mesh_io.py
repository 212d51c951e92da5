"""Triangle-mesh walls on the host: validation and STL / OBJ readers (numpy only).

:func:`validate_mesh` checks a :class:`~warpscrew.scene.MeshWall`'s arrays on entry: finite
vertices, in-range indices, no degenerate triangle (its area below ``DEGENERATE_AREA`` times the
square of the mesh's bounding-box diagonal, named by index) and, where the mesh says
``closed=True``, a closed 2-manifold (every edge shared by exactly two triangles, with opposite
orientations).

:func:`read_mesh_file` parses ASCII or binary STL and OBJ (``v`` and ``f`` records; polygons are
fan-triangulated, as Blender and trimesh do for convex faces). Hostile input is bounded before
parsing: the file size is at most ``MAX_MESH_FILE_BYTES``, a binary STL's triangle count must
match its size exactly (84 + 50 n bytes), and the triangle count at most ``MAX_TRIANGLES``.
Units are the file's own: the caller scales by ``metersPerUnit`` (warpscrew/usd_io.py).
"""

from __future__ import annotations

import os
import struct

import numpy as np

from .errors import SceneError

# a triangle whose area is below this fraction of diag^2 (diag: the mesh's bounding-box diagonal)
# is degenerate: its normal is then noise in float32 (area ~ eps32 * diag^2)
DEGENERATE_AREA = 1.0e-10
MAX_MESH_FILE_BYTES = 512 * 1024 * 1024
MAX_TRIANGLES = 20_000_000


def validate_mesh(
    entity: str, vertices: np.ndarray, triangles: np.ndarray, closed: bool = False
) -> None:
    """Raise SceneError naming the first bad vertex / triangle / edge of a mesh.

    vertices: (V, 3) float [m]; triangles: (T, 3) int, indices into vertices.
    """
    v = np.asarray(vertices)
    t = np.asarray(triangles)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise SceneError(entity, "vertices", v.shape, "an array of shape (V >= 3, 3)")
    if t.ndim != 2 or t.shape[1] != 3 or t.shape[0] < 1:
        raise SceneError(entity, "triangles", t.shape, "an array of shape (T >= 1, 3)")
    if t.shape[0] > MAX_TRIANGLES:
        raise SceneError(entity, "triangles", t.shape[0], f"at most {MAX_TRIANGLES} triangles")
    if not np.issubdtype(t.dtype, np.integer):
        raise SceneError(entity, "triangles", str(t.dtype), "integer vertex indices")
    bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
    if bad.size:
        k = int(bad[0])
        raise SceneError(f"{entity} vertex {k}", "position", tuple(v[k]), "three finite numbers")
    bad = np.flatnonzero(((t < 0) | (t >= v.shape[0])).any(axis=1))
    if bad.size:
        k = int(bad[0])
        raise SceneError(
            f"{entity} triangle {k}", "indices", tuple(int(x) for x in t[k]),
            f"vertex indices in [0, {v.shape[0]})",
        )  # fmt: skip
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    bad = np.flatnonzero(~(area > DEGENERATE_AREA * diag * diag))
    if bad.size:
        k = int(bad[0])
        raise SceneError(
            f"{entity} triangle {k}", "area", float(area[k]),
            f"a non-degenerate triangle (area > {DEGENERATE_AREA:g} x diag^2 = "
            f"{DEGENERATE_AREA * diag * diag:.3g} m^2; vertices {tuple(int(x) for x in t[k])})",
        )  # fmt: skip
    if closed:
        check_closed(entity, t)


def check_closed(entity: str, triangles: np.ndarray) -> None:
    """A closed, consistently oriented 2-manifold: each directed edge (a, b) once, and its
    reverse (b, a) once (so every undirected edge has exactly two triangles)."""
    t = np.asarray(triangles, dtype=np.int64)
    directed = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    tri_of = np.tile(np.arange(t.shape[0]), 3)
    key = directed[:, 0] * (int(t.max()) + 1) + directed[:, 1]
    uniq, first, counts = np.unique(key, return_index=True, return_counts=True)
    if (counts > 1).any():
        k = int(first[np.flatnonzero(counts > 1)[0]])
        raise SceneError(
            f"{entity} triangle {int(tri_of[k])}", "edge", tuple(int(x) for x in directed[k]),
            "a closed manifold mesh (this directed edge is used by more than one triangle: "
            "non-manifold or inconsistently oriented)",
        )  # fmt: skip
    reverse = directed[:, 1] * (int(t.max()) + 1) + directed[:, 0]
    missing = np.flatnonzero(~np.isin(reverse, uniq))
    if missing.size:
        k = int(missing[0])
        raise SceneError(
            f"{entity} triangle {int(tri_of[k])}", "edge", tuple(int(x) for x in directed[k]),
            "a closed manifold mesh (this edge has no neighbouring triangle: the mesh is open)",
        )  # fmt: skip


def _file_size(path: str, entity: str) -> int:
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise SceneError(entity, "meshFile", path, f"a readable file ({exc})") from None
    if size > MAX_MESH_FILE_BYTES:
        raise SceneError(entity, "meshFile size", size, f"at most {MAX_MESH_FILE_BYTES} B")
    return size


def read_stl(path: str, entity: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float64, triangles (T, 3) int64) of an ASCII or binary STL; the three
    corners of each facet become vertices, welded where bitwise equal (so shared edges are
    shared indices and the closed-mesh test sees them)."""
    size = _file_size(path, entity)
    with open(path, "rb") as fh:
        data = fh.read()
    corners = None
    if size >= 84:
        (n,) = struct.unpack_from("<I", data, 80)
        if 84 + 50 * n == size:  # binary: the size decides, not the "solid" header word
            rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
            corners = np.frombuffer(data, dtype=rec, count=n, offset=84)["v"].astype(np.float64)
    if corners is None:
        text = data.decode("ascii", errors="strict") if data.isascii() else None
        if text is None or not text.lstrip().lower().startswith("solid"):
            raise SceneError(
                entity, "meshFile", path,
                "an ASCII STL ('solid ...') or a binary STL of 84 + 50 n bytes",
            )  # fmt: skip
        words = text.split()
        idx = [k for k, w in enumerate(words) if w.lower() == "vertex"]
        if not idx or len(idx) % 3:
            raise SceneError(entity, "meshFile", path, "an STL with 3 vertices per facet")
        try:
            corners = np.array(
                [[float(words[k + 1]), float(words[k + 2]), float(words[k + 3])] for k in idx]
            ).reshape(-1, 3, 3)
        except (ValueError, IndexError):
            raise SceneError(entity, "meshFile", path, "'vertex x y z' with 3 numbers") from None
    flat = corners.reshape(-1, 3)
    vertices, inverse = np.unique(flat, axis=0, return_inverse=True)
    return vertices, inverse.reshape(-1, 3).astype(np.int64)


def read_obj(path: str, entity: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of a Wavefront OBJ: ``v x y z`` and ``f a b c ...`` records
    (1-based or negative indices, ``a/b/c`` forms take the vertex); polygons fan-triangulated."""
    _file_size(path, entity)
    verts: list[list[float]] = []
    tris: list[list[int]] = []
    with open(path, encoding="utf-8", errors="strict") as fh:
        for line_no, line in enumerate(fh, 1):
            parts = line.split()
            if not parts:
                continue
            try:
                if parts[0] == "v":
                    verts.append([float(parts[1]), float(parts[2]), float(parts[3])])
                elif parts[0] == "f":
                    ids = []
                    for p in parts[1:]:
                        k = int(p.split("/")[0])
                        ids.append(k - 1 if k > 0 else len(verts) + k)
                    if len(ids) < 3:
                        raise ValueError
                    tris.extend([ids[0], ids[j], ids[j + 1]] for j in range(1, len(ids) - 1))
            except (ValueError, IndexError):
                raise SceneError(
                    entity, f"meshFile line {line_no}", line.strip()[:60],
                    "'v x y z' or 'f i j k ...' with valid numbers",
                ) from None  # fmt: skip
            if len(tris) > MAX_TRIANGLES:
                raise SceneError(entity, "meshFile", path, f"at most {MAX_TRIANGLES} triangles")
    vertices = np.array(verts, dtype=np.float64).reshape(-1, 3)
    return vertices, np.array(tris, dtype=np.int64).reshape(-1, 3)


def read_mesh_file(path: str, entity: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """STL (``.stl``) or OBJ (``.obj``) by extension; anything else is refused."""
    ext = os.path.splitext(path)[1].lower()
    if ext == ".stl":
        return read_stl(path, entity)
    if ext == ".obj":
        return read_obj(path, entity)
    raise SceneError(entity, "meshFile", path, "a .stl or .obj file")


def triangulate(counts: np.ndarray, indices: np.ndarray, entity: str) -> np.ndarray:
    """Fan-triangulate USD faceVertexCounts / faceVertexIndices into (T, 3); faces of fewer
    than 3 vertices, or counts that do not add up to the index list, are refused."""
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    if (counts < 3).any():
        k = int(np.flatnonzero(counts < 3)[0])
        raise SceneError(f"{entity} face {k}", "faceVertexCounts", int(counts[k]), ">= 3")
    if int(counts.sum()) != indices.size:
        raise SceneError(
            entity, "faceVertexIndices", indices.size, f"sum(faceVertexCounts) = {counts.sum()}"
        )
    if (counts == 3).all():
        return indices.reshape(-1, 3)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out = [
        [indices[s], indices[s + j], indices[s + j + 1]]
        for s, c in zip(starts, counts, strict=True)
        for j in range(1, c - 1)
    ]
    return np.array(out, dtype=np.int64)
