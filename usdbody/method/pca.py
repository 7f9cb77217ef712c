"""Grouped PCA of body vectors (paper §2): one PCA per (component, axis) group, exact round trips through per-body residuals.

A body vector B = (J, D) is split into named groups, by default the paper's
nine: joint translation x/y/z, joint scale x/y/z and vertex displacement x/y/z.
Each group is a column slice of the body vector (e.g. ``scale_x`` holds
``scales[..., :, 0]``) and gets its own PCA.  Per group the number of kept
components is the smallest reaching the requested fraction of variance, capped
at ``max_components``; the part of a body outside the kept components is
returned by :meth:`GroupedPCA.transform` as its residual, so
``inverse_transform(*transform(bv))`` reproduces ``bv`` to round-off.

Components come from an economy decomposition of the centred (n_samples,
n_features) data matrix (its SVD, or for wide groups the eigen-decomposition of
the n x n Gram matrix), which costs O(n² f) and is cheap for a few hundred
examples even with 13 380 displacement features.  Directions with a singular
value below 1e-6 of the largest are never kept.  Signs are deterministic: each
component's entry of largest magnitude (the first such, in ties) is positive.

Coefficients of all groups are stacked into one vector per body (the
regression's responses) named ``"<group>:<index>"``, index 0-based, e.g.
``"scale_x:0"`` is the first scale-x component.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np

from ..errors import ParameterError, SkeletonMismatchError, TopologyError
from ..types import BodyVectors

__all__ = [
    "COMPONENTS",
    "DEFAULT_GROUPS",
    "GroupedPCA",
    "PCAGroup",
    "check_groups",
    "flatten",
    "unflatten",
]

COMPONENTS = ("translations", "scales", "displacements")
_LABELS = {"translations": "translation", "scales": "scale", "displacements": "displacement"}


class PCAGroup(NamedTuple):
    """A column slice of the body vector: ``getattr(bv, component)[..., :, axis]``.

    name : str, e.g. ``"scale_x"``.
    component : ``"translations"``, ``"scales"`` or ``"displacements"``.
    axis : 0, 1, 2, or None for all three axes in one group (features interleaved x, y, z).
    """

    name: str
    component: str
    axis: int | None


DEFAULT_GROUPS = tuple(
    PCAGroup(f"{_LABELS[comp]}_{label}", comp, axis)
    for comp in COMPONENTS
    for axis, label in enumerate("xyz")
)


def check_groups(groups) -> tuple:
    """Validate groups: unique names, known components, every (component, axis) covered exactly once.

    groups : iterable of PCAGroup or (name, component, axis) -> tuple of PCAGroup.
    """
    try:
        out = tuple(PCAGroup(*g) for g in groups)
    except TypeError:
        raise ParameterError("PCA groups must be (name, component, axis) triples") from None
    if not out:
        raise ParameterError("no PCA group given")
    names = [g.name for g in out]
    if len(set(names)) != len(names) or not all(isinstance(n, str) and n for n in names):
        raise ParameterError(f"PCA group names {names} must be unique non-empty strings")
    covered = {}
    for g in out:
        if g.component not in COMPONENTS:
            raise ParameterError(f"PCA group {g.name!r}: component {g.component!r} not one of {COMPONENTS}")
        if g.axis not in (0, 1, 2, None):
            raise ParameterError(f"PCA group {g.name!r}: axis {g.axis!r} not one of 0, 1, 2, None")
        for axis in (0, 1, 2) if g.axis is None else (g.axis,):
            key = (g.component, axis)
            if key in covered:
                raise ParameterError(f"PCA groups {covered[key]!r} and {g.name!r} both hold {key}")
            covered[key] = g.name
    missing = [key for key in ((c, a) for c in COMPONENTS for a in range(3)) if key not in covered]
    if missing:
        raise ParameterError(f"PCA groups leave body-vector parts {missing} uncovered")
    return out


def _slice(array: np.ndarray, axis: int | None) -> np.ndarray:
    """(..., count, 3) -> (..., count) for one axis, or (..., 3 * count) for all."""
    if axis is None:
        return array.reshape(array.shape[:-2] + (-1,))
    return array[..., axis]


def flatten(bv: BodyVectors, groups=DEFAULT_GROUPS) -> dict:
    """Group name -> (..., n_features) float64 slice of the body vectors (copies)."""
    return {g.name: np.array(_slice(getattr(bv, g.component), g.axis)) for g in check_groups(groups)}


def unflatten(arrays: Mapping[str, np.ndarray], groups, counts: Mapping[str, int]) -> BodyVectors:
    """Inverse of :func:`flatten`.

    arrays : group name -> (..., n_features); counts : component -> number of joints/vertices.
    """
    groups = check_groups(groups)
    lead = np.shape(arrays[groups[0].name])[:-1]
    parts = {c: np.zeros(lead + (int(counts[c]), 3)) for c in COMPONENTS}
    for g in groups:
        values = np.asarray(arrays[g.name], dtype=np.float64)
        count = int(counts[g.component])
        expected = lead + ((3 * count,) if g.axis is None else (count,))
        if values.shape != expected:
            raise ParameterError(f"PCA group {g.name!r} values have shape {values.shape}, expected {expected}")
        if g.axis is None:
            parts[g.component][...] = values.reshape(lead + (count, 3))
        else:
            parts[g.component][..., g.axis] = values
    return BodyVectors(**parts)


def _lead_shape(bv: BodyVectors) -> tuple:
    """The leading (batch) shape shared by the three parts of bv, or ParameterError."""
    parts = {c: getattr(bv, c).shape for c in COMPONENTS}
    leads = {shape[:-2] for shape in parts.values()}
    if any(len(shape) < 2 or shape[-1] != 3 for shape in parts.values()) or len(leads) != 1:
        raise ParameterError(f"body vectors must be (..., count, 3) with one leading shape, got {parts}")
    return leads.pop()


def _orient(components: np.ndarray) -> np.ndarray:
    """Flip rows so each one's largest-|value| entry (first on ties) is positive; (k, f) -> (k, f)."""
    if components.shape[0] == 0:
        return components
    pivot = np.argmax(np.abs(components), axis=1)
    signs = np.sign(components[np.arange(components.shape[0]), pivot])
    return components * signs[:, None]


