"""Weighted least-squares regression of body-vector (PCA) coefficients on shape parameters (paper §4), with per-term tests.

For parameters ``X`` (n, p), responses ``Y`` (n, r) and weights ``w`` (n,), every
response gets ``α = (Xᵀ W X)⁻¹ Xᵀ W y`` with an intercept.  The design is shared,
so all responses are solved at once.  The statistics follow statsmodels' WLS
(weights used as given, not normalised):

* ``σ² = Σ w e² / (n − p − 1)``, ``cov(α) = σ² (Xᵀ W X)⁻¹``, ``se = √diag``;
* ``t = α / se`` with two-sided p-values from Student's t on ``n − p − 1`` d.o.f.;
* ``TSS = Σ w (y − ȳ_w)²`` (weighted, centred), ``R² = 1 − RSS/TSS``,
  ``F = ((TSS − RSS)/p) / (RSS/(n − p − 1))`` with its p-value from F(p, n − p − 1).

Negative weights (an unbounded calibration can give some) are accepted: the
estimates are still the weighted normal equations' solution, but the
statistics then lose their distributional meaning.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np


def _t_sf(t, df):
    """Student's t survival function: scipy.stats.t.sf's values, from the scipy.special function
    it calls (scipy.stats itself took 0.9-1.9 s to import, a large part of a 60-body fit)."""
    from scipy.special import stdtr

    return stdtr(df, -np.asarray(t, dtype=np.float64))


def _f_sf(f, dfn, dfd):
    """F survival function, as scipy.stats.f.sf gives it for finite degrees of freedom."""
    from scipy.special import fdtrc

    return fdtrc(dfn, dfd, np.asarray(f, dtype=np.float64))

from ..errors import ParameterError

__all__ = [
    "DEFAULT_PARAMETERS",
    "RegressionFit",
    "design_matrix",
    "fit_parameters",
    "fit_wls",
    "prune",
    "restrict",
]

DEFAULT_PARAMETERS = ("fat_percent", "hip_waist_ratio", "stature_cm")


@dataclass(frozen=True, eq=False)
class RegressionFit:
    """Weighted least-squares fits of r responses on p parameters sharing one design.

    param_names : tuple of str, (p,)
    response_names : tuple of str, (r,)
    coef : (r, p + 1) float64
        ``[intercept, slope_1, ..., slope_p]`` per response.
    se, t, p_values : (r, p + 1) float64
        standard error, t statistic and two-sided p-value of each term (of the
        full fit, also after :func:`prune`).
    f_ratio, f_p_value, r2 : (r,) float64
        overall F test of the slopes and the weighted R² (of the full fit).
    scale : (r,) float64
        residual variance ``σ² = Σ w e² / df_resid``.
    cov_unscaled : (p + 1, p + 1) float64
        ``(Xᵀ W X)⁻¹``; ``scale[i] * cov_unscaled`` is response i's covariance.
    n : int
        number of examples.
    df_resid : int
        ``n − p − 1``.
    weights : (n,) float64
    x_mean : (p,) float64
        weighted mean of the parameters.
    pruned : (r, p) bool
        slopes set to 0 by :func:`prune`.
    alpha : float or None
        the pruning level, None if not pruned.
    """

    param_names: tuple
    response_names: tuple
    coef: np.ndarray
    se: np.ndarray
    t: np.ndarray
    p_values: np.ndarray
    f_ratio: np.ndarray
    f_p_value: np.ndarray
    r2: np.ndarray
    scale: np.ndarray
    cov_unscaled: np.ndarray
    n: int
    df_resid: int
    weights: np.ndarray
    x_mean: np.ndarray
    pruned: np.ndarray
    alpha: float | None = None

    @property
    def n_params(self) -> int:
        return len(self.param_names)

    @property
    def n_responses(self) -> int:
        return len(self.response_names)

    @property
    def term_names(self) -> tuple:
        """``("intercept", *param_names)``, the column labels of coef/se/t/p_values."""
        return ("intercept",) + self.param_names

    @property
    def intercepts(self) -> np.ndarray:
        """(r,) intercepts."""
        return self.coef[:, 0]

    @property
    def slopes(self) -> np.ndarray:
        """(r, p) slopes."""
        return self.coef[:, 1:]

    def _params(self, x) -> np.ndarray:
        """x as (..., p) float64, or ParameterError."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 0 or x.shape[-1] != self.n_params:
            raise ParameterError(
                f"expected parameter values (..., {self.n_params}) for {self.param_names}, "
                f"got shape {x.shape}"
            )
        return x

    def predict(self, x) -> np.ndarray:
        """Regression functions E(x): x (..., p) -> (..., r)."""
        return self.intercepts + self._params(x) @ self.slopes.T

    def delta(self, x_src, x_trg) -> np.ndarray:
        """E(x_trg) − E(x_src), the paper's modification of the responses: (..., p), (..., p) -> (..., r)."""
        return (self._params(x_trg) - self._params(x_src)) @ self.slopes.T

    def summary(self, max_responses: int | None = None) -> str:
        """A table, one line per response: R², F, p(F) and each term's coefficient (p-value)."""
        head = f"{'response':<16} {'R2':>7} {'F':>9} {'p(F)':>9}  " + "  ".join(
            f"{name:>22}" for name in self.term_names
        )
        lines = [
            f"WLS of {self.n_responses} responses on {', '.join(self.param_names)}: "
            f"n={self.n}, df_resid={self.df_resid}"
            + (f", slopes with p > {self.alpha:g} pruned" if self.alpha is not None else ""),
            head,
        ]
        rows = range(self.n_responses if max_responses is None else min(max_responses, self.n_responses))
        for i in rows:
            terms = "  ".join(
                f"{self.coef[i, j]:>11.4g} ({self.p_values[i, j]:8.2g})" for j in range(self.n_params + 1)
            )
            lines.append(
                f"{self.response_names[i]:<16} {self.r2[i]:7.4f} {self.f_ratio[i]:9.4g} "
                f"{self.f_p_value[i]:9.2g}  {terms}"
            )
        return "\n".join(lines)


