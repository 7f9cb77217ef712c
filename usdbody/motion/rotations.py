"""Rotation matrices for motions: principal axes, Euler orders, Blender's XYZ Euler, and the nearest rotation.

Row-vector 4x4 matrices as in :mod:`usdbody.types`.

Euler conventions: BVH rotation channels compose in the order listed (``Zrotation Xrotation
Yrotation`` is ``Rz Rx Ry`` for column vectors, the Y rotation applied first); MPFB2 pose files set
Blender pose bones' ``rotation_euler`` in mode ``XYZ`` (``Rz Ry Rx``, X first) in each bone's own
rest frame (+Y along the bone), and Blender's pose is ``rest_local @ basis`` (column vectors), i.e.
``basis_row @ rest_local_row`` here.
"""

from __future__ import annotations

import numpy as np


def axis_rotation(axis: str, angle) -> np.ndarray:
    """Row-vector rotations about a principal axis, right-handed: ``v @ R`` turns ``v`` by ``angle``.

    angle : (...) radians. Returns (..., 3, 3).
    """
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis.lower()]
    k = 3 - i - j
    out[..., k, k] = 1.0
    out[..., i, i], out[..., i, j], out[..., j, i], out[..., j, j] = c, s, -s, c
    return out


def euler_rotation(angles, order: str) -> np.ndarray:
    """Row-vector matrix of an Euler rotation whose column-vector matrix is ``R_o0 R_o1 R_o2``.

    angles : (..., 3) radians, one per letter of ``order`` (e.g. ``"ZXY"``, BVH channel order).
    The last letter's rotation is applied first. Returns (..., 3, 3).
    """
    angles = np.asarray(angles, dtype=np.float64)
    m = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    # (R0 R1 R2)^T = R2^T R1^T R0^T, and a row-vector matrix is the transpose of a column one.
    for k in range(len(order)):
        m = axis_rotation(order[k], angles[..., k]) @ m
    return m


def blender_euler_xyz(angles) -> np.ndarray:
    """Blender's ``Euler(angles, 'XYZ').to_matrix()`` as a row-vector matrix. angles : (..., 3)."""
    a = np.asarray(angles, dtype=np.float64)
    return euler_rotation(a[..., ::-1], "ZYX")


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> the nearest proper rotations (polar factor), removing scale and round-off."""
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    flip = np.linalg.det(r) < 0
    if np.any(flip):
        u = u.copy()
        u[flip, :, -1] *= -1
        r = u @ vt
    return r


def compose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """rotation (..., 3, 3), translation (..., 3) -> (..., 4, 4) row-vector matrices."""
    rotation = np.asarray(rotation, dtype=np.float64)
    out = np.zeros(rotation.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotation
    out[..., 3, :3] = translation
    out[..., 3, 3] = 1.0
    return out
