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
    """

    mean: np.ndarray
    basis: np.ndarray
    sd: np.ndarray
    source: str = ""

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
    return ShapePrior(mean, vt.reshape(k, n_vertices, 3), sd, source)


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
