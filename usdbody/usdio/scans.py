"""Raw scans from OBJ, PLY or USD files: points in metres, Y up, and triangles, in the file's own topology."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..meshfiles import MESH_SUFFIXES, fan_triangles

USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
SCAN_SUFFIXES = MESH_SUFFIXES + USD_SUFFIXES


@dataclass(frozen=True, eq=False)
class Scan:
    """One scan as read.

    points : (n, 3) float64 metres, Y up ; triangles : (f, 3) int64
    to_file : (4, 4) row-vector matrix from these points back to the file's coordinates
    sha256 : checksum of the file's bytes ; units : how the file's units and axes were taken
    """

    name: str
    path: str
    points: np.ndarray
    triangles: np.ndarray
    to_file: np.ndarray
    sha256: str
    units: str


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _conversion(scale: float, up: str) -> np.ndarray:
    """Row-vector 4x4 taking file coordinates to metres, Y up."""
    k = np.eye(4) * float(scale)
    k[3, 3] = 1.0
    if up.lower() == "z":
        c = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
        k = c @ k
    elif up.lower() != "y":
        raise InputError(f"up axis {up!r}: expected 'y' or 'z'")
    return k


def _read_mesh_file(path: Path) -> tuple:
    import trimesh

    try:
        # process=False: keep the file's vertices as they are (no merging, no reordering).
        mesh = trimesh.load(str(path), process=False, force="mesh")
    except Exception as exc:
        raise InputError(f"{path}: cannot be read as a mesh ({type(exc).__name__}: {exc})") from None
    verts = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    return verts, faces


def _read_usd_mesh(path: Path) -> tuple:
    """World-space points of the stage's meshes (composed transforms, metersPerUnit, upAxis applied)."""
    from pxr import UsdGeom

    from . import stage as stage_io

    stage = stage_io.open_stage(path)
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh) and UsdGeom.Imageable(p).ComputeVisibility() !=
              UsdGeom.Tokens.invisible]
    if not meshes:
        raise InputError(f"{path}: holds no Mesh prim (expected a scanned body mesh)")
    k = stage_io.stage_to_metres_yup(stage)
    pts_all, tris_all, base = [], [], 0
    for prim in meshes:
        mesh = UsdGeom.Mesh(prim)
        pts = mesh.GetPointsAttr().Get()
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int64)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int64)
        if pts is None or len(pts) == 0 or len(counts) == 0:
            continue
        pts = np.asarray(pts, dtype=np.float64)
        if counts.min() < 3 or counts.sum() != len(indices):
            raise InputError(f"{path}: {prim.GetPath()} has malformed faces (faceVertexCounts do not match "
                             f"faceVertexIndices)")
        # Every transform UsdGeom composes, at rest, then metersPerUnit and upAxis (as bodies are read).
        what = f"{path}:{prim.GetPath()}"
        m = stage_io.check_affine(stage_io.local_to_internal(stage, prim, what), what)
        pts = stage_io.transform_points(pts, m)
        pts_all.append(pts)
        tris_all.append(fan_triangles(counts, indices) + base)
        base += len(pts)
    if not pts_all:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), k
    return np.concatenate(pts_all), np.concatenate(tris_all), k


def read_scan(path, mesh_scale: float = 1.0, mesh_up: str = "y") -> Scan:
    """Read a scan. OBJ/PLY coordinates are scaled by ``mesh_scale`` (metres per unit) and turned from
    ``mesh_up``; a USD file's own metersPerUnit, upAxis and transforms are honoured instead."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SCAN_SUFFIXES:
        raise InputError(f"{path}: expected an OBJ, PLY or USD scan, got {path.suffix or 'no suffix'!r}")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: is empty (expected a scanned body mesh)")
    if not (np.isfinite(mesh_scale) and mesh_scale > 0):
        raise InputError(f"--mesh-scale {mesh_scale}: expected a positive number of metres per file unit")
    if suffix in USD_SUFFIXES:
        if mesh_scale != 1.0 or mesh_up.lower() != "y":
            import warnings

            warnings.warn(f"{path}: --mesh-scale and --mesh-up apply to OBJ/PLY scans; a USD scan's own "
                          f"metersPerUnit and upAxis are used")
        pts, tris, k = _read_usd_mesh(path)
        units = "USD stage metersPerUnit and upAxis"
    else:
        verts, tris = _read_mesh_file(path)
        k = _conversion(mesh_scale, mesh_up)
        pts = verts @ k[:3, :3]
        units = f"mesh-scale {mesh_scale:g}, mesh-up {mesh_up.upper()}"
    if len(pts) == 0 or len(tris) == 0:
        raise InputError(f"{path}: has {len(pts)} vertices and {len(tris)} faces; expected a scanned body mesh "
                         f"(is the file empty or truncated?)")
    if not np.isfinite(pts).all():
        bad = int(np.argmax(~np.isfinite(pts).all(axis=1)))
        raise InputError(f"{path}: vertex {bad} has a non-finite coordinate")
    return Scan(path.stem, str(path), pts, tris, np.linalg.inv(k), file_sha256(path), units)