MAX_MAGNITUDE = 1e100  # inputs beyond this overflow float64 in the normal equations


def _as_2d(a, name: str) -> np.ndarray:
    """a as a finite (n, k) float64 array ((n,) becomes (n, 1)), or ParameterError."""
    a = np.asarray(a, dtype=np.float64)
    a = a[:, None] if a.ndim == 1 else a
    if a.ndim != 2 or not np.all(np.abs(a) <= MAX_MAGNITUDE):  # squares and cross products must stay finite
        raise ParameterError(f"regression {name} must be a finite (n,) or (n, k) array of values within "
                             f"+-{MAX_MAGNITUDE:g}, got shape {a.shape}")
    return a


def _names(names, count: int, prefix: str, what: str) -> tuple:
    """Given names checked against count, or ``prefix0, prefix1, ...``."""
    if names is None:
        return tuple(f"{prefix}{i}" for i in range(count))
    names = (names,) if isinstance(names, str) else tuple(str(s) for s in names)
    if len(names) != count:
        raise ParameterError(f"{len(names)} {what} names {names} for {count} columns")
    return names


def _weights(weights, n: int) -> np.ndarray:
    """Validated (n,) weights; None means all 1."""
    if weights is None:
        return np.ones(n)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,) or not np.all(np.abs(w) <= MAX_MAGNITUDE) or not w.sum() > 0:
        raise ParameterError(
            f"regression weights must be a finite ({n},) array with a positive sum, got shape {w.shape}"
        )
    return w


def _check_variance(x: np.ndarray, w: np.ndarray, names: tuple) -> None:
    """ParameterError naming the first parameter constant over the weighted examples; x : (n, p)."""
    used = w != 0
    for j, name in enumerate(names):
        col = x[used, j]
        if np.ptp(col) <= 1e-12 * max(1.0, np.abs(col).max()):
            raise ParameterError(
                f"regression parameter {name!r} has no variance over the {int(used.sum())} "
                f"weighted examples (all {col[0]:g})"
            )


