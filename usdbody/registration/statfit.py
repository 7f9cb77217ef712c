"""Shape, pose and placement fitted together: Gauss-Newton on the prior, the skinning and a rigid map."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .posing import Skinning, rotation_matrix, rotation_vector
from .prior import ShapePrior
from .surface import Surface, vertex_normals


@dataclass
class FitState:
    """The model in the scan's frame: ``y = R @ pose(prior.shape(c), local) + t`` (column vectors).

    coefficients : (K,) ; local : (m, 3, 3) parent-local rotations ; rotation : (3, 3) ; translation : (3,)
    """

    coefficients: np.ndarray
    local: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    cost: float = np.inf
    history: list = field(default_factory=list)

    def copy(self) -> "FitState":
        return FitState(self.coefficients.copy(), self.local.copy(), self.rotation.copy(), self.translation.copy(),
                        self.cost, list(self.history))


@dataclass(frozen=True)
class FitSettings:
    """Weights of the statistical fit (see :class:`StatisticalFit`)."""

    shape_weight: float = 0.02      # pull of one component SD, relative to a mean squared residual of noise^2
    pose_sd_deg: float = 10.0       # prior SD of each posed joint's rotation
    pose_weight: float = 0.5
    noise: float = 0.004            # m, residual scale of the data term
    tangential: float = 0.2         # weight of the point-to-point part next to point-to-plane
    normal_agreement: float = 0.2   # cos of the largest angle between matched normals
    cutoffs: tuple = (0.15, 0.10, 0.07, 0.05, 0.04, 0.03, 0.03, 0.025, 0.02, 0.02, 0.02, 0.02)  # run()'s default
    scan_samples: int = 12000
    landmark_weight: float = 20.0   # one landmark counts as this many surface residuals
    damping: float = 1e-3           # Marquardt: diagonal scaled by 1 + damping


def _skew_jac(u: np.ndarray) -> np.ndarray:
    """(n, 3) -> (n, 3, 3) = -[u]x, the Jacobian of delta x u with respect to delta."""
    j = np.zeros(u.shape[:-1] + (3, 3))
    j[..., 0, 1], j[..., 0, 2] = u[..., 2], -u[..., 1]
    j[..., 1, 0], j[..., 1, 2] = -u[..., 2], u[..., 0]
    j[..., 2, 0], j[..., 2, 1] = u[..., 1], -u[..., 0]
    return j


class StatisticalFit:
    """Fits a ShapePrior + Skinning + rigid map to one scan Surface by Gauss-Newton.

    Each step matches model vertices to scan vertices and scan samples to model vertices within a
    cut-off (normals agreeing), and minimises, linearised,

        sum_pairs w (n.(y - q))^2 + tangential^2 |y - q|^2) / noise^2      (both directions weigh 1/2)
        + shape_weight * sum_k (c_k / sd_k)^2 + pose_weight * sum_j |r_j|^2 / pose_sd^2
        + landmark_weight * mean-residual-normalised |y_l - q_l|^2          (when landmarks are given)

    with Cauchy weights w on the normal residual and Marquardt damping.
    """

    def __init__(self, prior: ShapePrior, skinning: Skinning, triangles: np.ndarray, settings: FitSettings,
                 vertex_subset: np.ndarray | None = None, landmarks: tuple | None = None):
        self.prior = prior
        self.skin = skinning
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.settings = settings
        n = prior.mean.shape[0]
        self.subset = np.arange(n) if vertex_subset is None else np.asarray(vertex_subset, dtype=np.int64)
        self.landmarks = landmarks  # (template vertex indices (L,), scan points (L, 3)) or None

    # ---------------------------------------------------------------- model evaluation
    def evaluate(self, state: FitState) -> dict:
        rest = self.prior.shape(state.coefficients)
        posed, (a, b, g, t, c) = self.skin.pose(rest, state.local)
        y = posed @ state.rotation.T + state.translation
        normals = vertex_normals(y, self.triangles)
        return {"rest": rest, "posed": posed, "y": y, "normals": normals, "a": a, "b": b, "g": g, "t": t, "c": c}

    def _jacobian(self, state: FitState, ev: dict, rows: np.ndarray) -> np.ndarray:
        """(len(rows), 3, P) d y / d (dc, joint increments, rigid rotation, translation)."""
        r0 = state.rotation
        a = ev["a"][rows]
        basis = self.prior.basis[:, rows, :]  # (K, r, 3)
        j_shape = np.einsum("ab,rbc,krc->rak", r0, a, basis)
        j_pose = self.skin.rotation_jacobian(ev["rest"], ev["g"], ev["t"], ev["c"], rows)
        p = j_pose.shape[2]
        j_pose = np.einsum("ab,rbpc->rapc", r0, j_pose).reshape(len(rows), 3, 3 * p)
        centre = self._centre
        j_rot = _skew_jac(ev["y"][rows] - centre)
        j_t = np.broadcast_to(np.eye(3), (len(rows), 3, 3))
        return np.concatenate([j_shape, j_pose, j_rot, j_t], axis=2)

    # ---------------------------------------------------------------- correspondences
    def correspondences(self, ev: dict, scan: Surface, scan_rows: np.ndarray, cutoff: float) -> tuple:
        """Pairs in both directions: (model vertex, target point, target normal, weight)."""
        s = self.settings
        y, nrm = ev["y"], ev["normals"]
        sub = self.subset
        d, j = scan.tree.query(y[sub], distance_upper_bound=cutoff)
        ok = np.isfinite(d)
        sj = np.minimum(j, len(scan.points) - 1)
        agree = np.einsum("ij,ij->i", nrm[sub], scan.normals[sj]) > s.normal_agreement
        ok &= agree
        v1, q1, n1 = sub[ok], scan.points[sj[ok]], scan.normals[sj[ok]]
        tree = cKDTree(y[sub])
        d2, k2 = tree.query(scan.points[scan_rows], distance_upper_bound=cutoff)
        ok2 = np.isfinite(d2)
        k2c = np.minimum(k2, len(sub) - 1)
        v2 = sub[k2c]
        ok2 &= np.einsum("ij,ij->i", nrm[v2], scan.normals[scan_rows]) > s.normal_agreement
        v2, q2, n2 = v2[ok2], scan.points[scan_rows[ok2]], nrm[v2[ok2]]
        # Both directions count equally however many samples each has.
        w1 = np.full(len(v1), 0.5 / max(len(v1), 1))
        w2 = np.full(len(v2), 0.5 / max(len(v2), 1))
        return (np.concatenate([v1, v2]), np.concatenate([q1, q2]), np.concatenate([n1, n2]),
                np.concatenate([w1, w2]), len(v1) / max(len(sub), 1), len(v2) / max(len(scan_rows), 1))

    # ---------------------------------------------------------------- one Gauss-Newton step
    def step(self, state: FitState, scan: Surface, scan_rows: np.ndarray, cutoff: float, shape: bool = True,
             pose: bool = True) -> FitState:
        s = self.settings
        ev = self.evaluate(state)
        self._centre = ev["y"].mean(axis=0)
        verts, q, n, w, share1, share2 = self.correspondences(ev, scan, scan_rows, cutoff)
        if len(verts) < 50:
            state = state.copy()
            state.cost = np.inf
            return state
        uniq, inv = np.unique(verts, return_inverse=True)
        jac = self._jacobian(state, ev, uniq)  # (u, 3, P)
        res = ev["y"][verts] - q  # (r, 3)
        rn = np.einsum("ij,ij->i", res, n)
        # Cauchy weights on the normal residual, on top of the cutoff.
        robust = 1.0 / (1.0 + (rn / (0.5 * cutoff)) ** 2)
        ww = w * robust / s.noise ** 2
        # Per residual the metric is w (n n^T + a^2 I); summed per model vertex it is one 3x3 each.
        metric = ww[:, None, None] * (n[:, :, None] * n[:, None, :] + s.tangential ** 2 * np.eye(3))
        m_v = np.zeros((len(uniq), 3, 3))
        np.add.at(m_v, inv, metric)
        mr = np.einsum("rab,rb->ra", metric, res)
        g_v = np.zeros((len(uniq), 3))
        np.add.at(g_v, inv, mr)
        mj = np.einsum("vab,vbp->vap", m_v, jac)
        h = jac.reshape(-1, jac.shape[2]).T @ mj.reshape(-1, jac.shape[2])
        g = np.einsum("vap,va->p", jac, g_v)
        data_cost = float(np.sum(mr * res))
        if self.landmarks is not None:
            lv, lq = self.landmarks
            jl = self._jacobian(state, ev, lv).reshape(-1, jac.shape[2])
            rl = (ev["y"][lv] - lq).ravel()
            wl = s.landmark_weight / max(len(verts), 1) / s.noise ** 2
            h += wl * jl.T @ jl
            g += wl * jl.T @ rl
            data_cost += float(wl * rl @ rl)
        k = self.prior.n_components
        p = len(self.skin.posed)
        reg = np.zeros(h.shape[0])
        target = np.zeros(h.shape[0])
        reg[:k] = s.shape_weight / self.prior.sd ** 2
        target[:k] = -state.coefficients
        sig = np.deg2rad(s.pose_sd_deg)
        for i, j in enumerate(self.skin.posed):
            par = self.skin.parents[j]
            gp = ev["g"][par] if par >= 0 else np.eye(3)
            # world-frame increment delta_i in the model frame; the local rotation vector is ~ gp^T (r + delta)
            reg[k + 3 * i:k + 3 * i + 3] = s.pose_weight / sig ** 2
            target[k + 3 * i:k + 3 * i + 3] = -(gp @ rotation_vector(state.local[j]))
        prior_cost = float(np.sum(reg * target ** 2))
        active = np.ones(h.shape[0], bool)
        if not shape:
            active[:k] = False
        if not pose:
            active[k:k + 3 * p] = False
        h[np.diag_indices_from(h)] += reg + 1e-12
        rhs = -g + reg * target
        ha = h[np.ix_(active, active)]
        # Levenberg damping keeps early steps, far from the optimum, from overshooting.
        ha[np.diag_indices_from(ha)] *= 1.0 + s.damping
        delta = np.zeros(h.shape[0])
        try:
            delta[active] = np.linalg.solve(ha, rhs[active])
        except np.linalg.LinAlgError:
            delta[active] = np.linalg.lstsq(ha, rhs[active], rcond=None)[0]
        new = state.copy()
        new.coefficients = state.coefficients + delta[:k]
        inc = delta[k:k + 3 * p].reshape(p, 3)
        # The increments were taken in the model frame (posed space) through r0 in the Jacobian.
        new.local = self.skin.apply_increments(state.local, ev["g"], inc)
        omega = delta[k + 3 * p:k + 3 * p + 3]
        dt = delta[k + 3 * p + 3:]
        e = rotation_matrix(omega)
        new.rotation = e @ state.rotation
        new.translation = e @ (state.translation - self._centre) + self._centre + dt
        new.cost = data_cost + prior_cost
        new.history = state.history + [(cutoff, data_cost, prior_cost, share1, share2)]
        return new

    def run(self, state: FitState, scan: Surface, scan_rows: np.ndarray, cutoffs=None, shape=True,
            pose=True) -> FitState:
        for cutoff in (self.settings.cutoffs if cutoffs is None else cutoffs):
            state = self.step(state, scan, scan_rows, cutoff, shape=shape, pose=pose)
            if not np.isfinite(state.cost):
                break
        return state


def symmetric_distance(y: np.ndarray, scan: Surface, scan_rows: np.ndarray, cap: float = 0.05) -> float:
    """Mean of capped closest-point distances model->scan and scan->model: a heading-independent score."""
    d1, _ = scan.tree.query(y)
    d2, _ = cKDTree(y).query(scan.points[scan_rows])
    return float(0.5 * (np.minimum(d1, cap).mean() + np.minimum(d2, cap).mean()))