# Directions whose singular value is below this fraction of the largest (variance
# ratio < 1e-12) are treated as null: the Gram route below cannot resolve them,
# and the residual keeps them anyway.
_NULL = 1e-6


def _principal_axes(scaled: np.ndarray, count=None) -> tuple:
    """Singular values and orthonormal right singular vectors of the centred data.

    scaled : (n, f) ; count : None, or a function of the singular values (r,) giving how many
    leading axes are wanted -> (singular (r,) decreasing, axes (k, f)), r the numerical rank and
    k = count(singular) (r without count).
    For f > n it eigen-decomposes the n x n Gram matrix ``X Xᵀ`` (one matrix
    product and an n x n eigh) instead of LAPACK's SVD of the wide matrix,
    which is 10x slower and much worse still when BLAS threads compete.  The
    eigenvalues carry an absolute error of about ε·s₁², so relative accuracy of
    a component's variance is ε·(s₁/s)²; a Cholesky QR pass makes the axes
    orthonormal to round-off. Only the k wanted axes are formed: with 1,000 bodies and 13,380
    displacement features, forming all r would cost three more products the size of the Gram
    matrix's. Cholesky QR orthonormalises row i against the rows before it only, so the k leading
    axes are those of the full pass.
    """
    import scipy.linalg  # on first use: fitting needs it, modify does not
    n, f = scaled.shape
    if f <= n:
        _, singular, axes = np.linalg.svd(scaled, full_matrices=False)
    else:
        evals, evecs = np.linalg.eigh(scaled @ scaled.T)
        singular = np.sqrt(np.clip(evals[::-1], 0.0, None))
        evecs = evecs[:, ::-1]
    if singular.size == 0 or singular[0] == 0.0:
        return singular[:0], np.zeros((0, f))
    rank = int(np.sum(singular > _NULL * singular[0]))
    singular = singular[:rank]
    k = rank if count is None else min(int(count(singular)), rank)
    if f <= n:
        return singular, axes[:k]
    axes = (evecs[:, :k].T @ scaled) / singular[:k, None]
    chol = np.linalg.cholesky(axes @ axes.T)
    return singular, scipy.linalg.solve_triangular(chol, axes, lower=True)


def _n_keep(ratio: np.ndarray, variance: float, cap: int | None) -> int:
    """Smallest k whose cumulative explained-variance ratio reaches ``variance``, capped.

    ratio : (r,) decreasing ratios of the non-null directions.
    """
    # The tolerance lets variance=1.0 stop at the last real component.
    k = int(np.searchsorted(np.cumsum(ratio), variance - 1e-12) + 1)
    return min(k, ratio.size, cap if cap is not None else ratio.size)


