"""Sanity checks of a skinned body before usdbody computes with it: finite, invertible, consistent, non-degenerate.

One small function per rule; :func:`check_template` runs them all and raises UsdFormatError naming
the body, the joint or vertex, what was found and what was expected. Readers call it, so a corrupt
rig is refused before anything is measured, fitted, modified or written.
"""

from __future__ import annotations

import numpy as np

from .errors import UsdFormatError

SINGULAR_DET = 1e-12  # |det| of a bind transform's 3x3 part; joint frames are rotations (det 1)
WEIGHT_SUM_TOLERANCE = 1e-5  # as validate: UsdSkel does not normalise weights; float32 sums are good to ~1e-7
REST_BIND_TOLERANCE = 1e-3  # metres (and rotation entries): rest pose composed down the hierarchy vs bind
MIN_BODY_SIZE = 1e-3  # metres: a body whose extent is smaller along any axis is degenerate
MAX_COORDINATE = 1e5  # metres: farther from its origin, a point is corrupt data, not part of a body


def _first(mask) -> int:
    return int(np.flatnonzero(np.asarray(mask).ravel())[0])


def check_points(points: np.ndarray, where: str) -> None:
    """points : (n, 3). Finite, within MAX_COORDINATE of the origin, and spanning at least MIN_BODY_SIZE
    along every axis."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or not len(p):
        raise UsdFormatError(f"{where}: points have shape {p.shape}, expected (n_vertices, 3)")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        i = _first(bad)
        raise UsdFormatError(f"{where}: point {i} is {p[i].tolist()}; expected finite coordinates")
    far = np.abs(p).max(axis=1) > MAX_COORDINATE
    if far.any():
        i = _first(far)
        raise UsdFormatError(f"{where}: point {i} is {p[i].tolist()}, {np.abs(p[i]).max():.3g} m from the origin; "
                             f"expected a body within {MAX_COORDINATE:g} m")
    span = p.max(axis=0) - p.min(axis=0)
    if (span < MIN_BODY_SIZE).any():
        raise UsdFormatError(f"{where}: the body is degenerate (its points span {np.round(span, 6).tolist()} m "
                             f"along x, y, z); expected a body, not a point, line or plane")


def _invertible(m: np.ndarray) -> np.ndarray:
    """m : (n, 4, 4) -> (n,) bool, finite with a non-singular 3x3 part."""
    finite = np.isfinite(m).all(axis=(1, 2))
    det = np.zeros(len(m))
    det[finite] = np.linalg.det(m[finite][:, :3, :3])
    return finite & (np.abs(det) > SINGULAR_DET)


def check_bind_transforms(rig, where: str) -> None:
    """Every bind transform finite and invertible; every rest transform finite and invertible."""
    for name, m in (("bindTransforms", rig.bind_transforms), ("restTransforms", rig.rest_transforms)):
        ok = _invertible(np.asarray(m, dtype=np.float64))
        if not ok.all():
            j = _first(~ok)
            why = "non-finite" if not np.isfinite(m[j]).all() else "singular"
            raise UsdFormatError(f"{where}: {name}[{j}] (joint {rig.joint_paths[j]!r}) is {why}; "
                                 f"expected a finite, invertible joint matrix")


def check_rest_matches_bind(rig, where: str) -> None:
    """restTransforms composed down the hierarchy give the bindTransforms (the dress pose usdbody needs)."""
    rest = np.asarray(rig.rest_transforms, dtype=np.float64)
    world = np.empty_like(rest)
    for j, p in enumerate(rig.parents):
        world[j] = rest[j] if p < 0 else rest[j] @ world[p]
    err = np.abs(world - rig.bind_transforms).max(axis=(1, 2))
    if not np.all(err <= REST_BIND_TOLERANCE):
        j = int(np.argmax(err))
        raise UsdFormatError(f"{where}: restTransforms composed through the hierarchy differ from bindTransforms "
                             f"at joint {rig.joint_paths[j]!r} by {err[j]:.3g}; expected the rest pose to be the "
                             f"bind (dress) pose")


def check_influences(joint_indices: np.ndarray, joint_weights: np.ndarray, n_joints: int, where: str) -> None:
    """joint_indices, joint_weights : (n, k). Indices in [0, n_joints), weights finite, >= 0, rows summing to 1."""
    ji = np.asarray(joint_indices)
    jw = np.asarray(joint_weights, dtype=np.float64)
    bad = (ji < 0) | (ji >= n_joints)
    if bad.any():
        v = _first(bad.any(axis=1))
        raise UsdFormatError(f"{where}: vertex {v} has joint index {int(ji[v][bad[v]][0])}; expected 0..{n_joints - 1}")
    bad = ~np.isfinite(jw) | (jw < 0)
    if bad.any():
        v = _first(bad.any(axis=1))
        raise UsdFormatError(f"{where}: vertex {v} has joint weights {jw[v].tolist()}; expected finite, "
                             f"non-negative weights")
    sums = jw.sum(axis=1)
    off = np.abs(sums - 1.0) > WEIGHT_SUM_TOLERANCE
    if off.any():
        v = int(np.argmax(np.abs(sums - 1.0)))
        raise UsdFormatError(f"{where}: skin weights of vertex {v} sum to {sums[v]:.6g}, expected 1 "
                             f"({int(off.sum())} vertices off; UsdSkel does not normalise weights)")


def check_geom_bind(m: np.ndarray, where: str) -> None:
    """The geomBindTransform (4, 4): finite and invertible."""
    if not _invertible(np.asarray(m, dtype=np.float64)[None])[0]:
        raise UsdFormatError(f"{where}: geomBindTransform is {np.asarray(m).tolist()}; expected a finite, "
                             f"invertible matrix (identity when the mesh is authored in skeleton space)")


def check_regressor(regressor, n_vertices: int, n_joints: int, where: str) -> None:
    """A joint regressor's indices in range and weights finite, one row per joint."""
    if regressor is None:
        return
    idx, w = np.asarray(regressor.indices), np.asarray(regressor.weights, dtype=np.float64)
    if idx.shape != w.shape or len(idx) != n_joints:
        raise UsdFormatError(f"{where}: the joint regressor has {idx.shape} indices and {w.shape} weights; "
                             f"expected one row per joint ({n_joints})")
    if ((idx < 0) | (idx >= n_vertices)).any():
        raise UsdFormatError(f"{where}: the joint regressor names vertex {int(idx[(idx < 0) | (idx >= n_vertices)][0])}; "
                             f"expected 0..{n_vertices - 1}")
    if not np.isfinite(w).all():
        raise UsdFormatError(f"{where}: the joint regressor has non-finite weights")


