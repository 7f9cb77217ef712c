"""Sample calibration (paper §4; Deville & Särndal 1992): example weights that give an auxiliary regression fixed coefficients.

Problem (paper eq. 1-4).  Find one weight ``w_k`` per example, as close to 1 as
possible under ``G(w) = ½ Σ (w_k − 1)²``, such that for every constraint the
weighted least-squares fit of ``y`` on ``X = [1, x¹, ..., x^q]`` has exactly the
coefficients ``β = [a, b¹, ..., b^q]``, and ``mean(w) = 1``.

The weighted normal equations ``Xᵀ W X β = Xᵀ W y`` read ``Σ_k w_k x_k^j r_k = 0``
with the residual ``r_k = x_k·β − y_k``, i.e. ``L w = 0`` with
``L[j, k] = x_k^j r_k`` (the paper's eq. 3 has ``r_k = b_1 − y_k`` because its
slope is 0).  Writing ``w = 1 + w'`` and appending the mean row gives the
underdetermined system ``A w' = [−L·1; 0]`` with ``A = [L; 1ᵀ]``, whose least-norm
solution ``w' = Aᵀ (A Aᵀ)⁻¹ rhs`` is found by a Cholesky factorisation of the
small Gram matrix ``A Aᵀ``.

Constraint syntax (:func:`parse_constraint`)::

    response~x1[+x2...]=b1[,b2...][@intercept]

``stature_cm~fat_percent=0`` asks for a weighted slope of stature on fat % of 0;
``stature_cm~fat_percent=0@165.2`` also fixes the intercept at a population value.
Without ``@`` the intercept is ``mean(y) − Σ b^j mean(x^j)`` (unweighted sample
means), so the weighted line passes through the sample means; for slope 0 that
is the sample mean of the response, the paper's choice.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

from ..errors import CalibrationError, ComputationError, ParameterError

__all__ = [
    "CalibrationConstraint",
    "CalibrationResult",
    "CalibrationWarning",
    "DEFAULT_CONSTRAINT",
    "DEFAULT_BOUNDS",
    "calibrate",
    "parse_constraint",
    "parse_constraints",
    "weighted_coefficients",
    "weighted_slope",
]

DEFAULT_CONSTRAINT = "stature_cm~fat_percent=0"
DEFAULT_BOUNDS = (0.1, 10.0)

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_SPEC = re.compile(
    rf"^\s*(?P<response>{_NAME})\s*~\s*(?P<regressors>{_NAME}(?:\s*\+\s*{_NAME})*)\s*"
    rf"=\s*(?P<slopes>{_NUMBER}(?:\s*,\s*{_NUMBER})*)\s*(?:@\s*(?P<intercept>{_NUMBER})\s*)?$"
)
_SYNTAX = "response~x1[+x2...]=b1[,b2...][@intercept], e.g. 'stature_cm~fat_percent=0'"


class CalibrationWarning(UserWarning):
    """A calibration succeeded but some weights are negative."""


@dataclass(frozen=True)
class CalibrationConstraint:
    """The weighted fit of ``response`` on ``[1, *regressors]`` must equal ``[intercept, *coefficients]``.

    response : str
    regressors : tuple of str, (q,)
    coefficients : tuple of float, (q,)
        target slopes, one per regressor.
    intercept : float or None
        population intercept; None means ``mean(y) − Σ b^j mean(x^j)``.
    """

    response: str
    regressors: tuple
    coefficients: tuple
    intercept: float | None = None

    def __post_init__(self):
        regs = (self.regressors,) if isinstance(self.regressors, str) else tuple(self.regressors)
        coefs = tuple(float(c) for c in np.atleast_1d(self.coefficients))
        object.__setattr__(self, "regressors", tuple(str(r) for r in regs))
        object.__setattr__(self, "coefficients", coefs)
        if self.intercept is not None:
            object.__setattr__(self, "intercept", float(self.intercept))
        if not self.regressors:
            raise ParameterError(f"calibration constraint on {self.response!r} has no regressor")
        if len(self.coefficients) != len(self.regressors):
            raise ParameterError(
                f"calibration constraint {self.response!r}: {len(self.regressors)} regressors "
                f"{self.regressors} but {len(self.coefficients)} slopes {self.coefficients}"
            )
        if len(set(self.regressors)) != len(self.regressors) or self.response in self.regressors:
            raise ParameterError(
                f"calibration constraint: response {self.response!r} and regressors "
                f"{self.regressors} must all be distinct"
            )
        values = self.coefficients + ((self.intercept,) if self.intercept is not None else ())
        if not all(math.isfinite(v) for v in values):
            raise ParameterError(f"calibration constraint {self}: coefficients must be finite")

    def __str__(self) -> str:
        text = f"{self.response}~{'+'.join(self.regressors)}=" + ",".join(
            repr(c) for c in self.coefficients
        )
        return text if self.intercept is None else f"{text}@{self.intercept!r}"


def parse_constraint(spec: str | CalibrationConstraint) -> CalibrationConstraint:
    """Parse ``'response~x1[+x2...]=b1[,b2...][@intercept]'``; raise ParameterError if malformed."""
    if isinstance(spec, CalibrationConstraint):
        return spec
    if not isinstance(spec, str):
        raise ParameterError(f"calibration constraint must be a string, got {type(spec).__name__}")
    match = _SPEC.match(spec)
    if match is None:
        raise ParameterError(f"malformed calibration constraint {spec!r}; expected {_SYNTAX}")
    regressors = tuple(r.strip() for r in match["regressors"].split("+"))
    slopes = tuple(float(s) for s in match["slopes"].split(","))
    intercept = None if match["intercept"] is None else float(match["intercept"])
    return CalibrationConstraint(match["response"], regressors, slopes, intercept)


def parse_constraints(specs) -> tuple:
    """Constraints from one spec, a ``';'``-separated string of specs, or an iterable of specs/constraints."""
    if isinstance(specs, (str, CalibrationConstraint)):
        specs = [specs] if isinstance(specs, CalibrationConstraint) else specs.split(";")
    out = tuple(parse_constraint(s) for s in specs)
    if not out:
        raise ParameterError(f"no calibration constraint given; expected {_SYNTAX}")
    return out


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Calibrated weights and the auxiliary regressions before and after.

    weights : (n,) float64
        mean 1.
    constraints : tuple of CalibrationConstraint, (c,)
    intercepts : tuple of float, (c,)
        the intercept each constraint imposed (given or defaulted).
    coefficients_before : tuple of (q_i + 1,) arrays
        unweighted least-squares ``[intercept, slopes...]`` of each constraint.
    coefficients_after : tuple of (q_i + 1,) arrays
        the same fit with ``weights``; equals ``[intercept, *constraint.coefficients]``.
    n_negative : int
        how many weights are below 0.
    bounds : (float, float) or None
        the weight range of the bounded variant.
    """

    weights: np.ndarray
    constraints: tuple
    intercepts: tuple
    coefficients_before: tuple
    coefficients_after: tuple
    n_negative: int
    bounds: tuple | None = None

    @property
    def bounded(self) -> bool:
        return self.bounds is not None

    @property
    def slopes_before(self) -> tuple:
        """Per constraint, the (q_i,) unweighted slopes."""
        return tuple(c[1:] for c in self.coefficients_before)

    @property
    def slopes_after(self) -> tuple:
        """Per constraint, the (q_i,) weighted slopes."""
        return tuple(c[1:] for c in self.coefficients_after)

    def summary(self) -> str:
        """A few human-readable lines: weight range and each constraint's slopes before/after."""
        w = self.weights
        lines = [
            f"calibration of {w.size} examples"
            + (f", weights bounded to [{self.bounds[0]:g}, {self.bounds[1]:g}]" if self.bounded else "")
            + f": weights min {w.min():.4f} max {w.max():.4f} mean {w.mean():.12f}, "
            f"{self.n_negative} negative"
        ]
        for con, a, before, after in zip(
            self.constraints, self.intercepts, self.coefficients_before, self.coefficients_after
        ):
            for j, name in enumerate(con.regressors):
                lines.append(
                    f"  {con.response} ~ {name}: slope {before[j + 1]:.6g} -> {after[j + 1]:.3g} "
                    f"(target {con.coefficients[j]:g}, intercept {a:.6g})"
                )
        return "\n".join(lines)


