"""Linear-blend skinning about regressed joints: pose a rest shape, its Jacobians, and unpose it.

A rest shape ``x`` (template vertex order, dress pose) is posed by per-joint rotations ``R_j``
about its own joint centres ``c = regressor(x)``. Forward kinematics in the rest frame::

    G_j = G_parent(j) @ R_j            t_j = G_parent(j) @ (c_j - c_parent(j)) + t_parent(j)
    T_j(p) = G_j @ (p - c_j) + t_j     (column vectors; the root keeps t = c)

and each vertex blends the joints' maps with the template's skin weights,
``y_v = A_v x_v + b_v`` with ``A_v = sum_k w_vk G_jk`` and ``b_v = sum_k w_vk (t_jk - G_jk c_jk)``.
Only the skeleton's hierarchy, skin weights and regressor are used, so the same code poses any
body of the template's topology; unposing inverts each vertex's 3x3 blend.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Joints the fit may turn (by leaf name, when the template has them): the limbs. Posture of the
# spine, neck and head varies between people and the shape prior carries it; turning those joints
# too lets the pose absorb shape, which unposing then gets wrong. Fingers and toes stay at the
# dress pose; the pelvis is covered by the rigid placement.
POSED_JOINTS = ("upperarm_l", "lowerarm_l", "hand_l", "upperarm_r", "lowerarm_r", "hand_r",
                "thigh_l", "calf_l", "foot_l", "thigh_r", "calf_r", "foot_r")


def rotation_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues: rotvec (..., 3) radians -> (..., 3, 3)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    theta = np.linalg.norm(rotvec, axis=-1)[..., None, None]
    k = np.divide(rotvec, theta[..., 0], out=np.zeros_like(rotvec), where=theta[..., 0] > 0)
    kx = np.zeros(rotvec.shape[:-1] + (3, 3))
    kx[..., 0, 1], kx[..., 0, 2], kx[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    kx = kx - np.swapaxes(kx, -1, -2)
    return np.eye(3) + np.sin(theta) * kx + (1 - np.cos(theta)) * (kx @ kx)


def rotation_vector(rot: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotation_matrix` for angles below pi: (..., 3, 3) -> (..., 3)."""
    rot = np.asarray(rot, dtype=np.float64)
    cos = np.clip((np.trace(rot, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)
    theta = np.arccos(cos)
    axis = np.stack([rot[..., 2, 1] - rot[..., 1, 2], rot[..., 0, 2] - rot[..., 2, 0], rot[..., 1, 0] - rot[..., 0, 1]], -1)
    s = np.sin(theta)
    scale = np.where(s > 1e-9, theta / np.maximum(2 * s, 1e-300), 0.5)
    return axis * scale[..., None]


@dataclass(frozen=True, eq=False)
class Skinning:
    """What posing needs from a template.

    parents : (m,) int64 ; joint_indices : (n, k) int64 ; joint_weights : (n, k) float64
    regressor_indices, regressor_weights : (m, s) or None (then joints are skin-weighted centroids)
    posed : (p,) int64 indices of the joints the fit may turn
    subtree : (p, m) bool, joint j is posed joint i or one of its descendants
    """

    parents: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    regressor_indices: np.ndarray | None
    regressor_weights: np.ndarray | None
    posed: np.ndarray
    subtree: np.ndarray

    @classmethod
    def from_template(cls, template, posed_names=POSED_JOINTS) -> "Skinning":
        parents = np.asarray(template.rig.parents, dtype=np.int64)
        names = template.rig.joint_names
        posed = np.array([names.index(n) for n in posed_names if n in names], dtype=np.int64)
        m = len(parents)
        sub = np.zeros((len(posed), m), bool)
        for i, j in enumerate(posed):
            sub[i, j] = True
            for k in range(j + 1, m):
                sub[i, k] = parents[k] >= 0 and sub[i, parents[k]]
        reg = template.joint_regressor
        return cls(parents, np.asarray(template.joint_indices, dtype=np.int64),
                   np.asarray(template.joint_weights, dtype=np.float64),
                   None if reg is None else np.asarray(reg.indices, dtype=np.int64),
                   None if reg is None else np.asarray(reg.weights, dtype=np.float64), posed, sub)

    @property
    def n_joints(self) -> int:
        return len(self.parents)

    def joints(self, rest: np.ndarray) -> np.ndarray:
        """Joint centres (m, 3) of a rest shape (n, 3)."""
        if self.regressor_indices is not None:
            return np.einsum("jkc,jk->jc", rest[self.regressor_indices], self.regressor_weights)
        total = np.zeros(self.n_joints)
        acc = np.zeros((self.n_joints, 3))
        np.add.at(total, self.joint_indices.ravel(), self.joint_weights.ravel())
        np.add.at(acc, self.joint_indices.ravel(), self.joint_weights.ravel()[:, None] * np.repeat(rest, self.joint_indices.shape[1], 0))
        out = acc / np.maximum(total, 1e-12)[:, None]
        for j, p in enumerate(self.parents):  # unweighted joints sit on their parent
            if total[j] <= 0:
                out[j] = out[p] if p >= 0 else rest.mean(axis=0)
        return out

    def world(self, local_rot: np.ndarray, centres: np.ndarray) -> tuple:
        """Forward kinematics.

        local_rot : (m, 3, 3) ; centres : (m, 3). Returns (G (m, 3, 3), t (m, 3)).
        """
        m = self.n_joints
        g = np.empty((m, 3, 3))
        t = np.empty((m, 3))
        for j, p in enumerate(self.parents):  # a loop over joints (tens), never over vertices
            if p < 0:
                g[j], t[j] = local_rot[j], centres[j]
            else:
                g[j] = g[p] @ local_rot[j]
                t[j] = g[p] @ (centres[j] - centres[p]) + t[p]
        return g, t

    def blend(self, g: np.ndarray, t: np.ndarray, centres: np.ndarray) -> tuple:
        """Per-vertex blended maps: A (n, 3, 3), b (n, 3) with y = A x + b."""
        w = self.joint_weights
        idx = self.joint_indices
        offs = t - np.einsum("jab,jb->ja", g, centres)
        a = np.einsum("vk,vkab->vab", w, g[idx])
        b = np.einsum("vk,vka->va", w, offs[idx])
        return a, b

    def pose(self, rest: np.ndarray, local_rot: np.ndarray) -> tuple:
        """Posed points (n, 3) and the blend (A, b, G, t, centres) used."""
        c = self.joints(rest)
        g, t = self.world(local_rot, c)
        a, b = self.blend(g, t, c)
        return np.einsum("vab,vb->va", a, rest) + b, (a, b, g, t, c)

    def unpose(self, posed: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Rest points (n, 3) whose blend (A, b) gives ``posed`` (n, 3)."""
        return np.linalg.solve(a, (posed - b)[..., None])[..., 0]

    def rotation_jacobian(self, rest: np.ndarray, g: np.ndarray, t: np.ndarray, centres: np.ndarray,
                          rows: np.ndarray | None = None) -> np.ndarray:
        """d posed_v / d delta_i, for a world-frame rotation increment delta_i of each posed joint.

        Turning posed joint i by exp([delta]x) about its current position t_i moves every joint of
        its subtree's map the same way, so d y_v = delta x (sum_{k in sub(i)} w_vk (T_k(x_v) - t_i)).
        rest : (n, 3) ; rows : optional vertex subset (r,).
        Returns (r, 3, p, 3): J[v, :, i, :] = -[u_vi]x with u_vi that sum.
        """
        rows = np.arange(len(rest)) if rows is None else np.asarray(rows)
        idx = self.joint_indices[rows]
        w = self.joint_weights[rows]
        # T_k(x_v) for every influence k of vertex v: (r, k, 3)
        mapped = np.einsum("vkab,vkb->vka", g[idx], rest[rows][:, None, :] - centres[idx]) + t[idx]
        wk = w[None] * self.subtree[:, idx]  # (p, r, k)
        u = np.einsum("pvk,vka->vpa", wk, mapped) - wk.sum(axis=2).T[:, :, None] * t[self.posed][None]
        jac = np.zeros((len(rows), 3, len(self.posed), 3))
        # delta x u = -u x delta = -[u]x delta
        jac[:, 0, :, 1], jac[:, 0, :, 2] = u[:, :, 2], -u[:, :, 1]
        jac[:, 1, :, 0], jac[:, 1, :, 2] = -u[:, :, 2], u[:, :, 0]
        jac[:, 2, :, 0], jac[:, 2, :, 1] = u[:, :, 1], -u[:, :, 0]
        return jac

    def apply_increments(self, local_rot: np.ndarray, g: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """New local rotations (m, 3, 3) after world-frame increments delta (p, 3) of the posed joints."""
        out = local_rot.copy()
        for i, j in enumerate(self.posed):
            p = self.parents[j]
            gp = g[p] if p >= 0 else np.eye(3)
            out[j] = gp.T @ rotation_matrix(delta[i]) @ gp @ local_rot[j]
        return out
