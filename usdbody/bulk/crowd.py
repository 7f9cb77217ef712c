"""Crowds: parameters drawn from a population distribution, identities from the model's own residuals.

A person is x ~ N(mean, diag(sd) R diag(sd)) over the model's parameters (R: correlations), and an
identity r ~ N(0, Σ_r) in the model's coefficient space, Σ_r the weighted covariance of the
examples' residuals c_i − E(x_i) (what the parameters do not explain: the "who" of each example).
The body is the model's E(x) + r, then moved (the modifier, identity kept) until its measured
parameters meet x; so each person has the drawn measurements and a face-to-feet shape of their own.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, ParameterError

_SET = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*([-+0-9.eE]+)\s*(?:±|\+-|\+/-)\s*([-+0-9.eE]+)\s*$")


@dataclass(frozen=True)
class Distribution:
    """A population over the model's parameters: means (p,), sds (p,), correlation (p, p)."""

    names: tuple
    means: np.ndarray
    sds: np.ndarray
    correlation: np.ndarray

    @property
    def covariance(self) -> np.ndarray:
        return self.correlation * np.outer(self.sds, self.sds)


def weighted_moments(x: np.ndarray, w: np.ndarray) -> tuple:
    """(mean (p,), covariance (p, p)) of rows x (n, p) with weights w (n,), divisor sum(w) − 1 in
    units of mean weight (as the model's parameter SDs)."""
    w = np.asarray(w, float) * (len(w) / np.sum(w))
    mean = w @ x / len(w)
    d = x - mean
    return mean, (d * w[:, None]).T @ d / (len(w) - 1)


def model_distribution(model) -> Distribution:
    """The model's own sample: its calibrated means and SDs and the examples' correlations."""
    names = model.parameter_names
    x = np.stack([model.measurements_[p] for p in names], axis=1)
    _, cov = weighted_moments(x, model.weights_)
    sd = np.sqrt(np.diag(cov))
    corr = cov / np.outer(sd, sd)
    means = np.array([p.mean for p in model.parameters_])
    sds = np.array([p.std for p in model.parameters_])
    return Distribution(tuple(names), means, sds, corr)


def parse_set(items, names) -> dict:
    """{param: (mean, sd)} from ``param=MEAN±SD`` (or ``+-``) items; ParameterError naming a bad one."""
    out = {}
    for item in items:
        m = _SET.match(item)
        if not m:
            raise ParameterError(f"--set {item!r}: expected param=MEAN±SD (or MEAN+-SD), e.g. fat_percent=30±5")
        p, mean, sd = m.group(1), float(m.group(2)), float(m.group(3))
        if p not in names:
            raise ParameterError(f"--set {p}: not a parameter of the model ({', '.join(names)})")
        if p in out:
            raise ParameterError(f"--set {p}: is given twice")
        if not (np.isfinite(mean) and np.isfinite(sd) and sd >= 0):
            raise ParameterError(f"--set {item!r}: the mean must be finite and the SD finite and >= 0")
        out[p] = (mean, sd)
    return out


def read_distribution(path, names) -> tuple:
    """({param: (mean, sd)}, {(a, b): correlation}) of a CSV with columns parameter, mean, sd and,
    optionally, one column per parameter holding its correlations (a survey's summary table)."""
    path = Path(path)
    try:
        rows = list(csv.DictReader(path.read_text(encoding="utf-8-sig").splitlines()))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot be read ({exc})") from None
    if not rows or not {"parameter", "mean", "sd"} <= set(rows[0]):
        raise InputError(f"{path}: a distribution CSV needs columns parameter, mean, sd "
                         f"(and optionally one correlation column per parameter)")
    moments, corr = {}, {}
    for i, r in enumerate(rows, start=2):
        p = (r.get("parameter") or "").strip()
        if p not in names:
            raise InputError(f"{path} line {i}: {p!r} is not a parameter of the model ({', '.join(names)})")
        try:
            mean, sd = float(r["mean"]), float(r["sd"])
        except (TypeError, ValueError):
            raise InputError(f"{path} line {i}: mean and sd must be numbers, got {r['mean']!r}, {r['sd']!r}") from None
        if not (np.isfinite(mean) and np.isfinite(sd) and sd >= 0):
            raise InputError(f"{path} line {i}: mean must be finite and sd finite and >= 0")
        moments[p] = (mean, sd)
        for q in names:
            v = (r.get(q) or "").strip()
            if v:
                try:
                    c = float(v)
                except ValueError:
                    raise InputError(f"{path} line {i}: correlation {p}/{q} {v!r} is not a number") from None
                if not -1 <= c <= 1 or (q == p and c != 1):
                    raise InputError(f"{path} line {i}: correlation {p}/{q} = {c} must be in [-1, 1] (1 with itself)")
                corr[(p, q)] = c
    for (p, q), c in corr.items():
        if (q, p) in corr and corr[(q, p)] != c:
            raise InputError(f"{path}: correlation {p}/{q} is {c} but {q}/{p} is {corr[(q, p)]}")
    return moments, corr


