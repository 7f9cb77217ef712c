"""Person-dependent regression: parameter x identity interaction terms, chosen by k-fold cross-validation.

The paper's modifier changes every body by the same ``E(x_trg) − E(x_src)``. Here the change also
depends on who the person is. A body's *identity* is its part that the linear model does not
explain, ``r = c − E_lin(x)`` (c : (K,) PCA coefficients). Its leading ``k`` directions, found by
an SVD of the training residuals in the vertex metric (so that a coordinate is a shape change, not
a PCA unit), give standardised identity coordinates ``z`` (k,). The model regresses the
coefficients by weighted least squares on the design

    [x − x̄ (p), z (k), (x − x̄) ⊗ z (p·k)]

so the slope of the shape with the parameters is ``B + H z``: it follows the person. Because the
design is an ordinary one, :func:`usdbody.method.regression.fit_wls` gives every new term its coefficient,
standard error, t, p, and each response its F and R².

Optionally some slopes are held at 0 (``fixed``): the model asset's default keeps the joints'
translations driven by stature alone (see :class:`usdbody.method.model.BodyShapeModel`).

The rank ``k`` is the regularisation. It is chosen by k-fold cross-validation on the examples
(:func:`cross_validate`): every fold refits the linear model, the identity directions and the
interactions on the other folds, then predicts each held-out body's coefficients from its
parameters and its own identity coordinates; the error is the RMS vertex distance. Every
candidate, including ``k = 0`` (the paper's linear model), gets the same identity main effects
``z`` at the largest k tried, so the scores compare only what the interactions add.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .regression import RegressionFit, fit_wls, restrict

__all__ = ["PersonTerms", "identity_directions", "interaction_design", "fit_person_terms", "cross_validate",
           "CVResult", "DEFAULT_RANKS", "DEFAULT_FOLDS"]

DEFAULT_RANKS = (0, 1, 2, 3, 4, 6, 8)
DEFAULT_FOLDS = 10


def _linear(x: np.ndarray, c: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted least squares of c (n, K) on [1, x] (n, p) -> (p + 1, K)."""
    a = np.column_stack([np.ones(len(x)), x])
    sw = np.sqrt(np.abs(w))[:, None]
    return np.linalg.lstsq(a * sw, c * sw, rcond=None)[0]


def identity_directions(residual: np.ndarray, metric: np.ndarray, w: np.ndarray, k: int) -> tuple:
    """Leading identity directions of the residuals in the vertex metric.

    residual : (n, K) c − E_lin(x); metric : (K, K) R with ‖R c‖² the mean squared vertex move;
    w : (n,) weights. -> (directions (k, K) such that z = residual @ directions.T, scale (k,)).
    Signs are deterministic (each direction's largest entry positive).
    """
    if k == 0:
        return np.zeros((0, residual.shape[1])), np.zeros(0)
    wm = residual @ metric.T * np.sqrt(np.abs(w))[:, None]
    _, s, vt = np.linalg.svd(wm, full_matrices=False)
    vt = vt[:k]
    pivot = np.argmax(np.abs(vt), axis=1)
    vt = vt * np.sign(vt[np.arange(len(vt)), pivot])[:, None]
    directions = vt @ metric  # z = (R r) · v = r · (Rᵀ v)
    raw = residual @ directions.T
    scale = np.sqrt(np.abs(w) @ raw**2 / max(np.abs(w).sum(), 1e-300))
    if np.any(scale <= 0):
        raise ParameterError(f"identity rank k={k} exceeds the rank of the examples' residuals")
    return directions / scale[:, None], scale


def interaction_design(xc: np.ndarray, z: np.ndarray) -> np.ndarray:
    """[xc, z, xc ⊗ z]: xc (n, p) centred parameters, z (n, k) -> (n, p + k + p·k)."""
    inter = (xc[:, :, None] * z[:, None, :]).reshape(len(xc), -1)
    return np.column_stack([xc, z, inter])


def term_names(params, k: int) -> tuple:
    """Names of interaction_design's columns."""
    ids = [f"id{j}" for j in range(k)]
    return tuple(params) + tuple(ids) + tuple(f"{p}*{i}" for p in params for i in ids)


@dataclass(frozen=True, eq=False)
class PersonTerms:
    """A fitted person-dependent model.

    k : identity rank; x_mean : (p,); linear : (p + 1, K) the linear fit that defines identity;
    directions : (k, K) with z = (c − [1, x] @ linear) @ directions.T; fit : RegressionFit on
    interaction_design (responses: the K PCA coefficients).
    """

    k: int
    x_mean: np.ndarray
    linear: np.ndarray
    directions: np.ndarray
    fit: RegressionFit

    @property
    def n_params(self) -> int:
        return self.x_mean.size

    def identity(self, c, x) -> np.ndarray:
        """z (..., k) of bodies with coefficients c (..., K) and parameters x (..., p)."""
        c, x = np.asarray(c, dtype=np.float64), np.asarray(x, dtype=np.float64)
        res = c - self.linear[0] - x @ self.linear[1:]
        return res @ self.directions.T

    def _slopes(self) -> tuple:
        """(B (K, p), H (K, p, k)) from the fit's coefficients."""
        p, k = self.n_params, self.k
        s = self.fit.slopes
        return s[:, :p], s[:, p + k:].reshape(s.shape[0], p, k)

    def delta(self, c_src, x_src, x_trg) -> np.ndarray:
        """Change of coefficients (K,) for a body c_src (K,) moved from x_src (p,) to x_trg (p,)."""
        z = self.identity(c_src, x_src)
        b, h = self._slopes()
        dx = np.asarray(x_trg, dtype=np.float64) - np.asarray(x_src, dtype=np.float64)
        return b @ dx + np.einsum("rpk,p,k->r", h, dx, z)

    def slopes_for(self, z) -> np.ndarray:
        """(K, p) slope of the coefficients with the parameters for a person with identity z (k,)."""
        b, h = self._slopes()
        return b + h @ np.asarray(z, dtype=np.float64)

    def predict_average(self, x) -> np.ndarray:
        """E(x) (..., K) of the average person (z = 0)."""
        x = np.asarray(x, dtype=np.float64)
        b, _ = self._slopes()
        return self.fit.intercepts + (x - self.x_mean) @ b.T

    def to_arrays(self, prefix: str) -> dict:
        d = {f"{prefix}/k": np.array([self.k]), f"{prefix}/x_mean": self.x_mean, f"{prefix}/linear": self.linear,
             f"{prefix}/directions": self.directions}
        return d


