"""Body vectors B = (J, D): a body's skeleton component and displacement component (paper §2).

The skeleton component ``J`` holds, for every joint ``j``, a world-space translation
``T_j`` and a scale ``s_j`` along the joint's own bind axes (rotation excluded). The
template skinned with J is (method notes, "A linear skeleton component")::

    p'_v = sum_j w_vj * ( R_j diag(s_j) R_j^T (p_v - c_j) + c_j + T_j )

with ``p_v`` the template's rest points, ``c_j`` the bind joint centres, ``R_j`` the
bind rotation (columns = the joint's axes, i.e. the rows 0..2 of the USD bind matrix)
and ``w_vj`` the linear-blend skin weights. It is linear in ``(T, s)``:
``p' = b0 + A [T; s]`` with ``b0_v = sum_j w_vj c_j`` and a fixed sparse design matrix
``A`` (3n x 6m), so fitting J to a body is linear algebra; ``A``'s products and its normal
matrices (:mod:`usdbody.method.skeletonmodel`) are cached per template. The displacement component
``D = q - p'(J)`` makes :func:`reconstruct` exact.

Where the joints go. With a joint regressor on the template (see
:mod:`usdbody.method.jointregressor`), ``T_j = regressor(q)_j - c_j``, so the joints of a
decomposed body are where the rig's placement rules would put them, and only the
scales are fitted through the skinning (3m unknowns, T fixed). Without a regressor,
``(T, s)`` are fitted together (6m unknowns); those translations follow the skin each
joint carries rather than the joint centre (worst joints ~60 mm off on MakeHuman).

All fits carry a small ridge toward ``s = 1`` and (full fit) toward ``T = delta``, the
body's mean vertex offset from the template, so that they stay determined; pulling T
toward delta rather than 0 keeps the fit exactly translation-equivariant.

Joints that no vertex depends on (zero total skin weight) do not affect the skin, so
the fit cannot see them. They take their values from a neighbour, the *donor*: the
nearest ancestor that carries skin weight, or, for joints with no such ancestor (an
unweighted root), the first weighted joint of their subtree in joint order. The donor
gives its scale always, and its translation when the template has no regressor (with
a regressor, T comes from the regressor for every joint).

Geometry is handled in skeleton space (``points @ geomBindTransform``); D is a
skeleton-space vector (the same as mesh space for an identity geomBindTransform).
"""

from __future__ import annotations

import weakref

import numpy as np

from ..errors import InputError, TopologyError, UsdFormatError
from .jointregressor import attach_regressor  # noqa: F401  (re-exported: the importer uses it)
from .skeletonmodel import LinearSkeletonModel
from .skinning import local_from_world, weighted_joints
from ..types import BodyVectors, Rig, Template

DEFAULT_RIDGE = 1e-6
"""Ridge weight (m^2 per unknown): about the pull of a single vertex 1 mm from its joint
per unit of scale, negligible for any joint that carries skin, decisive for one that
carries almost none."""

__all__ = [
    "decompose",
    "reconstruct",
    "skeleton_points",
    "fit_scales",
    "joint_positions",
    "rig_body",
    "rebind",
    "attach_regressor",
    "bind_axes",
    "weighted_joints",
    "DEFAULT_RIDGE",
]


# --------------------------------------------------------------------------- checks


def _check_template(template: Template) -> None:
    """Raise UsdFormatError if the template cannot carry a skeleton component."""
    m = template.n_joints
    idx, w = template.joint_indices, template.joint_weights
    name = template.name
    if m == 0:
        raise UsdFormatError(f"template {name!r} has no joints")
    if idx.ndim != 2 or idx.shape[0] != template.n_vertices or idx.shape[1] == 0 or w.shape != idx.shape:
        raise UsdFormatError(
            f"template {name!r} has no skin weights: joint_indices {idx.shape}, joint_weights {w.shape}"
            f" for {template.n_vertices} vertices"
        )
    if not np.isfinite(w).all():
        raise UsdFormatError(f"template {name!r} has non-finite skin weights")
    if idx.min() < 0 or idx.max() >= m:
        raise UsdFormatError(f"template {name!r} has joint indices outside 0..{m - 1}")
    if not np.any(w != 0):
        raise UsdFormatError(f"template {name!r} has no skin weights (every weight is zero)")
    sums = w.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > 1e-4)
    if bad.size:
        raise UsdFormatError(
            f"template {name!r}: skin weights of {bad.size} vertices do not sum to 1"
            f" (vertex {bad[0]} sums to {sums[bad[0]]:.6g})"
        )