def _solve(x: np.ndarray, y: np.ndarray, w: np.ndarray, names: tuple) -> tuple:
    """Weighted normal equations on centred, standardised parameters.

    x : (n, p), y : (n, r), w : (n,) -> (coef (r, p+1), cov_unscaled (p+1, p+1), x_mean (p,)).
    Centring at the weighted mean separates the intercept from the slopes and
    standardising makes the p x p scatter well conditioned whatever the units.
    """
    sw = w.sum()
    xm, ym = w @ x / sw, w @ y / sw
    xc = x - xm
    s = np.sqrt(np.abs(w @ xc**2) / sw)
    s = np.where(s > 0, s, 1.0)  # only reachable with negative weights; cond() catches it
    z = xc / s
    gram = (z * w[:, None]).T @ z  # (p, p)
    try:
        gi_z = np.linalg.inv(gram)
    except np.linalg.LinAlgError:
        gi_z = None
    if gi_z is None or np.linalg.cond(gram) > 1e12:
        raise ParameterError(f"regression parameters {names} are collinear over the weighted examples")
    slopes = (gi_z @ ((z * w[:, None]).T @ (y - ym))) / s[:, None]  # (p, r)
    gi = gi_z / np.outer(s, s)  # (Xcᵀ W Xc)⁻¹
    gx = gi @ xm
    cov = np.empty((x.shape[1] + 1,) * 2)
    cov[0, 0] = 1.0 / sw + xm @ gx  # intercept = ȳ − x̄·b
    cov[0, 1:] = cov[1:, 0] = -gx
    cov[1:, 1:] = gi
    coef = np.concatenate([(ym - xm @ slopes)[:, None], slopes.T], axis=1)
    return coef, cov, xm


def fit_wls(
    X,
    Y,
    weights=None,
    param_names: Sequence[str] | None = None,
    response_names: Sequence[str] | None = None,
) -> RegressionFit:
    """Weighted least squares of every column of Y on ``[1, X]``, with standard errors and tests.

    X : (n, p) or (n,) parameters; Y : (n, r) or (n,) responses; weights : (n,) or None.
    param_names : (p,) names (default ``x0, x1, ...``); response_names : (r,) (default ``y0, ...``).
    Raises ParameterError for fewer than p + 2 examples, a constant or collinear
    parameter, or mismatched shapes.
    """
    x, y = _as_2d(X, "parameters X"), _as_2d(Y, "responses Y")
    n, p = x.shape
    if y.shape[0] != n:
        raise ParameterError(f"regression has {n} parameter rows but {y.shape[0]} response rows")
    pnames = _names(param_names, p, "x", "parameter")
    rnames = _names(response_names, y.shape[1], "y", "response")
    if n < p + 2:
        raise ParameterError(
            f"regression on {p} parameters {pnames} needs at least {p + 2} examples, got {n}"
        )
    w = _weights(weights, n)
    _check_variance(x, w, pnames)
    coef, cov, xm = _solve(x, y, w, pnames)
    df = n - p - 1
    resid = y - coef[:, 0] - x @ coef[:, 1:].T  # (n, r)
    rss = w @ resid**2
    tss = w @ (y - w @ y / w.sum()) ** 2
    scale = rss / df
    with np.errstate(divide="ignore", invalid="ignore"):
        se = np.sqrt(scale[:, None] * np.diag(cov))
        t = coef / se
        r2 = 1.0 - rss / tss
        f_ratio = ((tss - rss) / p) / scale
    return RegressionFit(
        param_names=pnames,
        response_names=rnames,
        coef=coef,
        se=se,
        t=t,
        p_values=2.0 * _t_sf(np.abs(t), df),
        f_ratio=f_ratio,
        f_p_value=_f_sf(f_ratio, p, df),
        r2=r2,
        scale=scale,
        cov_unscaled=cov,
        n=n,
        df_resid=df,
        weights=w,
        x_mean=xm,
        pruned=np.zeros((y.shape[1], p), dtype=bool),
    )


def prune(fit: RegressionFit, alpha: float = 0.05) -> RegressionFit:
    """Set slopes whose p-value exceeds alpha to 0, keeping each response's weighted mean prediction.

    The intercept absorbs the removed terms, ``a' = a + Σ_pruned b_j x̄_j`` with
    x̄ the weighted parameter mean; this is the weighted least-squares intercept
    given the remaining slopes unchanged (they are not refitted).  se, t,
    p_values, F and R² stay those of the full fit, the evidence for the pruning;
    ``pruned`` marks the zeroed slopes.
    """
    alpha = float(alpha)
    if not 0.0 < alpha < 1.0:
        raise ParameterError(f"pruning level alpha={alpha:g} must be in (0, 1), e.g. 0.05")
    mask = fit.pruned | (fit.p_values[:, 1:] > alpha)
    slopes = np.where(mask, 0.0, fit.slopes)
    intercept = fit.intercepts + np.where(mask, fit.slopes, 0.0) @ fit.x_mean
    return dataclasses.replace(
        fit, coef=np.column_stack([intercept, slopes]), pruned=mask, alpha=alpha
    )