def design_mask(fixed, k: int) -> np.ndarray:
    """fixed (K, p) bool (slopes forced to 0) -> (K, p + k + p·k) over interaction_design's columns."""
    fixed = np.asarray(fixed, dtype=bool)
    n_resp, p = fixed.shape
    return np.concatenate([fixed, np.zeros((n_resp, k), bool), np.repeat(fixed, k, axis=1)], axis=1)


def fit_person_terms(x, c, w, metric, k: int, param_names, response_names, fixed=None) -> PersonTerms:
    """Fit the person-dependent model of rank k; x (n, p), c (n, K), w (n,), metric (K, K).

    fixed : (K, p) bool or None: parameter slopes (and their interactions) held at 0 per response.
    """
    x, c, w = np.asarray(x, float), np.asarray(c, float), np.asarray(w, float)
    lin = _linear(x, c, w)
    residual = c - lin[0] - x @ lin[1:]
    directions, _ = identity_directions(residual, metric, w, k)
    z = residual @ directions.T
    xm = w @ x / w.sum()
    design = interaction_design(x - xm, z)
    fit = fit_wls(design, c, w, term_names(param_names, k), response_names)
    if fixed is not None:
        fit = restrict(fit, design_mask(fixed, k))
    return PersonTerms(k, xm, lin, directions, fit)


@dataclass(frozen=True, eq=False)
class CVResult:
    """k-fold RMS vertex error (m) per identity rank.

    ranks (m,); rms_m (m,) with the model's restrictions; per_body (m, n) squared errors (m²);
    folds; paper_rms_m: the paper's unrestricted linear model, scored the same way.
    """

    ranks: tuple
    rms_m: np.ndarray
    per_body: np.ndarray
    folds: int
    paper_rms_m: float

    @property
    def best(self) -> int:
        return int(self.ranks[int(np.argmin(self.rms_m))])


def usable_ranks(n: int, p: int, folds: int, ranks=DEFAULT_RANKS) -> tuple:
    """The ranks whose design (with the largest rank's identity main effects) fits in a training fold."""
    n_train = n - int(np.ceil(n / folds))
    ranks = tuple(sorted(set(int(k) for k in ranks)))
    while ranks and n_train < 2 + p + max(ranks) + p * max(ranks) + 1:
        ranks = ranks[:-1]
    return ranks or (0,)


def cross_validate(x, c, w, metric, ranks=DEFAULT_RANKS, folds: int = DEFAULT_FOLDS, fixed=None) -> CVResult:
    """k-fold (body i in fold i mod folds) RMS vertex error of each identity rank (see module docstring).

    fixed : (K, p) bool or None, as in :func:`fit_person_terms`; the paper's model is scored without it.
    """
    x, c, w = np.asarray(x, float), np.asarray(c, float), np.asarray(w, float)
    n, p = x.shape
    folds = int(min(folds, n))
    ranks = usable_ranks(n, p, folds, ranks)
    kmax = max(ranks)
    err = np.zeros((len(ranks) + 1, n))
    for f in range(folds):
        test = np.arange(n) % folds == f
        tr = ~test
        lin = _linear(x[tr], c[tr], w[tr])
        r_tr = c[tr] - lin[0] - x[tr] @ lin[1:]
        r_te = c[test] - lin[0] - x[test] @ lin[1:]
        directions, _ = identity_directions(r_tr, metric, w[tr], kmax)
        z_tr, z_te = r_tr @ directions.T, r_te @ directions.T
        xm = w[tr] @ x[tr] / w[tr].sum()
        sw = np.sqrt(np.abs(w[tr]))[:, None]
        for i, k in enumerate(ranks + (0,)):
            restricted = i < len(ranks) and fixed is not None

            def design(xs, zs):
                inter = ((xs - xm)[:, :, None] * zs[:, None, :k]).reshape(len(xs), -1)
                return np.column_stack([np.ones(len(xs)), xs - xm, zs, inter])
            d_tr = design(x[tr], z_tr)
            coef = np.linalg.lstsq(d_tr * sw, c[tr] * sw, rcond=None)[0]  # (1 + cols, K)
            if restricted:
                # columns: 1, x (p), z (kmax), x ⊗ z[:k] (p·k); zeroed slopes move into the intercept
                mask = np.concatenate([fixed, np.zeros((fixed.shape[0], kmax), bool), np.repeat(fixed, k, axis=1)],
                                      axis=1).T  # (cols, K)
                col_mean = w[tr] @ d_tr[:, 1:] / w[tr].sum()
                coef[0] += np.sum(np.where(mask, coef[1:], 0.0) * col_mean[:, None], axis=0)
                coef[1:] = np.where(mask, 0.0, coef[1:])
            e = (design(x[test], z_te) @ coef - c[test]) @ metric.T
            err[i, test] = np.sum(e**2, axis=1)
    rms = np.sqrt(np.average(err, axis=1, weights=np.abs(w)))
    return CVResult(ranks, rms[:-1], err[:-1], folds, float(rms[-1]))