def distribution(model, moments: dict, correlations: dict | None = None) -> Distribution:
    """The model's own distribution with the given means/SDs and correlations put in.

    Parameters not given keep the model's calibrated mean and SD; correlations not given keep the
    examples' (zero between a given and a not-given parameter when moments change). Refuses a
    correlation matrix that is not positive semi-definite.
    """
    base = model_distribution(model)
    names = base.names
    means, sds, corr = base.means.copy(), base.sds.copy(), base.correlation.copy()
    for p, (m, s) in moments.items():
        i = names.index(p)
        means[i], sds[i] = m, s
    for (p, q), c in (correlations or {}).items():
        i, j = names.index(p), names.index(q)
        corr[i, j] = corr[j, i] = c
    if np.linalg.eigvalsh(corr).min() < -1e-9:
        raise ParameterError("the parameter correlations are not a valid correlation matrix (not positive semi-definite)")
    return Distribution(names, means, sds, corr)


def _sqrt_psd(cov: np.ndarray) -> np.ndarray:
    """L (d, d) with L Lᵀ = cov (symmetric PSD), by eigendecomposition (deterministic, rank-safe)."""
    vals, vecs = np.linalg.eigh((cov + cov.T) / 2)
    return vecs * np.sqrt(np.clip(vals, 0, None))


def residual_covariance(model) -> np.ndarray:
    """Σ_r (K, K): the weighted covariance of the examples' coefficient residuals c_i − E(x_i)."""
    x = np.stack([model.measurements_[p] for p in model.parameter_names], axis=1)
    r = model.coefficients_ - model.predict(x)
    return weighted_moments(r, model.weights_)[1]


def draw_people(model, dist: Distribution, count: int, seed: int, max_sd: float = 3.0) -> tuple:
    """(x (count, p), r (count, K)) for ``count`` people, deterministic for ``seed``.

    The parameters are a Latin hypercube in the standard normal's quantiles, moment-matched (the
    sample of z made exactly zero-mean and white) and then correlated by the distribution's
    covariance: a crowd of any size > p has exactly the requested means, SDs and correlations
    (independent draws would stray by 1/sqrt(N) SD: 0.1 SD for 100 people), before any redraw. Draws beyond ``max_sd`` of the model's sample SDs (the model
    refuses to extrapolate that far) are replaced by fresh independent draws, so a requested
    distribution much wider than the model's sample comes out narrower; the index CSV shows what
    was drawn.
    """
    from scipy.stats import norm, qmc

    if count < 1:
        raise ParameterError(f"--count {count}: must be at least 1")
    rng = np.random.default_rng(seed)
    p = len(dist.names)
    lx = _sqrt_psd(dist.covariance)
    lr = _sqrt_psd(residual_covariance(model))
    mean = np.array([q.mean for q in model.parameters_])
    std = np.array([q.std for q in model.parameters_])
    z = norm.ppf(qmc.LatinHypercube(d=p, seed=rng).random(count))
    if count > p + 1:
        z = z - z.mean(axis=0)
        evals, evecs = np.linalg.eigh(np.cov(z.T).reshape(p, p))
        if evals.min() > 1e-12:
            z = z @ (evecs / np.sqrt(evals)) @ evecs.T
    x = dist.means + z @ lx.T

    def inside(v):
        return np.all(np.abs(v - mean) <= max_sd * std, axis=-1)

    for i in np.flatnonzero(~inside(x)):
        for _ in range(1000):
            v = dist.means + lx @ rng.standard_normal(p)
            if inside(v):
                x[i] = v
                break
        else:
            raise ParameterError(f"the requested distribution lies beyond {max_sd:g} of the model's sample SDs "
                                 f"for nearly every draw; fit a model on a sample that covers it")
    r = (lr @ rng.standard_normal((lr.shape[0], count))).T
    return x, r