def weighted_coefficients(x: np.ndarray, y: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Weighted least-squares ``[intercept, slopes...]`` of y on ``[1, x]``.

    x : (n,) or (n, q); y : (n,); w : (n,) or None (all 1) -> (q + 1,).
    Negative weights are allowed (the algebra only needs ``Σ w ≠ 0`` and a
    non-singular weighted scatter), as a calibration may produce them.
    """
    x = np.asarray(x, dtype=np.float64)
    x = x[:, None] if x.ndim == 1 else x
    y = np.asarray(y, dtype=np.float64)
    w = np.ones(y.shape[0]) if w is None else np.asarray(w, dtype=np.float64)
    # Centring at the weighted means decouples the intercept and keeps the
    # scatter matrix well conditioned (statures ~170 vs fat % ~30).
    xm = w @ x / w.sum()
    ym = w @ y / w.sum()
    xc, yc = x - xm, y - ym
    slopes = np.linalg.solve((xc * w[:, None]).T @ xc, (xc * w[:, None]).T @ yc)
    return np.concatenate([[ym - xm @ slopes], slopes])


def weighted_slope(x: np.ndarray, y: np.ndarray, w: np.ndarray | None = None) -> tuple:
    """``(intercept, slope)`` of the weighted least-squares line of y on x; x, y, w : (n,)."""
    a, b = weighted_coefficients(x, y, w)
    return float(a), float(b)


def _column(data: Mapping, name: str) -> np.ndarray:
    """data[name] as a finite (n,) float64 array, or ParameterError."""
    if name not in data:
        raise ParameterError(
            f"calibration variable {name!r} is not measured; available: {sorted(data)}"
        )
    col = np.asarray(data[name], dtype=np.float64)
    if col.ndim != 1 or not np.all(np.isfinite(col)):
        raise ParameterError(
            f"calibration variable {name!r} must be a finite 1-D array, got shape {col.shape}"
        )
    return col


def _constraint_rows(data: Mapping, con: CalibrationConstraint) -> tuple:
    """Rows ``L[j, k] = x_k^j r_k`` of one constraint -> (L (q+1, n), intercept, before (q+1,))."""
    y = _column(data, con.response)
    x = np.column_stack([_column(data, r) for r in con.regressors])  # (n, q)
    if x.shape[0] != y.shape[0]:
        raise ParameterError(f"calibration variables of {con} have different lengths")
    for j, name in enumerate(con.regressors):
        if np.ptp(x[:, j]) == 0.0:
            raise ParameterError(
                f"calibration regressor {name!r} of {con} has no variance (all {x[0, j]:g})"
            )
    centred = x - x.mean(axis=0)
    if np.linalg.matrix_rank(centred / np.abs(centred).max(axis=0)) < x.shape[1]:
        raise ParameterError(f"calibration regressors of {con} are collinear")
    before = weighted_coefficients(x, y)
    b = np.asarray(con.coefficients)
    a = float(y.mean() - x.mean(axis=0) @ b) if con.intercept is None else con.intercept
    design = np.column_stack([np.ones_like(y), x])  # (n, q+1)
    residual = design @ np.concatenate([[a], b]) - y  # r_k = x_k·β − y_k
    return (design * residual[:, None]).T, a, before


def _system(rows: Sequence[np.ndarray], n: int) -> tuple:
    """Stack constraint rows with the mean row, A w = t; scale rows to unit norm.

    rows : list of (q_i+1, n) -> (A (m, n), t (m,)), all-zero rows (already
    satisfied by every w) dropped.
    """
    a = np.vstack(list(rows) + [np.ones((1, n))])
    t = np.zeros(a.shape[0])
    t[-1] = n
    norms = np.linalg.norm(a, axis=1)
    keep = norms > 0
    # Scaling each equation leaves the solution set unchanged but makes the
    # Gram matrix's diagonal 1, so Cholesky sees the real (in)dependence.
    return a[keep] / norms[keep, None], t[keep] / norms[keep]


def _tolerance(n: int) -> float:
    """Allowed |A w − t| per unit-norm row; |w| ~ √n so round-off is ~ε√n."""
    return 1e-9 * math.sqrt(n)


def _least_norm(a: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Weights w = 1 + Aᵀ(AAᵀ)⁻¹(t − A1) closest to 1 with A w = t; a : (m, n), t : (m,) -> (n,)."""
    import scipy.linalg  # on first use: calibrating needs it, modify does not
    n = a.shape[1]
    rhs = t - a.sum(axis=1)
    try:
        factor = scipy.linalg.cho_factor(a @ a.T, lower=True, check_finite=False)
        w = 1.0 + a.T @ scipy.linalg.cho_solve(factor, rhs, check_finite=False)
    except np.linalg.LinAlgError:
        w = None
    if w is None or np.abs(a @ w - t).max() > _tolerance(n):
        # Dependent constraints: SVD least norm, which is exact if they are consistent.
        w = 1.0 + scipy.linalg.lstsq(a, rhs, cond=1e-12, check_finite=False)[0]
        gap = np.abs(a @ w - t).max()
        if gap > _tolerance(n):
            raise CalibrationError(
                f"calibration cannot be satisfied: the {a.shape[0] - 1} constraint equations and "
                f"mean(w)=1 are inconsistent for these {n} examples (residual {gap:.3g})"
            )
    return w


def _feasible_point(a: np.ndarray, t: np.ndarray, bounds: tuple) -> np.ndarray:
    """A w with A w = t inside the bounds (linear programme), or CalibrationError; -> (n,)."""
    n = a.shape[1]
    import scipy.optimize  # slow to import; only the bounded variant needs it

    lp = scipy.optimize.linprog(
        np.zeros(n), A_eq=a, b_eq=t, bounds=[bounds] * n, method="highs"
    )
    if lp.status == 2:
        raise CalibrationError(
            f"calibration cannot be satisfied with weights in [{bounds[0]:g}, {bounds[1]:g}]: "
            f"no such weights meet the constraints"
        )
    if not lp.success:
        raise ComputationError(f"calibration feasibility check failed: {lp.message}")
    return lp.x


def _slsqp(a: np.ndarray, t: np.ndarray, bounds: tuple, start: np.ndarray) -> np.ndarray:
    """½|w − 1|² subject to A w = t and the bounds, by scipy's SLSQP; -> (n,)."""
    import scipy.optimize

    res = scipy.optimize.minimize(
        lambda w: 0.5 * np.sum((w - 1.0) ** 2),
        start,
        jac=lambda w: w - 1.0,
        method="SLSQP",
        bounds=[bounds] * a.shape[1],
        constraints=[{"type": "eq", "fun": lambda w: a @ w - t, "jac": lambda w: a}],
        options={"maxiter": 500, "ftol": 1e-14},
    )
    return np.clip(res.x, *bounds)


def _dual_newton(a: np.ndarray, t: np.ndarray, bounds: tuple, w0: np.ndarray) -> np.ndarray | None:
    """Polish to the exact optimum: semi-smooth Newton on the dual; None if it does not converge.

    The optimum is ``w = clip(1 + Aᵀμ, lo, hi)`` with ``A w = t``; once the set of
    free weights is right, one Newton step solves the equations exactly.
    a : (m, n), t : (m,), w0 : (n,) approximate solution -> (n,).
    """
    import scipy.linalg  # on first use: calibrating needs it, modify does not
    lo, hi = bounds
    tol = _tolerance(a.shape[1])
    free = (w0 > lo + 1e-9) & (w0 < hi - 1e-9)
    mu = scipy.linalg.lstsq(a[:, free].T, w0[free] - 1.0)[0] if free.any() else np.zeros(len(t))

    def dual(mu):  # concave dual objective and its maximiser over the box
        w = np.clip(1.0 + a.T @ mu, lo, hi)
        return 0.5 * np.sum((w - 1.0) ** 2) - mu @ (a @ w - t), w

    value, w = dual(mu)
    for _ in range(100):
        grad = t - a @ w
        if np.abs(grad).max() <= tol:
            return w
        free = (1.0 + a.T @ mu > lo) & (1.0 + a.T @ mu < hi)
        step = scipy.linalg.lstsq(a[:, free] @ a[:, free].T, grad)[0]
        for _ in range(60):  # backtracking keeps the dual increasing
            new_value, new_w = dual(mu + step)
            if new_value >= value - 1e-14 * abs(value):
                break
            step = step * 0.5
        mu, value, w = mu + step, new_value, new_w
    return None


def _bounded(a: np.ndarray, t: np.ndarray, bounds: tuple) -> np.ndarray:
    """The calibration with weights kept in ``bounds``; a : (m, n), t : (m,) -> (n,)."""
    try:
        w = _least_norm(a, t)
        if w.min() >= bounds[0] and w.max() <= bounds[1]:
            return w  # the unbounded optimum already respects the bounds
    except CalibrationError:
        pass  # dependent constraints: the LP below gives the definitive answer
    start = _feasible_point(a, t, bounds)
    approx = _slsqp(a, t, bounds, start)
    w = _dual_newton(a, t, bounds, approx)
    if w is None:
        if np.abs(a @ approx - t).max() > _tolerance(a.shape[1]):
            raise ComputationError("bounded calibration did not converge")
        w = approx
    return w


def _check_bounds(bounds) -> tuple | None:
    """Validate ``(lo, hi)`` with lo < 1 < hi (mean(w) = 1 must be reachable)."""
    if bounds is None:
        return None
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ParameterError(f"calibration bounds must be two numbers (lo, hi), got {bounds!r}")
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < 1.0 < hi):
        raise ParameterError(
            f"calibration bounds ({lo:g}, {hi:g}) must be finite with lo < 1 < hi, e.g. {DEFAULT_BOUNDS}"
        )
    return lo, hi


