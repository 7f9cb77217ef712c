"""What an adopted template inherits from its reference: measuring landmarks and joint placement."""

from __future__ import annotations

import json

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..method.landmarks import GirthLandmark, Landmarks
from ..errors import InputError
from ..types import JointRegressor
from .surface import SurfaceMap

MATCH_TOLERANCE = 0.03  # m: a rig joint this close to where the reference would put a joint is that joint
SURFACE_SUPPORT = 64  # rig vertices per joint that no reference joint matches
REFINE_RIDGE = 0.5e-3**2  # (0.5 mm)^2 of vertex noise, as jointregressor.DEFAULT_RIDGE

__all__ = ["carry_landmarks", "read_joint_map", "match_joints", "carry_regressor", "surface_regressor",
           "refine_regressor"]


def _weighted_set(idx, to_ref: SurfaceMap):
    """A reference vertex set's mean as a weighted mean of rig vertices: (indices (k,), weights (k,))."""
    rows = to_ref.indices[np.asarray(idx, np.int64)].ravel()
    w = to_ref.weights[np.asarray(idx, np.int64)].ravel() / len(idx)
    keep = w > 0
    uniq, inv = np.unique(rows[keep], return_inverse=True)
    acc = np.bincount(inv, weights=w[keep], minlength=len(uniq))
    return uniq, acc / acc.sum()


def carry_landmarks(lm: Landmarks, to_ref: SurfaceMap, from_ref: SurfaceMap, info: dict | None = None) -> Landmarks:
    """The reference's landmarks on the rig's topology.

    to_ref : reference vertices as points on the rig's surface (n_ref -> rig barycentrics);
    from_ref : rig vertices as points on the reference's surface (n_rig -> reference barycentrics).
    Every vertex set becomes the weighted set whose weighted mean is the reference set's mean; a
    region keeps the rig vertices whose reference point lies on a triangle touching it (any corner in
    it). A majority rule instead drops, on a coarse rig (3k vertices), the polygons along a region's
    edge, and the chest's tape then runs into that gap under the arm.
    """
    n_rig = from_ref.target_vertices
    regions = {}
    for name, idx in lm.regions.items():
        member = np.zeros(lm.n_vertices)
        member[idx] = 1.0
        regions[name] = np.nonzero(np.einsum("tk,tk->t", from_ref.weights, member[from_ref.indices]) > 0)[0]
    girths = {}
    for name, g in lm.girths.items():
        sets, weights = {}, {}
        for f in ("from_vertices", "to_vertices", "normal_from", "normal_to", "seed"):
            idx = getattr(g, f)
            if idx.size == 0:
                sets[f] = idx
                continue
            if f in g.weights:  # already weighted: expand each vertex's weight through the map
                rows = to_ref.indices[idx].ravel()
                w = (to_ref.weights[idx] * g.weights[f][:, None]).ravel()
                uniq, inv = np.unique(rows, return_inverse=True)
                acc = np.bincount(inv, weights=w, minlength=len(uniq))
                sets[f], weights[f] = uniq, acc / acc.sum()
            else:
                sets[f], weights[f] = _weighted_set(idx, to_ref)
        girths[name] = GirthLandmark(g.name, g.description, g.region, sets["from_vertices"], sets["to_vertices"],
                                     g.fractions, g.samples, g.pick, sets["normal_from"], sets["normal_to"],
                                     sets["seed"], weights)
    return Landmarks(n_rig, regions, girths, dict(info if info is not None else lm.info))