class GroupedPCA:
    """One PCA per body-vector group with components chosen by explained variance.

    Parameters
    ----------
    groups : iterable of PCAGroup / (name, component, axis)
        default :data:`DEFAULT_GROUPS` (the paper's nine groups).
    variance : float in (0, 1]
        fraction of each group's variance the kept components must explain.
    max_components : int >= 1 or None
        cap on the components per group (the paper's 25); None for no cap.

    Learned attributes (dicts keyed by group name)
    ----------------------------------------------
    means_ : (f,) ; components_ : (k, f) orthonormal rows ;
    explained_variance_ : (k,) ; explained_variance_ratio_ : (k,) ;
    n_components_ : int ; total_variance_ : float ;
    n_features_ : int ; counts_ : component -> number of joints / vertices ;
    n_samples_ : int ; coefficient_names_ : tuple of ``"<group>:<i>"``.
    """

    def __init__(self, groups=DEFAULT_GROUPS, variance: float = 0.99, max_components: int | None = 25):
        self.groups = groups
        self.variance = variance
        self.max_components = max_components

    def _check_params(self) -> tuple:
        """Validated (groups, variance, max_components)."""
        groups = check_groups(self.groups)
        try:
            variance = float(self.variance)
        except (TypeError, ValueError):
            variance = float("nan")
        if not 0.0 < variance <= 1.0:
            raise ParameterError(f"PCA variance={variance:g} must be in (0, 1], e.g. 0.99")
        cap = self.max_components
        if cap is not None and (not isinstance(cap, (int, np.integer)) or cap < 1):
            raise ParameterError(f"PCA max_components={cap!r} must be an integer >= 1 or None")
        return groups, variance, None if cap is None else int(cap)

    def fit(self, bv: BodyVectors, sample_weight=None) -> "GroupedPCA":
        """Learn every group's mean and components from (n_samples, ...) body vectors.

        sample_weight : (n_samples,) non-negative weights or None; weighted means
        and covariances (normalised to mean weight 1, divisor n − 1).
        """
        groups, variance, cap = self._check_params()
        lead = _lead_shape(bv)
        if len(lead) != 1 or lead[0] < 2:
            raise ParameterError(
                f"PCA needs body vectors of at least 2 bodies, (n_bodies, count, 3), got "
                f"displacements of shape {bv.displacements.shape}"
            )
        n = lead[0]
        arrays = flatten(bv, groups)
        if any(not np.all(np.isfinite(a)) for a in arrays.values()):
            raise ParameterError("PCA body vectors contain non-finite values")
        w = self._sample_weight(sample_weight, n)
        self.means_, self.components_ = {}, {}
        self.explained_variance_, self.explained_variance_ratio_ = {}, {}
        self.n_components_, self.total_variance_, self.n_features_ = {}, {}, {}
        for g in groups:
            self._fit_group(g.name, arrays[g.name], w, variance, cap)
        self.groups_ = groups
        self.n_samples_ = n
        self.counts_ = {c: getattr(bv, c).shape[-2] for c in COMPONENTS}
        self.coefficient_names_ = tuple(
            f"{g.name}:{i}" for g in groups for i in range(self.n_components_[g.name])
        )
        return self

    @staticmethod
    def _sample_weight(sample_weight, n: int) -> np.ndarray:
        """(n,) weights with mean 1; ParameterError for bad ones."""
        if sample_weight is None:
            return np.ones(n)
        w = np.asarray(sample_weight, dtype=np.float64)
        if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0) or not w.sum() > 0:
            raise ParameterError(
                f"PCA sample_weight must be ({n},) finite, >= 0 and not all 0, got shape {w.shape}"
            )
        return w * (n / w.sum())

    def _fit_group(self, name: str, x: np.ndarray, w: np.ndarray, variance: float, cap) -> None:
        """Mean, SVD and kept components of one group; x : (n, f), w : (n,) with mean 1."""
        n = x.shape[0]
        mean = w @ x / n
        scaled = np.sqrt(w)[:, None] * (x - mean)
        # The total comes from the data, not the spectrum, so dropped null
        # directions still count in the denominator.
        total = float(np.sum(scaled**2) / (n - 1))

        def ratios(singular):
            var = singular**2 / (n - 1)
            return var / total if total > 0 else var

        # Economy decomposition of the (n, f) data matrix: n² f work, no f x f covariance.
        singular, axes = _principal_axes(scaled, lambda sv: _n_keep(ratios(sv), variance, cap))
        var = singular**2 / (n - 1)
        ratio = ratios(singular)
        k = axes.shape[0]
        self.means_[name] = mean
        self.components_[name] = _orient(axes[:k])
        self.explained_variance_[name] = var[:k]
        self.explained_variance_ratio_[name] = ratio[:k]
        self.n_components_[name] = k
        self.total_variance_[name] = total
        self.n_features_[name] = x.shape[1]

    def _check_fitted(self) -> None:
        if not hasattr(self, "components_"):
            raise ParameterError("this GroupedPCA is not fitted yet; call fit() first")

    def _check_body_vectors(self, bv: BodyVectors) -> None:
        """Raise if bv's joint or vertex count differs from the fitted one."""
        _lead_shape(bv)
        if bv.displacements.shape[-2] != self.counts_["displacements"]:
            raise TopologyError(
                f"body vectors have {bv.displacements.shape[-2]} vertices, the PCA was fitted "
                f"on {self.counts_['displacements']}"
            )
        for c in ("translations", "scales"):
            if getattr(bv, c).shape[-2] != self.counts_[c]:
                raise SkeletonMismatchError(
                    f"body vectors have {getattr(bv, c).shape[-2]} joints in {c}, the PCA was "
                    f"fitted on {self.counts_[c]}"
                )

    def transform(self, bv: BodyVectors, residual: bool = True) -> tuple:
        """Project bodies: -> (coefficients {group: (..., k)}, residual {group: (..., f)}).

        The residual is the centred body minus its projection, so
        ``mean + coefficients @ components + residual`` is the body again. With
        ``residual=False`` it is not computed (None): fitting needs the coefficients only.
        """
        self._check_fitted()
        self._check_body_vectors(bv)
        coefficients, residuals = {}, {}
        for name, x in flatten(bv, self.groups_).items():
            centred = x - self.means_[name]
            c = centred @ self.components_[name].T
            coefficients[name] = c
            if residual:
                residuals[name] = centred - c @ self.components_[name]
        return coefficients, residuals if residual else None

    def fit_transform(self, bv: BodyVectors, sample_weight=None) -> tuple:
        """fit(bv, sample_weight) then transform(bv)."""
        return self.fit(bv, sample_weight).transform(bv)

    def inverse_transform(self, coefficients: Mapping, residual: Mapping | None = None) -> BodyVectors:
        """Body vectors from coefficients {group: (..., k)} and optional residuals {group: (..., f)}.

        Without residuals the bodies are the projections onto the kept components.
        """
        self._check_fitted()
        arrays = {}
        for g in self.groups_:
            c = self._group_values(coefficients, g.name, self.n_components_[g.name], "coefficients")
            x = self.means_[g.name] + c @ self.components_[g.name]
            if residual is not None:
                x = x + self._group_values(residual, g.name, self.n_features_[g.name], "residual")
            arrays[g.name] = x
        return unflatten(arrays, self.groups_, self.counts_)

    @staticmethod
    def _group_values(values: Mapping, name: str, width: int, what: str) -> np.ndarray:
        """values[name] as (..., width) float64, or ParameterError."""
        if name not in values:
            raise ParameterError(f"PCA {what} lack group {name!r}")
        a = np.asarray(values[name], dtype=np.float64)
        if a.ndim == 0 or a.shape[-1] != width:
            raise ParameterError(f"PCA {what} of group {name!r} have shape {a.shape}, expected (..., {width})")
        return a

    def stack_coefficients(self, coefficients: Mapping) -> np.ndarray:
        """{group: (..., k_g)} -> (..., Σ k_g) in group order, columns named by ``coefficient_names_``."""
        self._check_fitted()
        parts = [
            self._group_values(coefficients, g.name, self.n_components_[g.name], "coefficients")
            for g in self.groups_
        ]
        lead = parts[0].shape[:-1]
        if any(p.shape[:-1] != lead for p in parts):
            raise ParameterError(f"PCA coefficients have different leading shapes {[p.shape for p in parts]}")
        return np.concatenate(parts, axis=-1)

    def unstack_coefficients(self, matrix) -> dict:
        """(..., Σ k_g) -> {group: (..., k_g)}; inverse of :meth:`stack_coefficients`."""
        self._check_fitted()
        matrix = np.asarray(matrix, dtype=np.float64)
        total = len(self.coefficient_names_)
        if matrix.ndim == 0 or matrix.shape[-1] != total:
            raise ParameterError(f"stacked PCA coefficients have shape {matrix.shape}, expected (..., {total})")
        out, start = {}, 0
        for g in self.groups_:
            k = self.n_components_[g.name]
            out[g.name] = matrix[..., start : start + k]
            start += k
        return out

    def summary(self) -> str:
        """One line per group: components kept and the variance they explain."""
        self._check_fitted()
        lines = [f"grouped PCA of {self.n_samples_} bodies (variance {self.variance:g}, cap {self.max_components})"]
        for g in self.groups_:
            name = g.name
            lines.append(
                f"  {name:<16} {self.n_components_[name]:>3} of {self.n_features_[name]:>6} features: "
                f"{100 * self.explained_variance_ratio_[name].sum():6.2f} % of variance "
                f"{self.total_variance_[name]:.4g}"
            )
        return "\n".join(lines)