def calibrate(
    data: Mapping[str, np.ndarray],
    constraints: str | CalibrationConstraint | Iterable = DEFAULT_CONSTRAINT,
    bounds: tuple | None = None,
) -> CalibrationResult:
    """Weights closest to 1 (in ½Σ(w−1)²) with mean 1 that give each constraint's regression its coefficients.

    data : mapping name -> (n,) measured values of every example.
    constraints : spec string(s) (see :func:`parse_constraint`) or CalibrationConstraint(s).
    bounds : (lo, hi) with lo < 1 < hi, or None for the closed-form least-norm solution.

    Raises CalibrationError when no weights (within bounds) satisfy the constraints,
    ParameterError for unknown variables or bad bounds; warns CalibrationWarning
    when some weights are negative.
    """
    cons = parse_constraints(constraints)
    bounds = _check_bounds(bounds)
    try:
        with np.errstate(over="raise", invalid="raise"):
            parts = [_constraint_rows(data, c) for c in cons]
            n = parts[0][0].shape[1]
            if any(p[0].shape[1] != n for p in parts):
                raise ParameterError("calibration variables have different numbers of examples")
            a, t = _system([p[0] for p in parts], n)
            w = _least_norm(a, t) if bounds is None else _bounded(a, t, bounds)
            w = w * (n / w.sum())  # remove round-off so mean(w) = 1 to the last bit
    except FloatingPointError:
        raise CalibrationError(f"calibration cannot satisfy {'; '.join(map(str, cons))}: the weights overflow "
                               f"(a target far beyond what reweighting this sample can reach)") from None
    if not np.isfinite(w).all():
        raise CalibrationError(f"calibration cannot satisfy {'; '.join(map(str, cons))}: the weights are not finite")
    after = []
    for con in cons:
        x = np.column_stack([_column(data, r) for r in con.regressors])
        try:
            after.append(weighted_coefficients(x, _column(data, con.response), w))
        except np.linalg.LinAlgError:
            raise CalibrationError(
                f"calibration left no weighted variance in the regressors of {con}"
            ) from None
    # The solve is exact for a consistent system; contradictory constraints (two slopes for the
    # same pair) come back as a least-squares compromise that meets neither.
    for con, coef, icpt, before in zip(cons, after, (p[1] for p in parts), (p[2] for p in parts)):
        want = np.array([icpt, *con.coefficients])
        # Relative to the data's own coefficients, not the target: a huge target must not widen its own check.
        scale = max(1.0, float(np.abs(before).max()))
        if not np.all(np.isfinite(coef)) or np.abs(coef - want).max() > 1e-6 * scale:
            raise CalibrationError(
                f"calibration cannot satisfy {con}: the weighted fit reaches coefficients "
                f"{np.round(coef, 6).tolist()} instead of {np.round(want, 6).tolist()} (contradictory constraints?)"
            )
    n_negative = int(np.sum(w < 0))
    if n_negative:
        warnings.warn(
            f"calibration gave {n_negative} of {n} weights below 0 (min {w.min():.3g}); "
            f"consider bounds such as {DEFAULT_BOUNDS}",
            CalibrationWarning,
            stacklevel=2,
        )
    w.setflags(write=False)
    return CalibrationResult(
        weights=w,
        constraints=cons,
        intercepts=tuple(p[1] for p in parts),
        coefficients_before=tuple(p[2] for p in parts),
        coefficients_after=tuple(after),
        n_negative=n_negative,
        bounds=bounds,
    )
