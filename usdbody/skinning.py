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
    then ``p'[v] = [p[v], 1] @ A[v]``; blending the matrices first costs one gather of
    4x3 blocks per influence and one small matmul per vertex.
    """
    p = np.asarray(points, dtype=np.float64)
    if geom_bind_transform is not None:
        g = np.asarray(geom_bind_transform, dtype=np.float64)
        p = p @ g[:3, :3] + g[3, :3]
    affine = np.ascontiguousarray(np.asarray(skin_transforms, dtype=np.float64)[:, :, :3])  # (m, 4, 3)
    w = np.asarray(joint_weights, dtype=np.float64)
    idx = np.asarray(joint_indices)
    blended = np.einsum("vk,vkrc->vrc", w, affine[idx])  # (n, 4, 3)
    return np.einsum("vr,vrc->vc", p, blended[:, :3, :]) + blended[:, 3, :]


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
