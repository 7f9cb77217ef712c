"""The statistical shape prior: a PCA of example bodies' vertices in the template's order."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError


@dataclass(frozen=True, eq=False)
class ShapePrior:
    """Bodies as ``mean + sum_k c_k basis_k`` with ``c_k ~ N(0, sd_k^2)``.

    mean : (n, 3) float64 metres ; basis : (K, n, 3) float64, orthonormal rows (flattened)
    sd : (K,) float64 metres, the components' standard deviations
    source : str, where it came from (for provenance)
    init : (F + 1, K) float64 or None, a linear map from [1, features] (see :func:`features`) to
        coefficients, learned on the examples: a starting shape from a scan's stature and depth
    """

    mean: np.ndarray
    basis: np.ndarray
    sd: np.ndarray
    source: str = ""
    init: np.ndarray | None = None

    def initial_coefficients(self, feats: np.ndarray) -> np.ndarray:
        """(K,) starting coefficients for a body with these features (zeros without a learned map)."""
        if self.init is None:
            return np.zeros(self.n_components)
        return np.concatenate([[1.0], np.asarray(feats, dtype=np.float64)]) @ self.init

    @property
    def n_components(self) -> int:
        return int(self.sd.shape[0])

    def shape(self, coefficients: np.ndarray) -> np.ndarray:
        """coefficients (K,) -> rest points (n, 3)."""
        return self.mean + np.tensordot(np.asarray(coefficients, dtype=np.float64), self.basis, axes=1)


def fit_prior(points: np.ndarray, n_components: int = 40, source: str = "") -> ShapePrior:
    """PCA of example bodies.

    points : (N, n, 3) float64, N >= 2 bodies in the template's order (dress pose, template frame)
    n_components : kept components, at most N - 1
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 3 or points.shape[0] < 2 or points.shape[2] != 3:
        raise InputError(f"shape prior: needs at least 2 example bodies, got an array of shape {points.shape}")
    n_bodies, n_vertices = points.shape[:2]
    mean = points.mean(axis=0)
    x = (points - mean).reshape(n_bodies, -1)
    _, s, vt = np.linalg.svd(x, full_matrices=False)
    k = max(1, min(int(n_components), n_bodies - 1))
    vt = vt[:k]
    # Deterministic signs: the largest-magnitude entry of each component is positive.
    flip = np.sign(vt[np.arange(k), np.argmax(np.abs(vt), axis=1)])
    vt = vt * flip[:, None]
    sd = s[:k] / np.sqrt(max(n_bodies - 1, 1))
    coef = x @ vt.T  # (N, K)
    feats = np.stack([features(p) for p in points])
    design = np.concatenate([np.ones((n_bodies, 1)), feats], axis=1)
    # Ridge keeps the map tame on small sets; the features are in metres.
    init = np.linalg.solve(design.T @ design + 1e-4 * np.diag([0.0] + [1.0] * feats.shape[1]), design.T @ coef)
    return ShapePrior(mean, vt.reshape(k, n_vertices, 3), sd, source, init)


def features(points: np.ndarray) -> np.ndarray:
    """Rigid-invariant size of a standing body: (stature, front-to-back depth), metres.

    Depth is the extent along the footprint's minor principal axis, so it does not depend on the
    heading, and with arms a few degrees from the dress pose it barely changes.
    """
    p = np.asarray(points, dtype=np.float64)
    xz = p[:, [0, 2]] - p[:, [0, 2]].mean(axis=0)
    _, evecs = np.linalg.eigh(np.cov(xz.T))
    return np.array([np.ptp(p[:, 1]), np.ptp(xz @ evecs[:, 0])])


def prior_from_basis(mean: np.ndarray, directions: np.ndarray, source: str = "") -> ShapePrior:
    """A prior from a mean shape and one-SD directions (K, n, 3), e.g. decoded from a fitted model."""
    mean = np.asarray(mean, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64).reshape(len(directions), -1)
    q, r = np.linalg.qr(d.T)
    # Whitened: directions d = sd * basis; keep the covariance d^T d by an eigen-decomposition.
    cov_small = r @ r.T
    evals, evecs = np.linalg.eigh(cov_small)
    order = np.argsort(evals)[::-1]
    evals, evecs = np.clip(evals[order], 0, None), evecs[:, order]
    keep = evals > 1e-12 * max(evals.max(), 1e-300)
    basis = (q @ evecs[:, keep]).T
    flip = np.sign(basis[np.arange(len(basis)), np.argmax(np.abs(basis), axis=1)])
    basis = basis * flip[:, None]
    return ShapePrior(mean, basis.reshape(len(basis), -1, 3), np.sqrt(evals[keep]), source)
