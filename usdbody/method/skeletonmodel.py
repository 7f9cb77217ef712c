"""The linear skeleton model of a template: ``p' = b0 + A [T; s]``, its products and normal matrices.

:mod:`usdbody.method.bodyvector` states the model. Here ``A`` (3n x 6m) is never needed as a
matrix for one body or a few: every vertex has K influences, so ``A x`` is K gathers and
``A^T r`` is K bincounts over the joint ids, in numpy. Batches of many bodies (fitting a model)
use the same products as scipy.sparse matrices, built on first use, so a `modify` process, which
decomposes one body, never imports scipy (its import costs more than the work). The normal
matrices are dense (3m or 6m unknowns) and built from per-vertex blocks.

Array names: n vertices, m joints, K influences per vertex, b bodies.
"""

from __future__ import annotations

import functools

import numpy as np

SPARSE_FROM = 9
"""Batches of at least this many bodies go through scipy.sparse (faster for large batches)."""


class LinearSkeletonModel:
    """Per-template precomputation of ``p' = b0 + A [T; s]`` (skeleton space).

    centres : (m, 3) bind joint centres ; axes : (m, 3, 3) bind axes (rows) ; rest : (n, 3)
    idx : (n, K) int64 joint ids ; w : (n, K) skin weights
    g : (K, 3, n, 3) ``g[i, k, v] = w_vi u_vik axis_k(j_vi)``, u the vertex's coordinates in the
        joint's frame: vertex v's displacement per unit of s_{j_vi, k}
    b0 : (n, 3) ``sum_i w_vi c_{j_vi}``
    regressor : (m, n) dense joint regressor, or None
    Columns of A: ``T_{j,c}`` at ``3j + c``, ``s_{j,k}`` at ``3m + 3j + k``.
    """

    def __init__(self, centres, axes, rest, joint_indices, joint_weights, ridge: float, regressor=None):
        self.centres, self.axes, self.rest = centres, axes, rest
        self.idx = np.asarray(joint_indices).astype(np.int64)
        self.w = np.asarray(joint_weights, dtype=np.float64)
        self.n, self.k_inf = self.idx.shape
        self.m = centres.shape[0]
        self.ridge = float(ridge)
        self.b0 = np.einsum("vi,vic->vc", self.w, centres[self.idx])
        rel = rest[:, None, :] - centres[self.idx]  # (n, K, 3)
        u = np.einsum("vikc,vic->vik", axes[self.idx], rel)
        g = self.w[:, :, None, None] * u[:, :, :, None] * axes[self.idx]  # (n, K, k, c)
        self.g = np.ascontiguousarray(g.transpose(1, 2, 0, 3))  # (K, k, n, c)
        self.regressor = regressor
        # Vertex v's rows of A on its own 6K unknowns (T then s of each influence), for skinning
        # a few bodies as one gather and one stacked (1, 6K) @ (6K, 3) product per vertex.
        h = np.zeros((self.n, self.k_inf, 6, 3))
        for c in range(3):
            h[:, :, c, c] = self.w
        h[:, :, 3:, :] = g
        self.h = h.reshape(self.n, 6 * self.k_inf, 3)
        self.h_cols = (6 * self.idx[:, :, None] + np.arange(6)).ravel()  # into (m, 6) [T | s], flat

    # ------------------------------------------------------------------ products

    def _through(self, name: str, x: np.ndarray, width: int) -> np.ndarray:
        """A batch x (b, rows, 3) through the sparse matrix ``name``: -> (b, width, 3)."""
        b = x.shape[0]
        return (self._sparse[name] @ x.reshape(b, -1).T).T.reshape(b, width, 3)

    def _joint_sums(self, per_influence) -> np.ndarray:
        """(m, 3): the rows of ``per_influence(i)`` (n, 3), summed into joint ``idx[v, i]``."""
        out = np.zeros((self.m, 3))
        for i in range(self.k_inf):
            vals = per_influence(i)
            for c in range(3):
                out[:, c] += np.bincount(self.idx[:, i], vals[:, c], self.m)
        return out

    def skin_t(self, t: np.ndarray) -> np.ndarray:
        """``A_T T``: t (b, m, 3) -> (b, n, 3)."""
        if t.shape[0] >= SPARSE_FROM:
            return self._through("a_t", t, self.n)
        out = np.zeros((t.shape[0], self.n, 3))
        for i in range(self.k_inf):
            out += self.w[:, i, None] * t[:, self.idx[:, i]]
        return out

    def skin(self, t: np.ndarray, s: np.ndarray) -> np.ndarray:
        """``b0 + A [T; s]``: t, s (b, m, 3) -> skeleton-space points (b, n, 3)."""
        b = t.shape[0]
        if b >= SPARSE_FROM:
            return self.b0 + self._through("a_t", t, self.n) + self._through("a_s", s, self.n)
        out = np.empty((b, self.n, 3))
        for i in range(b):
            x = np.concatenate([t[i], s[i]], axis=1).ravel()  # (6m,)
            rows = np.take(x, self.h_cols).reshape(self.n, 1, 6 * self.k_inf)
            out[i] = self.b0 + np.matmul(rows, self.h)[:, 0]
        return out

    def at_r(self, r: np.ndarray) -> np.ndarray:
        """``A_T^T r``: r (b, n, 3) -> (b, m, 3)."""
        if r.shape[0] >= SPARSE_FROM:
            return self._through("a_t_T", r, self.m)
        return np.stack([self._joint_sums(lambda i: self.w[:, i, None] * rb) for rb in r])

    def as_r(self, r: np.ndarray) -> np.ndarray:
        """``A_s^T r``: r (b, n, 3) -> (b, m, 3)."""
        if r.shape[0] >= SPARSE_FROM:
            return self._through("a_s_T", r, self.m)
        return np.stack([self._joint_sums(lambda i: np.stack([np.einsum("vc,vc->v", self.g[i, k], rb)
                                                               for k in range(3)], axis=1))
                         for rb in r])

    def joints(self, qs: np.ndarray) -> np.ndarray:
        """The regressor's joints of skeleton-space bodies: qs (b, n, 3) -> (b, m, 3)."""
        b = qs.shape[0]
        if b >= SPARSE_FROM:  # the regressor is sparse: ~1,000 of n vertices per joint
            stacked = qs.transpose(1, 0, 2).reshape(self.n, 3 * b)
            return (self._sparse["regressor"] @ stacked).reshape(self.m, b, 3).transpose(1, 0, 2)
        return np.matmul(self.regressor, qs)

    # ------------------------------------------------------------------ normal equations

    def _blocks(self, with_t: bool) -> tuple:
        """Per-vertex design blocks: (e (n, 3, q), cols (n, q)) with q = K*3 (s only) or 2*K*3;
        vertex v's rows of A are ``e[v]`` on the columns ``cols[v]``."""
        n, kk, m = self.n, self.k_inf, self.m
        es = self.g.transpose(2, 3, 0, 1).reshape(n, 3, kk * 3)  # (n, c, (i, k))
        cs = (3 * m + 3 * self.idx[:, :, None] + np.arange(3)).reshape(n, kk * 3)
        if not with_t:
            return es, cs - 3 * m
        et = np.zeros((n, 3, kk, 3))
        for c in range(3):
            et[:, c, :, c] = self.w
        ct = (3 * self.idx[:, :, None] + np.arange(3)).reshape(n, kk * 3)
        return np.concatenate([et.reshape(n, 3, kk * 3), es], axis=2), np.concatenate([ct, cs], axis=1)

    def _normal(self, with_t: bool) -> np.ndarray:
        e, cols = self._blocks(with_t)
        size = 6 * self.m if with_t else 3 * self.m
        local = np.einsum("vca,vcb->vab", e, e)  # (n, q, q)
        flat = (cols[:, :, None] * size + cols[:, None, :]).ravel()
        normal = np.bincount(flat, local.ravel(), size * size).reshape(size, size)
        return normal + self.ridge * np.eye(size)

    @functools.cached_property
    def normal_s(self) -> np.ndarray:
        """(3m, 3m) ``A_s^T A_s + ridge I``."""
        return self._normal(False)

    @functools.cached_property
    def normal_full(self) -> np.ndarray:
        """(6m, 6m) ``A^T A + ridge I``; only templates without a joint regressor need it."""
        return self._normal(True)

    # ------------------------------------------------------------------ large batches

    @functools.cached_property
    def _sparse(self) -> dict:
        """A's blocks, their transposes and the regressor as scipy.sparse csr matrices, for large
    batches."""
        import scipy.sparse

        n, m, kk = self.n, self.m, self.k_inf
        rows = (3 * np.arange(n)[:, None, None] + np.arange(3)[None, None, :]).repeat(kk, 1)  # (n, K, c)
        cols = 3 * self.idx[:, :, None] + np.arange(3)[None, None, :]
        vals = np.broadcast_to(self.w[:, :, None], rows.shape)
        a_t = scipy.sparse.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * n, 3 * m))
        g = self.g.transpose(2, 0, 1, 3)  # (n, K, k, c)
        rows_s = np.broadcast_to(3 * np.arange(n)[:, None, None, None] + np.arange(3), g.shape)
        cols_s = np.broadcast_to(3 * self.idx[:, :, None, None] + np.arange(3)[:, None], g.shape)
        a_s = scipy.sparse.csr_matrix((g.ravel(), (rows_s.ravel(), cols_s.ravel())), shape=(3 * n, 3 * m))
        out = {"a_t": a_t, "a_s": a_s, "a_t_T": a_t.T.tocsr(), "a_s_T": a_s.T.tocsr()}
        if self.regressor is not None:
            out["regressor"] = scipy.sparse.csr_matrix(self.regressor)
        return out