def _check_points(template: Template, points, what: str = "body") -> np.ndarray:
    """Validate body points. Returns (..., n, 3) float64 (one or two leading dims)."""
    q = np.asarray(points, dtype=np.float64)
    n = template.n_vertices
    if q.ndim not in (2, 3) or q.shape[-1] != 3:
        raise TopologyError(f"{what} points must have shape (n, 3) or (b, n, 3), got {q.shape}")
    if q.shape[-2] != n:
        raise TopologyError(
            f"{what} has {q.shape[-2]} vertices but template {template.name!r} has {n}:"
            " bodies must be in correspondence with the template (same vertices, same order)"
        )
    if not np.isfinite(q).all():  # one flat pass; the per-vertex form only to name the culprit
        finite = np.isfinite(q).all(axis=-1)
        bad = np.argwhere(~finite)
        where = f"vertex {bad[0][-1]}" + (f" of body {bad[0][0]}" if q.ndim == 3 else "")
        raise InputError(f"{what} points contain {len(bad)} non-finite (NaN/inf) vertices, first at {where}")
    return q


# --------------------------------------------------------------------------- geometry


def bind_axes(rig: Rig) -> np.ndarray:
    """Orthonormal joint axes of the bind pose.

    Returns axes : (m, 3, 3) float64; ``axes[j, k]`` is joint j's k-th axis (a row), the
    nearest rotation (polar decomposition) to the rows 0..2 of ``bind_transforms[j]``,
    so any scale or shear in the bind matrices is ignored.
    """
    hit = _AXES.get(rig)
    if hit is not None:
        return hit
    b = rig.bind_transforms[:, :3, :3]
    u, _, vt = np.linalg.svd(b)
    r = u @ vt
    # A reflection cannot be a joint frame; flip the last singular direction instead.
    flip = np.linalg.det(r) < 0
    if flip.any():
        u = u.copy()
        u[flip, :, -1] *= -1
        r = u @ vt
    r.setflags(write=False)
    _AXES[rig] = r  # a Rig is frozen; every variant of a body rebinds with its rig's axes
    return r


_AXES: "weakref.WeakKeyDictionary[Rig, np.ndarray]" = weakref.WeakKeyDictionary()


def _to_skel(template: Template, points: np.ndarray) -> np.ndarray:
    """(..., n, 3) mesh-space points -> skeleton space (``p @ G[:3,:3] + G[3,:3]``)."""
    g = template.geom_bind_transform
    if np.array_equal(g, np.eye(4)):
        return points
    return points @ g[:3, :3] + g[3, :3]


