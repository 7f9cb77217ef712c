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

Only the parameters that the pairs move enough are learned from them (``learned``); the others
(in weight-change pairs, stature) keep the cross-sectional slopes, which then enter the pairs'
regression as a known offset. Whether the pairs' change or the cross-sectional one is kept is
decided by cross-validation over folds of people (:func:`cross_validate_pairs`), scored as the
RMS vertex distance of the predicted change to the true one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .regression import RegressionFit, _stats

__all__ = ["PairTerms", "PairCV", "fit_first_difference", "fit_pair_terms", "cross_validate_pairs",
           "learned_columns", "DEFAULT_PAIR_RANKS", "MIN_SPREAD"]

DEFAULT_PAIR_RANKS = (0, 1, 2)
# A parameter is learned from the pairs when its change varies over them by at least this share of
# its SD across the examples: below that its slope would be fitted to measurement noise.
MIN_SPREAD = 0.25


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
        raise ParameterError(f"{n} pairs for {q} learned parameters; need at least {q + 2}")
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
    st = _stats()
    nan = np.full((dy.shape[1], 1), np.nan)
    cov = np.zeros((q + 1, q + 1))
    cov[1:, 1:] = gi
    return RegressionFit(
        param_names=tuple(param_names), response_names=tuple(response_names),
        coef=np.column_stack([np.zeros(dy.shape[1]), beta.T]), se=np.hstack([nan, se]), t=np.hstack([nan, t]),
        p_values=np.hstack([nan, 2.0 * st.t.sf(np.abs(t), df)]), f_ratio=f_ratio,
        f_p_value=st.f.sf(f_ratio, q, df), r2=r2, scale=scale, cov_unscaled=cov, n=n, df_resid=df,
        weights=np.ones(n), x_mean=np.zeros(q), pruned=np.zeros((dy.shape[1], q), bool))


def pair_design(dx: np.ndarray, z: np.ndarray) -> np.ndarray:
    """[Δx, Δx ⊗ z]: dx (n, q) learned changes, z (n, k) -> (n, q + q·k)."""
    return np.column_stack([dx, (dx[:, :, None] * z[:, None, :]).reshape(len(dx), -1)])


def pair_term_names(params, k: int) -> tuple:
    """Names of pair_design's columns (Δ of each parameter, then its interactions with id0, id1...)."""
    return tuple(f"d_{p}" for p in params) + tuple(f"d_{p}*id{j}" for p in params for j in range(k))


def learned_columns(dx, x_examples, names) -> np.ndarray:
    """(p,) bool: the parameters whose change over the pairs dx (n, p) has an SD of at least
    MIN_SPREAD x their SD across the examples x_examples (m, p); ParameterError when none has."""
    spread = np.std(dx, axis=0) / np.maximum(np.std(x_examples, axis=0), 1e-300)
    learned = spread >= MIN_SPREAD
    if not learned.any():
        raise ParameterError("the pairs change none of the parameters enough to learn from them (change SD / "
                             "examples' SD: " + ", ".join(f"{p} {s:.3f}" for p, s in zip(names, spread))
                             + f"; need {MIN_SPREAD})")
    return learned


@dataclass(frozen=True, eq=False)
class PairTerms:
    """A change of shape learned from pairs.

    k : identity rank; learned : (p,) bool; base : (K, p) the cross-sectional slopes (used for the
    parameters not learned); linear : (p + 1, K) and directions : (k, K) give the identity
    z = (c − [1, x] @ linear) @ directions.T; fit : the first-difference fit on pair_design
    (responses: the K PCA coefficients, minus the base slopes' share of the unlearned changes).
    """

    k: int
    learned: np.ndarray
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
        q = int(self.learned.sum())
        s = self.fit.slopes
        own = s[:, :q] + s[:, q:].reshape(len(s), q, self.k) @ np.asarray(z, float)
        out = self.base.copy()
        out[:, self.learned] = own
        return out

    def delta(self, c_src, x_src, x_trg) -> np.ndarray:
        """(K,) change of coefficients of the body c_src (K,) moved from x_src (p,) to x_trg (p,)."""
        dx = np.asarray(x_trg, float) - np.asarray(x_src, float)
        return self.slopes_for(self.identity(c_src, x_src)) @ dx

    def to_arrays(self, prefix: str) -> dict:
        from .model import _fit_to_arrays

        return {f"{prefix}/k": np.array([self.k]), f"{prefix}/learned": self.learned.astype(np.int64),
                f"{prefix}/base": self.base, f"{prefix}/linear": self.linear,
                f"{prefix}/directions": self.directions, **_fit_to_arrays(self.fit, f"{prefix}/fit")}

    @classmethod
    def from_arrays(cls, d, prefix: str) -> "PairTerms":
        from .model import _fit_from_arrays

        k = int(np.asarray(d[f"{prefix}/k"])[0])
        learned = np.asarray(d[f"{prefix}/learned"]).astype(bool).ravel()
        base = np.asarray(d[f"{prefix}/base"], float).reshape(-1, learned.size)
        K = base.shape[0]
        return cls(k, learned, base, np.asarray(d[f"{prefix}/linear"], float).reshape(-1, K),
                   np.asarray(d[f"{prefix}/directions"], float).reshape(k, K), _fit_from_arrays(d, f"{prefix}/fit"))


