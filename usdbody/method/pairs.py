"""The change of shape learned from the same people in two states (longitudinal pairs); pure numpy.

A sample of different people tells how bodies *differ*; the modifier needs how one body *changes*.
Where a parameter goes with other traits across people (in MakeHuman, a high fat % often comes from
a local belly shape) the cross-sectional slope carries those traits along. Pairs of the same
person in two states (a studio's before/after scans) remove every trait that does not change: the
first-difference (fixed-effects) estimator regresses each person's change of PCA coefficients
Δc = c(b) − c(a) on the measured change Δx = x(b) − x(a), without intercept (no change of the
parameters, no change of the body), optionally with slopes that follow the person's identity
coordinates z (as in :mod:`usdbody.method.personal`, from the cross-sectional examples):

    Δc = (B + H z) Δx

The pairs are trusted only in the directions of parameter change that they span. In weight-change
pairs fat % and hip/waist move together and stature hardly at all: the pairs tell what one
person's weight change does, not what hip/waist alone or stature does. So the changes Δx,
standardised by the examples' SDs, are split by an eigendecomposition of their second moment; the
directions along which the pairs vary by at least MIN_SPREAD examples' SDs (RMS) are learned,
as coordinates t = basisᵀ Δx, and the rest of Δx keeps the cross-sectional slopes, which then
enter the pairs' regression as a known offset. (Holding or reaching one parameter alone, as
``modify`` does for the unnamed ones and ``--exact`` for all, moves along those other directions;
a slope fitted to the pairs' little spread there would be mostly noise.) Whether the pairs'
change or the cross-sectional one is kept is decided by cross-validation over folds of people
(:func:`cross_validate_pairs`), scored as the RMS vertex distance of the predicted change to the
true one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .regression import RegressionFit, _f_sf, _t_sf, fit_from_arrays, fit_to_arrays

__all__ = ["PairTerms", "PairCV", "fit_first_difference", "fit_pair_terms", "cross_validate_pairs",
           "pair_basis", "DEFAULT_PAIR_RANKS", "MIN_SPREAD"]

DEFAULT_PAIR_RANKS = (0, 1, 2)
# A direction of parameter change is learned from the pairs when they vary along it by at least
# this many of the examples' SDs (RMS); chosen on validation twins (README).
MIN_SPREAD = 0.5


def fit_first_difference(dx, dy, param_names, response_names) -> RegressionFit:
    """Ordinary least squares of every column of dy (n, r) on dx (n, q), no intercept.

    The statistics are statsmodels' OLS without a constant: σ² = RSS / (n − q), se, t and two-sided
    p from Student's t on n − q d.o.f., uncentred R² = 1 − RSS / Σ y² and F = (Σ ŷ² / q) / σ² on
    (q, n − q). The returned fit's intercept column is 0 (se, t, p NaN), so that it reads like
    :func:`usdbody.method.regression.fit_wls`'s.
    """
    dx, dy = np.asarray(dx, float), np.asarray(dy, float)
    n, q = dx.shape
    if n < q + 2:
        raise ParameterError(f"{n} pairs for {q} learned terms; need at least {q + 2}")
    if not (np.isfinite(dx).all() and np.isfinite(dy).all()):
        raise ParameterError("pair changes must be finite")
    # QR of the column-scaled design: the normal equations would square its condition number.
    scale_x = np.sqrt(np.mean(dx**2, axis=0))
    if not np.all(scale_x > 0):
        raise ParameterError(f"the pairs do not change {param_names[int(np.argmin(scale_x))]}")
    qm, rm = np.linalg.qr(dx / scale_x)
    if np.linalg.cond(rm) > 1e6:
        raise ParameterError(f"the pairs' changes of {', '.join(param_names)} are collinear")
    r_inv = np.linalg.inv(rm)
    gi = (r_inv @ r_inv.T) / np.outer(scale_x, scale_x)  # (dxᵀ dx)⁻¹
    beta = (r_inv @ (qm.T @ dy)) / scale_x[:, None]  # (q, r)
    resid = dy - dx @ beta
    df = n - q
    rss = np.sum(resid**2, axis=0)
    scale = rss / df
    with np.errstate(divide="ignore", invalid="ignore"):
        se = np.sqrt(scale[:, None] * np.diag(gi)[None, :])
        t = beta.T / se
        f_ratio = (np.sum((dx @ beta) ** 2, axis=0) / q) / scale
        r2 = 1.0 - rss / np.sum(dy**2, axis=0)
    nan = np.full((dy.shape[1], 1), np.nan)
    cov = np.zeros((q + 1, q + 1))
    cov[1:, 1:] = gi
    return RegressionFit(
        param_names=tuple(param_names), response_names=tuple(response_names),
        coef=np.column_stack([np.zeros(dy.shape[1]), beta.T]), se=np.hstack([nan, se]), t=np.hstack([nan, t]),
        p_values=np.hstack([nan, 2.0 * _t_sf(np.abs(t), df)]), f_ratio=f_ratio,
        f_p_value=_f_sf(f_ratio, q, df), r2=r2, scale=scale, cov_unscaled=cov, n=n, df_resid=df,
        weights=np.ones(n), x_mean=np.zeros(q), pruned=np.zeros((dy.shape[1], q), bool))


def pair_design(dx: np.ndarray, z: np.ndarray) -> np.ndarray:
    """[t, t ⊗ z]: dx (n, q) learned coordinates of the changes, z (n, k) -> (n, q + q·k)."""
    return np.column_stack([dx, (dx[:, :, None] * z[:, None, :]).reshape(len(dx), -1)])


def pair_term_names(params, k: int) -> tuple:
    """Names of pair_design's columns (each learned coordinate, then its interactions with id0, id1...)."""
    return tuple(params) + tuple(f"({p})*id{j}" for p in params for j in range(k))


