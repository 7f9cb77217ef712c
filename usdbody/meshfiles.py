"""OBJ and PLY files of bodies in template vertex order: reading (via trimesh) and OBJ writing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import write_text
from .errors import InputError, OutputError, TopologyError
from .limits import check_finite32

MESH_SUFFIXES = (".obj", ".ply")


def fan_triangles(counts: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons.

    counts : (n_faces,) int ; indices : (n_corners,) int
    Returns (n_triangles, 3) int64: polygon (v0, v1, ..., vk) -> (v0, vi, vi+1).
    """
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n_tri = counts - 2
    face = np.repeat(np.arange(len(counts)), n_tri)
    local = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    s = starts[face]
    return np.stack([indices[s], indices[s + local + 1], indices[s + local + 2]], axis=1)


def _canonical(tris: np.ndarray) -> np.ndarray:
    """Triangles as sorted vertex triples, rows sorted: independent of corner order and face order."""
    t = np.sort(np.asarray(tris, dtype=np.int64), axis=1)
    return t[np.lexsort(t.T[::-1])]


def _first_difference(faces: np.ndarray, expected: np.ndarray, template) -> str:
    """Name the first template face whose triangles the file lacks."""
    have = {tuple(t) for t in np.sort(faces, axis=1).tolist()}
    tri_face = np.repeat(np.arange(len(template.face_vertex_counts)), np.asarray(template.face_vertex_counts) - 2)
    for k, tri in enumerate(np.sort(expected, axis=1).tolist()):
        if tuple(tri) not in have:
            f = int(tri_face[k])
            start = int(np.sum(template.face_vertex_counts[:f]))
            corners = template.face_vertex_indices[start:start + template.face_vertex_counts[f]].tolist()
            return f"template face {f} (vertices {corners}) is missing"
    return "the same triangles appear a different number of times"


def _reader_problem(exc: Exception) -> str:
    """What a trimesh loader's exception means for the user (trimesh reports by Python exception)."""
    if isinstance(exc, KeyError):
        return f"its header lacks the vertex property {exc}; expected x, y and z"
    if isinstance(exc, (ValueError, IndexError)) and ("broadcast" in str(exc) or "reshape" in str(exc)):
        return "malformed or truncated: its element counts do not match the data"
    return f"malformed or truncated: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"


def read_mesh_points(path, template, scale: float = 1.0, up: str = "y") -> np.ndarray:
    """Points of an OBJ/PLY body in template order, in metres, Y-up.

    path : file ; template : usdbody.types.Template (for the vertex count and faces)
    scale : metres per file unit ; up : the file's up axis, "y" or "z"
    Returns (n_vertices, 3) float64.
    """
    import trimesh

    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(f"{path}: expected an .obj or .ply file, got {path.suffix or 'no suffix'!r}")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        # process=False and maintain_order=True: never merge or reorder vertices.
        mesh = trimesh.load(str(path), process=False, maintain_order=True, force="mesh")
    except Exception as exc:
        raise InputError(f"{path}: cannot be read as a mesh ({_reader_problem(exc)})") from None
    verts = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        raise TopologyError(f"{path}: has no faces ({len(verts)} vertices read; expected the template's "
                            f"{template.n_vertices} vertices with faces; is the file truncated?)")
    if len(verts) != template.n_vertices:
        raise TopologyError(f"{path}: has {len(verts)} vertices, expected the template's {template.n_vertices}")
    expected = fan_triangles(template.face_vertex_counts, template.face_vertex_indices)
    if faces.shape != expected.shape or not np.array_equal(_canonical(faces), _canonical(expected)):
        raise TopologyError(f"{path}: faces differ from the template's ({len(faces)} triangles found, "
                            f"{len(expected)} expected after triangulating the template; "
                            f"{_first_difference(faces, expected, template)})")
    if not np.isfinite(verts).all():
        bad = int(np.argmax(~np.isfinite(verts).all(axis=1)))
        raise InputError(f"{path}: vertex {bad} has a non-finite coordinate {verts[bad].tolist()}")
    with np.errstate(over="ignore"):  # an overflow is reported by check_finite32, not as a numpy warning
        pts = check_finite32(verts * float(scale), f"{path}: vertex coordinates (times the scale {scale:g})")
    if up.lower() == "z":
        pts = np.stack([pts[:, 0], pts[:, 2], -pts[:, 1]], axis=1)
    elif up.lower() != "y":
        raise InputError(f"up axis {up!r}: expected 'y' or 'z'")
    return pts


def write_obj(path, points: np.ndarray, counts: np.ndarray, indices: np.ndarray, name: str = "body") -> Path:
    """Write an OBJ (polygons as authored, vertex order kept) atomically.

    points : (n_vertices, 3) float64 metres ; counts : (n_faces,) ; indices : (n_corners,)
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"{path}: output folder {folder} does not exist")
    lines = [f"# usdbody body {name}, metres, Y up\n", f"o {name}\n"]
    lines.extend("v %.9g %.9g %.9g\n" % tuple(p) for p in np.asarray(points, dtype=np.float64))
    idx = np.asarray(indices, dtype=np.int64) + 1
    starts = np.concatenate([[0], np.cumsum(counts)])
    lines.extend("f " + " ".join(map(str, idx[a:b])) + "\n" for a, b in zip(starts[:-1], starts[1:]))
    write_text(path, "".join(lines))
    return path