def fit_pair_terms(dx, dc, z, learned, base, linear, directions, param_names, response_names) -> PairTerms:
    """First-difference fit: dx (n, p) parameter changes, dc (n, K) coefficient changes, z (n, k)
    the people's identity (from their first state), learned (p,) bool, base (K, p)."""
    dx, dc = np.asarray(dx, float), np.asarray(dc, float)
    learned = np.asarray(learned, bool)
    y = dc - dx[:, ~learned] @ base[:, ~learned].T
    names = [p for p, use in zip(param_names, learned) if use]
    fit = fit_first_difference(pair_design(dx[:, learned], z), y, pair_term_names(names, z.shape[1]), response_names)
    return PairTerms(int(z.shape[1]), learned, np.asarray(base, float), np.asarray(linear, float),
                     np.asarray(directions, float), fit)


@dataclass(frozen=True, eq=False)
class PairCV:
    """Cross-validated RMS vertex error (m) of each candidate change on the pairs.

    ranks (m,) of the pair-learned candidates; rms_m (m,); cross_sectional_rms_m: the model's change
    learned from the examples; per_pair (m + 1, n) squared errors (m², the last row cross-sectional);
    folds; learned (p,) bool; n_pairs.
    """

    ranks: tuple
    rms_m: np.ndarray
    cross_sectional_rms_m: float
    per_pair: np.ndarray
    folds: int
    learned: np.ndarray
    n_pairs: int

    @property
    def best(self):
        """The rank of the best pair-learned change, or None when the cross-sectional one is better."""
        i = int(np.argmin(self.rms_m))
        return int(self.ranks[i]) if self.rms_m[i] < self.cross_sectional_rms_m else None


def usable_pair_ranks(n: int, q: int, folds: int, ranks=DEFAULT_PAIR_RANKS) -> tuple:
    """The ranks whose design (q + q·k columns) leaves at least 2 residual d.o.f. in a training fold."""
    n_train = n - int(np.ceil(n / folds))
    return tuple(k for k in sorted(set(int(k) for k in ranks)) if n_train >= q + q * k + 2)


def cross_validate_pairs(dx, dc, z, cross_delta, learned, base, metric, ranks=DEFAULT_PAIR_RANKS,
                         folds: int = 10) -> PairCV:
    """Pair i in fold i mod folds; each fold refits the pairs' change on the others.

    dx (n, p), dc (n, K), z (n, kmax) identity coordinates (columns beyond a rank unused),
    cross_delta (n, K) the cross-sectional model's predicted change (fitted on other people, so it
    needs no refit), metric (K, K) as in :func:`usdbody.method.model.vertex_metric`.
    """
    dx, dc, z = np.asarray(dx, float), np.asarray(dc, float), np.asarray(z, float)
    n = len(dx)
    folds = int(min(folds, n))
    q = int(np.sum(learned))
    ranks = usable_pair_ranks(n, q, folds, ranks)
    if not ranks:
        raise ParameterError(f"{n} pairs are too few to cross-validate {q} learned parameters in {folds} folds")
    y = dc - dx[:, ~learned] @ base[:, ~learned].T
    err = np.zeros((len(ranks) + 1, n))
    for f in range(folds):
        test = np.arange(n) % folds == f
        for i, k in enumerate(ranks):
            d = pair_design(dx[:, learned], z[:, :k])
            beta = np.linalg.lstsq(d[~test], y[~test], rcond=None)[0]
            e = (d[test] @ beta - y[test]) @ metric.T
            err[i, test] = np.sum(e**2, axis=1)
    err[-1] = np.sum(((cross_delta - dc) @ metric.T) ** 2, axis=1)
    rms = np.sqrt(np.mean(err, axis=1))
    return PairCV(ranks, rms[:-1], float(rms[-1]), err, folds, np.asarray(learned, bool), n)