def pair_basis(dx, x_examples, names, min_spread: float = MIN_SPREAD) -> tuple:
    """The directions of parameter change the pairs span: (basis (p, q), back (q, p), spread (p,)).

    dx (n, p) the pairs' changes; x_examples (m, p). With sd the examples' SDs, the eigenvectors v
    of the second moment of dx / sd whose RMS (spread, largest first) reaches min_spread give
    basis = v / sd (t = dx @ basis, the learned coordinates) and back = (v * sd)ᵀ (t @ back: the part
    of dx they cover). Signs: each direction's largest entry positive. ParameterError when none.
    """
    sd = np.std(np.asarray(x_examples, float), axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    u = np.asarray(dx, float) / sd
    w, v = np.linalg.eigh(u.T @ u / len(u))
    w, v = w[::-1], v[:, ::-1]
    v = v * np.sign(v[np.argmax(np.abs(v), axis=0), np.arange(v.shape[1])])
    spread = np.sqrt(np.clip(w, 0.0, None))
    keep = spread >= min_spread
    if not keep.any():
        raise ParameterError("the pairs change the parameters too little to learn from them (largest spread "
                             f"{spread[0]:.3f} examples' SDs along {_direction(v[:, 0] * sd, names)}; need "
                             f"{min_spread})")
    return v[:, keep] / sd[:, None], (v[:, keep] * sd[:, None]).T, spread


def _direction(vec, names) -> str:
    return " ".join(f"{c:+.3g} {n}" for c, n in zip(vec, names))


def direction_names(back, names) -> tuple:
    """Labels of the learned coordinates: 'dir0 = +0.8 fat_percent -0.01 hip_waist_ratio ...' (per unit t)."""
    return tuple(f"dir{j} = {_direction(row, names)}" for j, row in enumerate(np.asarray(back)))


@dataclass(frozen=True, eq=False)
class PairTerms:
    """A change of shape learned from pairs.

    k : identity rank; basis : (p, q) and back : (q, p) from :func:`pair_basis`; base : (K, p) the
    cross-sectional slopes (for the part of a change the pairs do not span); linear : (p + 1, K) and
    directions : (k, K) give the identity z = (c − [1, x] @ linear) @ directions.T; fit : the
    first-difference fit on pair_design(t, z) (responses: the K PCA coefficients, minus the base
    slopes' share of the change the pairs do not span).
    """

    k: int
    basis: np.ndarray
    back: np.ndarray
    base: np.ndarray
    linear: np.ndarray
    directions: np.ndarray
    fit: RegressionFit

    def identity(self, c, x) -> np.ndarray:
        """z (..., k) of bodies c (..., K) with parameters x (..., p)."""
        c, x = np.asarray(c, float), np.asarray(x, float)
        return (c - self.linear[0] - x @ self.linear[1:]) @ self.directions.T

    def slopes_for(self, z) -> np.ndarray:
        """(K, p) slopes of a person with identity z (k,)."""
        q = self.basis.shape[1]
        s = self.fit.slopes
        own = s[:, :q] + s[:, q:].reshape(len(s), q, self.k) @ np.asarray(z, float)  # (K, q) per unit t
        rest = np.eye(self.basis.shape[0]) - self.basis @ self.back  # Δx -> the part not spanned
        return own @ self.basis.T + self.base @ rest.T

    def delta(self, c_src, x_src, x_trg) -> np.ndarray:
        """(K,) change of coefficients of the body c_src (K,) moved from x_src (p,) to x_trg (p,)."""
        dx = np.asarray(x_trg, float) - np.asarray(x_src, float)
        return self.slopes_for(self.identity(c_src, x_src)) @ dx

    def to_arrays(self, prefix: str) -> dict:
        return {f"{prefix}/k": np.array([self.k]), f"{prefix}/basis": self.basis, f"{prefix}/back": self.back,
                f"{prefix}/base": self.base, f"{prefix}/linear": self.linear,
                f"{prefix}/directions": self.directions, **fit_to_arrays(self.fit, f"{prefix}/fit")}

    @classmethod
    def from_arrays(cls, d, prefix: str) -> "PairTerms":
        k = int(np.asarray(d[f"{prefix}/k"])[0])
        back = np.asarray(d[f"{prefix}/back"], float)
        back = back.reshape(-1, back.shape[-1])
        basis = np.asarray(d[f"{prefix}/basis"], float).reshape(back.shape[1], back.shape[0])
        base = np.asarray(d[f"{prefix}/base"], float).reshape(-1, back.shape[1])
        K = base.shape[0]
        return cls(k, basis, back, base, np.asarray(d[f"{prefix}/linear"], float).reshape(-1, K),
                   np.asarray(d[f"{prefix}/directions"], float).reshape(k, K), fit_from_arrays(d, f"{prefix}/fit"))


def _split(dx, basis, back, base) -> tuple:
    """(t (n, q) learned coordinates, (n, K) the base slopes' change for the part not spanned)."""
    t = dx @ basis
    return t, (dx - t @ back) @ base.T


def fit_pair_terms(dx, dc, z, basis, back, base, linear, directions, param_names, response_names) -> PairTerms:
    """First-difference fit: dx (n, p) parameter changes, dc (n, K) coefficient changes, z (n, k)
    the people's identity (from their first state), basis/back from :func:`pair_basis`, base (K, p)."""
    dx, dc = np.asarray(dx, float), np.asarray(dc, float)
    basis, back, base = np.asarray(basis, float), np.asarray(back, float), np.asarray(base, float)
    t, offset = _split(dx, basis, back, base)
    fit = fit_first_difference(pair_design(t, z), dc - offset,
                               pair_term_names(direction_names(back, param_names), z.shape[1]), response_names)
    return PairTerms(int(z.shape[1]), basis, back, base, np.asarray(linear, float), np.asarray(directions, float), fit)


@dataclass(frozen=True, eq=False)
class PairCV:
    """Cross-validated RMS vertex error (m) of each candidate change on the pairs.

    ranks (m,) of the pair-learned candidates; rms_m (m,); cross_sectional_rms_m: the model's change
    learned from the examples; per_pair (m + 1, n) squared errors (m², the last row cross-sectional);
    folds; n_pairs; spread (p,) the pairs' RMS change along each direction (examples' SDs).
    """

    ranks: tuple
    rms_m: np.ndarray
    cross_sectional_rms_m: float
    per_pair: np.ndarray
    folds: int
    n_pairs: int
    spread: np.ndarray

    @property
    def best(self):
        """The rank of the best pair-learned change, or None when the cross-sectional one is better."""
        i = int(np.argmin(self.rms_m))
        return int(self.ranks[i]) if self.rms_m[i] < self.cross_sectional_rms_m else None


def usable_pair_ranks(n: int, q: int, folds: int, ranks=DEFAULT_PAIR_RANKS) -> tuple:
    """The ranks whose design (q + q·k columns) leaves at least 2 residual d.o.f. in a training fold."""
    n_train = n - int(np.ceil(n / folds))
    return tuple(k for k in sorted(set(int(k) for k in ranks)) if n_train >= q + q * k + 2)


def cross_validate_pairs(dx, dc, z, cross_delta, basis, back, base, metric, ranks=DEFAULT_PAIR_RANKS,
                         folds: int = 10, spread=None) -> PairCV:
    """Pair i in fold i mod folds; each fold refits the pairs' change on the others.

    dx (n, p), dc (n, K), z (n, kmax) identity coordinates (columns beyond a rank unused),
    cross_delta (n, K) the cross-sectional model's predicted change (fitted on other people, so it
    needs no refit), metric (K, K) as in :func:`usdbody.method.model.vertex_metric`; the basis is
    the one from all pairs (it is the design's coordinates, not fitted to the responses).
    """
    dx, dc, z = np.asarray(dx, float), np.asarray(dc, float), np.asarray(z, float)
    n = len(dx)
    folds = int(min(folds, n))
    q = basis.shape[1]
    ranks = usable_pair_ranks(n, q, folds, ranks)
    if not ranks:
        raise ParameterError(f"{n} pairs are too few to cross-validate {q} learned directions in {folds} folds")
    t, offset = _split(dx, basis, back, base)
    y = dc - offset
    err = np.zeros((len(ranks) + 1, n))
    for f in range(folds):
        test = np.arange(n) % folds == f
        for i, k in enumerate(ranks):
            d = pair_design(t, z[:, :k])
            beta = np.linalg.lstsq(d[~test], y[~test], rcond=None)[0]
            e = (d[test] @ beta - y[test]) @ metric.T
            err[i, test] = np.sum(e**2, axis=1)
    err[-1] = np.sum(((cross_delta - dc) @ metric.T) ** 2, axis=1)
    rms = np.sqrt(np.mean(err, axis=1))
    return PairCV(ranks, rms[:-1], float(rms[-1]), err, folds, n,
                  np.full(dx.shape[1], np.nan) if spread is None else np.asarray(spread, float))