def read_joint_map(path, rig_names, ref_names) -> dict:
    """A --joint-map file: JSON ``{"rig joint": "reference joint" or null}`` or text lines
    ``rig_joint reference_joint`` (``#`` comments; ``-`` for none). Returns {rig name: ref name or None}.
    Names are joint paths or their leaf names."""
    where = str(path)
    try:
        text = open(path, encoding="utf-8").read()
    except OSError as exc:
        raise InputError(f"{where}: cannot read the joint map ({exc.strerror})") from None
    try:
        pairs = json.loads(text)
        if not isinstance(pairs, dict):
            raise InputError(f"{where}: a JSON joint map must be an object {{rig joint: reference joint}}")
        items = list(pairs.items())
    except json.JSONDecodeError:
        items = []
        for k, line in enumerate(text.splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.split()
            if len(parts) != 2:
                raise InputError(f"{where}:{k}: expected 'rig_joint reference_joint', got {line!r}")
            items.append((parts[0], None if parts[1] == "-" else parts[1]))

    def resolve(name, names, side):
        leaf = {n.rsplit("/", 1)[-1]: n for n in names}
        if name in names or name in leaf:
            return leaf.get(name, name).rsplit("/", 1)[-1]
        shown = ", ".join(sorted(leaf)[:6]) + (", ..." if len(leaf) > 6 else "")
        raise InputError(f"{where}: {side} joint {name!r} is not in the {side}'s skeleton (joints: {shown})")

    out = {}
    for rig_j, ref_j in items:
        r = resolve(str(rig_j), rig_names, "rig")
        out[r] = None if ref_j in (None, "", "-") else resolve(str(ref_j), ref_names, "reference")
    used = [v for v in out.values() if v is not None]
    dup = sorted({v for v in used if used.count(v) > 1})
    if dup:
        raise InputError(f"{where}: reference joint {dup[0]!r} is mapped from more than one rig joint")
    return out


def match_joints(rig_positions, rig_names, ref_positions, ref_names, joint_map=None,
                 tolerance: float = MATCH_TOLERANCE) -> dict:
    """Rig joint index -> reference joint index.

    rig_positions : (m_rig, 3) the rig's bind centres; ref_positions : (m_ref, 3) where the reference's
    regressor puts its joints on the rig's body. Joints named in ``joint_map`` (leaf names, from
    read_joint_map) follow it; the others are paired by an optimal assignment on distance, and kept
    when closer than ``tolerance``.
    """
    rig_leaf = [n.rsplit("/", 1)[-1] for n in rig_names]
    ref_leaf = [n.rsplit("/", 1)[-1] for n in ref_names]
    joint_map = dict(joint_map or {})
    out = {}
    for r, f in joint_map.items():
        if f is not None:
            out[rig_leaf.index(r)] = ref_leaf.index(f)
    free_rig = [i for i, n in enumerate(rig_leaf) if n not in joint_map]
    free_ref = [j for j in range(len(ref_leaf)) if j not in set(out.values())]
    if free_rig and free_ref:
        d = np.linalg.norm(np.asarray(rig_positions)[free_rig][:, None] - np.asarray(ref_positions)[free_ref][None],
                           axis=2)
        rows, cols = linear_sum_assignment(d)
        for a, b in zip(rows, cols):
            if d[a, b] < tolerance:
                out[free_rig[a]] = free_ref[b]
    return dict(sorted(out.items()))


def surface_regressor(points, centre, n_support: int = SURFACE_SUPPORT):
    """An affine combination of the ``n_support`` rig vertices nearest ``centre`` that reproduces it.

    Minimum-norm deviation from the plain mean: w = 1/K + v, sum(v) = 0, X^T w = centre.
    Returns (indices (K,), weights (K,)).
    """
    d = np.linalg.norm(points - centre, axis=1)
    sup = np.argsort(d, kind="stable")[:n_support]
    x = points[sup]
    xc = x - x.mean(axis=0)
    # v = xc a with (xc^T xc) a = centre - mean keeps sum(v) = 0 (xc's columns are centred).
    a = np.linalg.lstsq(xc.T @ xc, centre - x.mean(axis=0), rcond=None)[0]
    return sup, 1.0 / len(sup) + xc @ a


def carry_regressor(ref_regressor: JointRegressor | None, matches: dict, to_ref: SurfaceMap, rig_points,
                    rig_centres) -> JointRegressor:
    """The rig's joint regressor: a matched joint is its reference joint's regressor read through
    ``to_ref`` (so it lands where the reference's would); any other follows from the rig's surface
    (:func:`surface_regressor` about its bind centre)."""
    rows = []
    for j, c in enumerate(np.asarray(rig_centres)):
        f = matches.get(j)
        if f is not None and ref_regressor is not None:
            idx, w = ref_regressor.indices[f], ref_regressor.weights[f]
            r = to_ref.indices[idx].ravel()
            ww = (to_ref.weights[idx] * w[:, None]).ravel()
            uniq, inv = np.unique(r, return_inverse=True)
            rows.append((uniq, np.bincount(inv, weights=ww, minlength=len(uniq))))
        else:
            rows.append(surface_regressor(rig_points, c))
    k = max(len(i) for i, _ in rows)
    indices = np.zeros((len(rows), k), np.int32)
    weights = np.zeros((len(rows), k))
    for j, (i, w) in enumerate(rows):  # pad with zero weights on the row's first vertex
        indices[j, : len(i)], indices[j, len(i):] = i, i[0]
        weights[j, : len(w)] = w
    return JointRegressor(indices, weights)


def refine_regressor(regressor: JointRegressor, matches: dict, from_ref: SurfaceMap, ref_regressor: JointRegressor,
                     bodies, ridge: float = REFINE_RIDGE) -> JointRegressor:
    """Matched joints' rows refitted so that, on example bodies mapped onto the rig, they give what the
    reference's regressor gives on the bodies themselves.

    bodies : (b, n_ref, 3) example bodies in the reference's topology (the sample sets). Read through
    two surface maps, a matched row smooths the body a little; on a coarse rig that costs millimetres
    (2,945 vertices: p95 7.1 mm on held-back bodies before, 2.2 mm after). Each row keeps its support
    and its sum of 1; the change is the minimum-norm one, ridge-damped by ``ridge`` (m^2 of vertex
    noise, as in :mod:`usdbody.method.jointregressor`).
    """
    bodies = np.asarray(bodies, np.float64)
    x_all = from_ref(bodies)  # (b, n_rig, 3)
    y_all = ref_regressor(bodies)  # (b, m_ref, 3)
    lam = 3.0 * len(bodies) * float(ridge)
    weights = regressor.weights.copy()
    for j, f in matches.items():
        keep = weights[j] != 0
        sup, w0 = regressor.indices[j][keep], weights[j][keep]
        x = x_all[:, sup, :]  # (b, K, 3)
        xc = (x - x.mean(axis=1, keepdims=True)).transpose(0, 2, 1).reshape(-1, len(sup))  # (3b, K), rows centred
        r = (y_all[:, f] - np.einsum("k,bkc->bc", w0, x)).reshape(-1)
        v = xc.T @ np.linalg.solve(xc @ xc.T + lam * np.eye(len(xc)), r)  # dual ridge: sum(v) = 0
        weights[j, keep] = w0 + (v - v.mean())
    return JointRegressor(regressor.indices, weights)
