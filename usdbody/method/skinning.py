"""Forward kinematics and linear-blend skinning, vectorised, in UsdSkel's conventions.

Matrices are row-vector 4x4 (USD): ``p' = p @ M``. UsdSkel skins a point ``p`` of a
mesh as::

    p_skel  = p @ geomBindTransform
    p'      = sum_k w[v, k] * p_skel @ inverse(bind[j_k]) @ world[j_k]

where ``world`` are the skeleton-space joint matrices of the current pose, obtained
from parent-local matrices by forward kinematics.
"""

from __future__ import annotations

import numpy as np

from ..types import FrozenCache


def forward_kinematics(local: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Concatenate parent-local joint matrices into skeleton-space ones.

    local : (..., n_joints, 4, 4) float64
        parent-local matrices (the root's is relative to the skeleton).
    parents : (n_joints,) int
        parent index per joint, -1 for roots; parents precede children.

    Returns world : (..., n_joints, 4, 4) with ``world[j] = local[j] @ world[parents[j]]``.
    """
    local = np.asarray(local, dtype=np.float64)
    world = np.empty_like(local)
    for j, p in enumerate(np.asarray(parents)):
        # A Python loop over joints (tens), never over vertices.
        world[..., j, :, :] = local[..., j, :, :] if p < 0 else local[..., j, :, :] @ world[..., p, :, :]
    return world


def local_from_world(world: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Inverse of :func:`forward_kinematics`.

    world : (..., n_joints, 4, 4) float64 ; parents : (n_joints,) int
    Returns local : (..., n_joints, 4, 4) with ``local[j] = world[j] @ inv(world[parents[j]])``.
    """
    world = np.asarray(world, dtype=np.float64)
    parents = np.asarray(parents)
    local = world.copy()
    has_parent = parents >= 0
    if has_parent.any():
        inv_parent = np.linalg.inv(world[..., parents[has_parent], :, :])
        local[..., has_parent, :, :] = world[..., has_parent, :, :] @ inv_parent
    return local


def skinning_transforms(world: np.ndarray, bind: np.ndarray) -> np.ndarray:
    """Per-joint skinning matrices ``inv(bind[j]) @ world[j]``.

    world : (..., n_joints, 4, 4) ; bind : (n_joints, 4, 4)
    Returns (..., n_joints, 4, 4).
    """
    return np.linalg.inv(np.asarray(bind, dtype=np.float64)) @ np.asarray(world, dtype=np.float64)


def linear_blend_skinning(
    points: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    skin_transforms: np.ndarray,
    geom_bind_transform: np.ndarray | None = None,
) -> np.ndarray:
    """Skin points with blended joint matrices.

    points : (n_vertices, 3) float64
    joint_indices : (n_vertices, n_influences) int
    joint_weights : (n_vertices, n_influences) float64
        used as given (UsdSkel does not normalise either).
    skin_transforms : (n_joints, 4, 4) float64
        from :func:`skinning_transforms`.
    geom_bind_transform : (4, 4) float64 or None

    Returns skinned points : (n_vertices, 3) float64.

    The blend is ``A[v] = sum_k w[v,k] * S[j[v,k], :, :3]`` (a 4x3 affine per vertex),
    then ``p'[v] = [p[v], 1] @ A[v]``. Both steps are sparse products, summing in that order:
    a (n_vertices, n_joints) weight matrix times the (n_joints, 12) affines, then a (n_vertices,
    4 n_vertices) matrix of homogeneous points times the (4 n_vertices, 3) blended rows. Both
    matrices are cached for read-only inputs (a Template's), so a pose costs the two products.
    """
    skinner = _skinner(points, joint_indices, joint_weights, geom_bind_transform)
    return skinner(np.asarray(skin_transforms, dtype=np.float64))


class _Skinner:
    """One body's skin as two sparse matrices: weights (n, m) and homogeneous points (n, 4n)."""

    def __init__(self, points, joint_indices, joint_weights, geom_bind_transform):
        from scipy.sparse import csr_matrix  # not at import: modules that never skin need no scipy.sparse

        p = np.asarray(points, dtype=np.float64)
        if geom_bind_transform is not None:
            g = np.asarray(geom_bind_transform, dtype=np.float64)
            p = p @ g[:3, :3] + g[3, :3]
        idx = np.asarray(joint_indices)
        w = np.asarray(joint_weights, dtype=np.float64)
        n, k = idx.shape
        self.n = n
        self.n_joints = int(idx.max()) + 1 if idx.size else 1
        # Padding influences (weight 0: over half of a MakeHuman body's four) would add exact
        # zeros; leaving them out halves the blend's work.
        used = w != 0.0
        indptr = np.concatenate([[0], np.cumsum(used.sum(axis=1))]).astype(np.int64)
        self.weights = csr_matrix((w[used], idx[used].astype(np.int64), indptr), shape=(n, self.n_joints))
        homogeneous = np.ones((n, 4))
        homogeneous[:, :3] = p
        self.points = csr_matrix((homogeneous.reshape(-1), np.arange(4 * n), np.arange(0, 4 * n + 1, 4)),
                                 shape=(n, 4 * n))

    def __call__(self, skin_transforms):
        m = skin_transforms.shape[0]
        if m < self.n_joints:
            raise IndexError(f"joint index {self.n_joints - 1} is out of bounds for {m} skinning transforms")
        affine = np.ascontiguousarray(skin_transforms[: self.n_joints, :, :3]).reshape(-1, 12)
        blended = self.weights @ affine  # (n, 12): rows 0..3 of each vertex's 4x3 affine
        return self.points @ blended.reshape(4 * self.n, 3)


_SKINNERS = FrozenCache(16)


def _skinner(points, joint_indices, joint_weights, geom_bind_transform) -> _Skinner:
    arrays = (points, joint_indices, joint_weights, geom_bind_transform)
    return _SKINNERS.get(arrays, lambda: _Skinner(*arrays))


def skin_pose(template, local_pose: np.ndarray, points: np.ndarray | None = None) -> np.ndarray:
    """Skin a template (or its points override) for one pose of parent-local matrices.

    template : usdbody.types.Template
    local_pose : (n_joints, 4, 4) float64
    points : (n_vertices, 3) float64 or None (default: the template's rest points)

    Returns (n_vertices, 3) float64.
    """
    rig = template.rig
    world = forward_kinematics(local_pose, rig.parents)
    return linear_blend_skinning(
        template.points if points is None else points,
        template.joint_indices,
        template.joint_weights,
        skinning_transforms(world, rig.bind_transforms),
        template.geom_bind_transform,
    )


def weighted_joints(template) -> np.ndarray:
    """(m,) bool: joints that carry nonzero skin weight on at least one vertex of ``template``
    (a usdbody.types.Template: joint_indices and joint_weights (n, k), n_joints m)."""
    total = np.zeros(template.n_joints)
    np.add.at(total, template.joint_indices.ravel(), np.abs(template.joint_weights).ravel())
    return total > 0