def design_matrix(data: Mapping[str, np.ndarray], names: str | Sequence[str] = DEFAULT_PARAMETERS) -> tuple:
    """Columns of measured parameters: data name -> (n,) values -> (X (n, p), names (p,))."""
    names = (names,) if isinstance(names, str) else tuple(names)
    if not names:
        raise ParameterError("no regression parameter chosen")
    missing = [name for name in names if name not in data]
    if missing:
        raise ParameterError(f"unknown regression parameter(s) {missing}; available: {sorted(data)}")
    if len(set(names)) != len(names):
        raise ParameterError(f"regression parameters {names} repeat a name")
    cols = [np.asarray(data[name], dtype=np.float64) for name in names]
    if any(c.ndim != 1 or c.shape != cols[0].shape for c in cols):
        raise ParameterError(f"regression parameters {names} must be 1-D arrays of one length")
    return np.column_stack(cols), names


def fit_parameters(
    data: Mapping[str, np.ndarray],
    Y,
    weights=None,
    names: str | Sequence[str] = DEFAULT_PARAMETERS,
    response_names: Sequence[str] | None = None,
) -> RegressionFit:
    """:func:`fit_wls` on the named measured parameters; data : name -> (n,), Y : (n, r)."""
    x, names = design_matrix(data, names)
    return fit_wls(x, Y, weights, names, response_names)


def restrict(fit: RegressionFit, mask) -> RegressionFit:
    """Set the slopes marked in mask (r, p) bool to 0, like :func:`prune` (intercepts absorb them at x̄).

    A structural restriction rather than a test: which parameters may drive which response.
    se, t, p_values, F and R² stay those of the full fit; ``pruned`` marks the zeroed slopes and
    ``alpha`` is kept.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != fit.slopes.shape:
        raise ParameterError(f"restriction mask has shape {mask.shape}, the slopes {fit.slopes.shape}")
    mask = fit.pruned | mask
    slopes = np.where(mask, 0.0, fit.slopes)
    intercept = fit.intercepts + np.where(mask, fit.slopes, 0.0) @ fit.x_mean
    return dataclasses.replace(fit, coef=np.column_stack([intercept, slopes]), pruned=mask)


def fit_to_arrays(r: RegressionFit, prefix: str) -> dict:
    """A RegressionFit as {prefix/field: array}, for a model file (see usdbody.usdio.model)."""
    d = {}
    for f in dataclasses.fields(r):
        v = getattr(r, f.name)
        if f.name in ("param_names", "response_names"):
            d[f"{prefix}/{f.name}"] = np.array(v)
        elif f.name == "alpha":
            d[f"{prefix}/alpha"] = np.array([np.nan if v is None else v])
        else:
            d[f"{prefix}/{f.name}"] = np.asarray(v)
    return d


def fit_from_arrays(d: Mapping, prefix: str) -> RegressionFit:
    """Inverse of :func:`fit_to_arrays`."""
    kw = {}
    for f in dataclasses.fields(RegressionFit):
        v = d[f"{prefix}/{f.name}"]
        if f.name in ("param_names", "response_names"):
            kw[f.name] = tuple(str(x) for x in v)
        elif f.name == "alpha":
            kw[f.name] = None if np.isnan(v[0]) else float(v[0])
        elif f.name in ("n", "df_resid"):
            kw[f.name] = int(v)
        else:
            kw[f.name] = np.asarray(v)
    kw["coef"] = kw["coef"].reshape(len(kw["response_names"]), -1)
    for key in ("se", "t", "p_values"):
        kw[key] = kw[key].reshape(kw["coef"].shape)
    kw["cov_unscaled"] = kw["cov_unscaled"].reshape(kw["coef"].shape[1], kw["coef"].shape[1])
    kw["pruned"] = kw["pruned"].astype(bool).reshape(len(kw["response_names"]), -1)
    return RegressionFit(**kw)
