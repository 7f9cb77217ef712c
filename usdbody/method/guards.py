"""Guards on the model's use: how far targets lie from the sample, results that miss, fits too thin to trust.

Each is a small pure function so the rules the README states are checked in one place:

- a target beyond ``WARN_SDS`` (2) weighted sample SDs from the weighted mean warns, one beyond
  ``REFUSE_SDS`` (3) is refused unless extrapolation is allowed (then it warns);
- a target outside the sample's range warns;
- a result whose measured value misses its target by more than ``MISS_SDS`` (0.5) SD warns with
  the value reached;
- a fit with fewer than ``MIN_RESIDUAL_DOF`` (10) residual degrees of freedom warns, and one whose
  regression is not identifiable (no residual degree of freedom, or a rank-deficient weighted
  design) is refused.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import ParameterError

WARN_SDS = 2.0
REFUSE_SDS = 3.0
MISS_SDS = 0.5
MIN_RESIDUAL_DOF = 10


class ExtrapolationWarning(UserWarning):
    """A target far from the model's sample."""


class TargetMissedWarning(UserWarning):
    """A result whose measured parameter misses its target."""


class ThinSampleWarning(UserWarning):
    """A fit with few residual degrees of freedom."""


def target_sds(x, parameters) -> np.ndarray:
    """(p,) distance of each target from the weighted sample mean, in weighted sample SDs.

    x : (p,) targets ; parameters : p ParameterInfo records (mean, std weighted by the fit's weights)
    """
    x = np.asarray(x, dtype=np.float64)
    mean = np.array([p.mean for p in parameters], dtype=np.float64)
    std = np.array([p.std for p in parameters], dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.abs(x - mean) / std
    return np.where(std > 0, d, np.where(x == mean, 0.0, np.inf))


def check_targets(x, parameters, allow_extrapolation: bool = False, what: str = "target") -> list:
    """Warn for targets beyond 2 SD or outside the sample range; ParameterError beyond 3 SD unless allowed.

    Returns the warning messages (also issued as ExtrapolationWarning).
    """
    notes = []
    for v, info, sds in zip(np.asarray(x, dtype=np.float64), parameters, target_sds(x, parameters)):
        outside = not info.minimum <= v <= info.maximum
        if sds <= WARN_SDS and not outside:
            continue
        where = (f"is outside the sample range [{info.minimum:.4g}, {info.maximum:.4g}] ({sds:.2f} SD"
                 if outside else f"is {sds:.2f} SD")
        msg = f"{what} {info.name}={v:g} {where} from the weighted sample mean {info.mean:.4g}, SD {info.std:.3g})"
        if not outside:
            msg = msg[:-1]
        if sds > REFUSE_SDS and not allow_extrapolation:
            raise ParameterError(f"{msg}; beyond {REFUSE_SDS:g} SD the linear model is not trusted "
                                 f"(--allow-extrapolation to force)")
        warnings.warn(msg, ExtrapolationWarning, stacklevel=2)
        notes.append(msg)
    return notes


def missed_targets(names, target, measured, parameters) -> list:
    """[(name, target, measured, miss in SD)] for parameters whose result misses by more than MISS_SDS."""
    out = []
    for n, t, m, info in zip(names, np.asarray(target, float), np.asarray(measured, float), parameters):
        miss = abs(m - t) / info.std if info.std > 0 else (0.0 if m == t else np.inf)
        if miss > MISS_SDS:
            out.append((n, float(t), float(m), float(miss)))
    return out


EXACT_HINT = "--exact iterates toward it; a target far from the sample may not be reachable"


def warn_missed(what: str, names, target, measured, parameters, hint: str = EXACT_HINT) -> list:
    """Issue a TargetMissedWarning per missed target of ``what`` (e.g. "variant heavy"); returns the messages."""
    notes = []
    for n, t, m, miss in missed_targets(names, target, measured, parameters):
        msg = f"{what}: {n} reached {m:.4g}, not the target {t:.4g} ({miss:.2f} SD off; {hint})"
        warnings.warn(msg, TargetMissedWarning, stacklevel=2)
        notes.append(msg)
    return notes


def residual_dof(n_bodies: int, n_parameters: int) -> int:
    """Residual degrees of freedom of a regression on ``n_parameters`` regressors plus an intercept."""
    return int(n_bodies) - int(n_parameters) - 1


def check_identifiable(x, weights, names) -> list:
    """Refuse a regression that cannot be identified; warn when it has few residual degrees of freedom.

    x : (n, p) regressors ; weights : (n,) sample weights ; names : p parameter names
    Returns the warning messages (also issued as ThinSampleWarning).
    """
    x = np.asarray(x, dtype=np.float64)
    n, p = x.shape
    dof = residual_dof(n, p)
    if dof < 1:
        raise ParameterError(f"{n} bodies for {p} parameters leave {dof} residual degrees of freedom; the "
                             f"regression is not identifiable (need at least {p + 2} bodies)")
    w = np.asarray(weights, dtype=np.float64)
    design = np.column_stack([np.ones(n), x]) * np.sqrt(np.abs(w))[:, None]
    scale = np.abs(design).max(axis=0)
    rank = int(np.linalg.matrix_rank(design / np.where(scale > 0, scale, 1.0)))
    if rank < p + 1:
        flat = [nm for nm, col in zip(names, x.T) if np.ptp(col) == 0]
        why = (f"{', '.join(flat)} {'has' if len(flat) == 1 else 'have'} the same value on every body "
               f"(no variance)" if flat
               else "the parameters are linearly dependent on these bodies")
        raise ParameterError(f"the regression on {', '.join(names)} is not identifiable: {why} "
                             f"(design rank {rank}, need {p + 1})")
    notes = []
    if dof < MIN_RESIDUAL_DOF:
        msg = (f"{n} bodies for {p} parameters leave {dof} residual degree{'s' if dof != 1 else ''} of "
               f"freedom (fewer than {MIN_RESIDUAL_DOF}): the slopes, their standard errors and p-values "
               f"are unreliable; use at least {p + 1 + MIN_RESIDUAL_DOF} bodies")
        warnings.warn(msg, ThinSampleWarning, stacklevel=2)
        notes.append(msg)
    return notes