def _from_skel(template: Template, points: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_to_skel`."""
    g = template.geom_bind_transform
    if np.array_equal(g, np.eye(4)):
        return points
    return (points - g[3, :3]) @ np.linalg.inv(g[:3, :3])


def _donors(parents: np.ndarray, supported: np.ndarray) -> np.ndarray:
    """Donor joint per joint (itself if supported). See the module docstring for the rule.

    parents : (m,) int ; supported : (m,) bool. Returns (m,) int64.
    """
    m = len(parents)
    donor = np.arange(m)
    for j in range(m):  # parents precede children: the ancestor's donor is already final
        if not supported[j]:
            p = parents[j]
            donor[j] = donor[p] if p >= 0 and supported[donor[p]] else -1
    for j in np.flatnonzero(donor < 0):
        # No weighted ancestor: first weighted joint of the subtree, in joint order.
        inside = np.zeros(m, bool)
        inside[j] = True
        for k in range(j + 1, m):
            inside[k] = parents[k] >= 0 and inside[parents[k]]
        cands = np.flatnonzero(inside & supported)
        donor[j] = cands[0] if cands.size else np.flatnonzero(supported)[0]
    return donor


# --------------------------------------------------------------------------- the linear model


class _Model(LinearSkeletonModel):
    """A template's :class:`LinearSkeletonModel` (skeleton space, dense regressor), with the
    joints the skin cannot see and their donors (module docstring)."""

    def __init__(self, template: Template, ridge: float):
        _check_template(template)
        rig = template.rig
        n, m = template.n_vertices, template.n_joints
        regressor = None
        reg = template.joint_regressor
        if reg is not None:
            if reg.indices.shape[0] != m or (reg.indices.size and (reg.indices.min() < 0 or reg.indices.max() >= n)):
                raise UsdFormatError(
                    f"template {template.name!r}: joint regressor has {reg.indices.shape[0]} joints"
                    f" (vertices {reg.indices.min(initial=0)}..{reg.indices.max(initial=0)}) for {m} joints"
                    f" and {n} vertices"
                )
            # Dense (m, n): a batch of bodies costs one matrix product.
            regressor = np.zeros((m, n))
            rows = np.repeat(np.arange(m), reg.indices.shape[1])
            np.add.at(regressor, (rows, reg.indices.ravel().astype(np.int64)), reg.weights.ravel())
        super().__init__(rig.bind_positions.copy(), bind_axes(rig), _to_skel(template, template.points),
                         template.joint_indices, template.joint_weights, ridge, regressor)
        self.supported = weighted_joints(template)
        self.donor = _donors(rig.parents, self.supported)


_CACHE: "weakref.WeakKeyDictionary[Template, dict]" = weakref.WeakKeyDictionary()


def _model(template: Template, ridge: float | None = DEFAULT_RIDGE) -> _Model:
    """The cached :class:`_Model` of a template (keyed by the template object and ridge).

    ``ridge=None`` accepts any cached model (for skinning only, which ignores the ridge).
    """
    per = _CACHE.setdefault(template, {})
    if ridge is None:
        if per:
            return next(iter(per.values()))
        ridge = DEFAULT_RIDGE
    key = float(ridge)
    if key not in per:
        per[key] = _Model(template, key)
    return per[key]


# --------------------------------------------------------------------------- public API


def decompose(template: Template, points, ridge: float = DEFAULT_RIDGE) -> BodyVectors:
    """Split bodies into skeleton component J = (T, s) and displacement component D.

    template : Template with skin weights (optionally a joint regressor)
    points : (n, 3) or (b, n, 3) float64
        bodies in correspondence with the template, mesh space, metres.
    ridge : float
        weight of the pull toward s = 1, T = 0.

    Returns BodyVectors with translations (..., m, 3), scales (..., m, 3) and
    displacements (..., n, 3), leading axis as in ``points``.

    With a regressor: ``T = regressor(q) - c`` and ``s`` minimises
    ``|A_s s - (q - b0 - A_T T)|^2 + ridge |s - 1|^2``; without one, ``(T, s)`` minimise
    ``|A [T; s] - (q - b0)|^2 + ridge (|T - delta|^2 + |s - 1|^2)`` with
    ``delta = mean_v(q_v - p_v)``. Unweighted joints then take
    their donor's values (module docstring). Finally ``D = q - skeleton_points(T, s)``.
    """
    model = _model(template, ridge)
    q = _check_points(template, points)
    single = q.ndim == 2
    qs = _to_skel(template, q.reshape(-1, model.n, 3))  # (b, n, 3)
    b, m = qs.shape[0], model.m
    if model.regressor is not None:
        t = model.joints(qs) - model.centres  # (b, m, 3)
        s = _fit_scales(model, qs, t)
    else:
        # Fit relative to the mean offset so that the ridge on T does not break translation
        # equivariance: with rows of w summing to 1, skin(T + delta, s) = skin(T, s) + delta.
        delta = (qs - model.rest).mean(axis=1)  # (b, 3)
        r = qs - delta[:, None, :] - model.b0  # (b, n, 3)
        rhs = np.concatenate([model.at_r(r).reshape(b, -1), model.as_r(r).reshape(b, -1)], axis=1)  # (b, 6m)
        rhs[:, 3 * m :] += model.ridge
        x = np.linalg.solve(model.normal_full, rhs.T).T  # (b, 6m)
        t = x[:, : 3 * m].reshape(b, m, 3) + delta[:, None, :]
        s = x[:, 3 * m :].reshape(b, m, 3)
    # Unweighted joints: the fit cannot see them; copy the donor's values.
    s = s[:, model.donor]
    if model.regressor is None:
        t = t[:, model.donor]
    d = qs - model.skin(t, s)
    if single:
        t, s, d = t[0], s[0], d[0]
    return BodyVectors(translations=t, scales=s, displacements=d)


def _fit_scales(model: _Model, qs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Least-squares scales with translations fixed.

    qs : (b, n, 3) skeleton-space bodies ; t : (b, m, 3). Returns s : (b, m, 3).
    Minimises ``|A_s s - (q - b0 - A_T T)|^2 + ridge |s - 1|^2`` (normal equations with the
    cached ``A_s^T A_s + ridge I``).
    """
    b, m = qs.shape[0], model.m
    r = qs - model.b0 - model.skin_t(t)  # (b, n, 3)
    rhs = model.as_r(r).reshape(b, -1) + model.ridge  # (b, 3m); ridge * 1 pulls toward s = 1
    return np.linalg.solve(model.normal_s, rhs.T).T.reshape(b, m, 3)


def fit_scales(template: Template, points, translations, ridge: float = DEFAULT_RIDGE) -> np.ndarray:
    """The scale half of the skeleton component for given translations (no donor rule).

    points : (n, 3) or (b, n, 3) float64, mesh space
    translations : (m, 3) or (b, m, 3) float64, skeleton space
    Returns scales : (m, 3) or (b, m, 3); unweighted joints get exactly 1 (the ridge).
    """
    model = _model(template, ridge)
    q = _check_points(template, points)
    single = q.ndim == 2
    qs = _to_skel(template, q.reshape(-1, model.n, 3))
    t = np.asarray(translations, dtype=np.float64).reshape(-1, model.m, 3)
    if t.shape[0] != qs.shape[0]:
        raise InputError(f"{t.shape[0]} translation sets for {qs.shape[0]} bodies")
    s = _fit_scales(model, qs, t)
    return s[0] if single else s


def skeleton_points(template: Template, translations, scales) -> np.ndarray:
    """The template skinned with J (no displacement), in mesh space.

    translations, scales : (m, 3) or (b, m, 3) float64
    Returns (n, 3) or (b, n, 3) float64.
    """
    model = _model(template, None)
    t = np.asarray(translations, dtype=np.float64)
    s = np.asarray(scales, dtype=np.float64)
    m = model.m
    if t.shape[-2:] != (m, 3) or s.shape != t.shape or t.ndim not in (2, 3):
        raise InputError(f"translations {t.shape} and scales {s.shape} must both be (m, 3) or (b, m, 3), m = {m}")
    single = t.ndim == 2
    p = _from_skel(template, model.skin(t.reshape(-1, m, 3), s.reshape(-1, m, 3)))
    return p[0] if single else p


def reconstruct(template: Template, bv: BodyVectors) -> np.ndarray:
    """Bodies back from their body vectors: ``skeleton_points(T, s) + D`` (mesh space).

    bv : BodyVectors with translations/scales (..., m, 3), displacements (..., n, 3)
    Returns (n, 3) or (b, n, 3) float64.
    """
    model = _model(template, None)
    t, s, d = bv.translations, bv.scales, bv.displacements
    if d.shape[-2:] != (model.n, 3) or d.shape[:-2] != t.shape[:-2]:
        raise TopologyError(
            f"displacements {d.shape} do not match template {template.name!r} ({model.n} vertices)"
            f" and translations {t.shape}"
        )
    single = t.ndim == 2
    skel = model.skin(t.reshape(-1, model.m, 3), s.reshape(-1, model.m, 3)) + d.reshape(-1, model.n, 3)
    p = _from_skel(template, skel)
    return p[0] if single else p


def joint_positions(template: Template, bv: BodyVectors) -> np.ndarray:
    """Joint centres of decomposed bodies, ``c_j + T_j`` (skeleton space).

    Returns (..., m, 3) float64 (leading axes as ``bv.translations``).
    """
    return template.rig.bind_positions + bv.translations


def rebind(template: Template, points, joints, name: str | None = None) -> Template:
    """Re-attach the skin to a new rest skeleton (paper, Appendix A).

    template : Template
    points : (n, 3) float64
        the new body in the dress pose (mesh space), in correspondence with the template.
    joints : (m, 3) float64
        new joint centres, skeleton space.
    name : str or None
        SkelRoot name of the result (default: the template's).

    Returns a Template whose bind transforms ``D_i`` keep the template's orientations
    (orthonormalised, no scale) with translation ``joints``; rest transforms are their
    parent-local form, so the skeleton at rest is the dress pose and skinning
    ``p = sum_i w_i M_i D_i^-1 p_d`` with ``M_i = D_i`` reproduces ``p_d = points``.
    Faces, UVs, skin weights, geomBindTransform and the joint regressor carry over.
    """
    q = _check_points(template, points, "rebind")
    if q.ndim != 2:
        raise TopologyError(f"rebind takes one body, got points of shape {q.shape}")
    c = np.asarray(joints, dtype=np.float64)
    m = template.n_joints
    if c.shape != (m, 3):
        raise InputError(f"joints must have shape ({m}, 3), got {c.shape}")
    if not np.isfinite(c).all():
        raise InputError("joint positions contain NaN/inf")
    bind = np.zeros((m, 4, 4))
    bind[:, :3, :3] = bind_axes(template.rig)
    bind[:, 3, :3] = c
    bind[:, 3, 3] = 1.0
    rest = local_from_world(bind, template.rig.parents)
    rig = Rig(
        joint_paths=template.rig.joint_paths,
        parents=template.rig.parents,
        bind_transforms=bind,
        rest_transforms=rest,
    )
    return template.replace(points=q, rig=rig, name=name or template.name)


def rig_body(template: Template, points, name: str | None = None, ridge: float = DEFAULT_RIDGE) -> Template:
    """Turn a body in correspondence into an animatable rig like the template.

    points : (n, 3) float64, mesh space.
    Returns ``rebind(template, points, joint_positions(template, decompose(template, points)))``:
    the body's own points, the template's joint orientations at the fitted joint
    centres, the template's skin weights.
    """
    bv = decompose(template, points, ridge)
    if bv.translations.ndim != 2:
        raise TopologyError(f"rig_body takes one body, got points of shape {np.shape(points)}")
    return rebind(template, points, joint_positions(template, bv), name=name)