def check_faces(counts: np.ndarray, indices: np.ndarray, n_vertices: int, where: str) -> None:
    """Face vertex counts >= 3 that add up to the indices, indices in [0, n_vertices)."""
    counts, indices = np.asarray(counts), np.asarray(indices)
    if (counts < 3).any() or int(counts.sum()) != len(indices):
        raise UsdFormatError(f"{where}: faceVertexCounts (sum {int(counts.sum())}) do not describe the "
                             f"{len(indices)} faceVertexIndices with faces of 3 or more corners")
    bad = (indices < 0) | (indices >= n_vertices)
    if bad.any():
        raise UsdFormatError(f"{where}: faceVertexIndices[{_first(bad)}] is {int(indices[bad][0])}; expected "
                             f"0..{n_vertices - 1}")


def check_template(t, where: str) -> None:
    """Every rule above for a usdbody.types.Template (a template or rigged body). Raises UsdFormatError."""
    check_points(t.points, where)
    check_faces(t.face_vertex_counts, t.face_vertex_indices, t.n_vertices, where)
    check_bind_transforms(t.rig, where)
    check_rest_matches_bind(t.rig, where)
    check_influences(t.joint_indices, t.joint_weights, t.n_joints, where)
    check_geom_bind(t.geom_bind_transform, where)
    check_regressor(t.joint_regressor, t.n_vertices, t.n_joints, where)
