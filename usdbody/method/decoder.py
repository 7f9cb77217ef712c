"""One body decoded for many coefficient vectors: the PCA decode and the skinning folded into one linear map.

A fitted :class:`~usdbody.method.pca.GroupedPCA` decodes coefficients ``c`` (K,) into body vectors,
and the template's linear skeleton model (:mod:`usdbody.method.skeletonmodel`) turns those into
points, ``p = b0 + A [T; s] + D``. Every step is linear in ``c``, so a change of coefficients
``dc`` moves the points by ``dc @ M`` and the joint centres by ``dc @ N``, with M and N built
once per (PCA, template). The modifier decodes the same person for every variant and every
``--exact`` step, so it pays for M once and then one matrix-vector product per decode instead
of a PCA decode plus a skinning.

M is kept in blocks, one per PCA group and coordinate that the group moves: a displacement-x
component never moves y or z, a translation-x component only x, while a scale component moves
all three (it scales along the joint's own axes). The displacement blocks are the PCA's own
component arrays, not copies.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from .bodyvector import _model
from ..types import Template


@dataclass(frozen=True, eq=False)
class PointMaps:
    """How each stacked PCA coefficient moves a template's points and joints.

    blocks : tuple of (c, rows (r,) int64, change (r, n) float64): coordinate c of every vertex
        (mesh space) moves by ``dc[rows] @ change``; one block per PCA group and coordinate it moves
    joints : (K, m, 3) float64, joint-centre change per unit coefficient (skeleton space)
    """

    blocks: tuple
    joints: np.ndarray
    _per_unit: dict = field(default_factory=dict, repr=False)

    def _point_changes(self, dcs, n: int) -> np.ndarray:
        """(q, 3, n) point change of each row of dcs (q, K), coordinate-major (each block adds a
        contiguous row). Each block is read from memory once for all q rows: the blocks are about
        17 MB for a 13k-vertex template."""
        change = np.zeros((len(dcs), 3, n))
        for c, rows, block in self.blocks:
            for q, dc in enumerate(dcs):
                change[q, c] += dc[rows] @ block
        return change

    def moved(self, points: np.ndarray, joints: np.ndarray, dc: np.ndarray) -> tuple:
        """(points (n, 3), joints (m, 3)) moved by the coefficient change dc (K,)."""
        change = self._point_changes([dc], points.shape[0])[0]
        return points + change.T, joints + np.tensordot(dc, self.joints, axes=1)

    def changes(self, dcs: np.ndarray) -> list:
        """[(points (n, 3), joints (m, 3))] moved from zero by each row of dcs (q, K): as ``moved``
        row by row, bit for bit, with each block read once for all rows."""
        n = self.blocks[0][2].shape[1] if self.blocks else 0
        change = self._point_changes(dcs, n)
        return [(0.0 + change[q].T, np.zeros(self.joints.shape[1:]) + np.tensordot(dc, self.joints, axes=1))
                for q, dc in enumerate(dcs)]

    def per_unit(self, slopes: np.ndarray) -> np.ndarray:
        """(p, n, 3) read-only point change per unit of each column of slopes (K, p), cached by
        value (every modify of one model writes the same blend shapes)."""
        slopes = np.ascontiguousarray(slopes, dtype=np.float64)
        key = (slopes.shape, slopes.tobytes())
        hit = self._per_unit.get(key)
        if hit is None:
            if len(self._per_unit) > 8:
                self._per_unit.clear()
            hit = np.stack([p for p, _ in self.changes(slopes.T)])
            hit.flags.writeable = False
            self._per_unit[key] = hit
        return hit


def _axis_parts(pca, group) -> dict:
    """{axis a: (k, count)}: the group's k components as values of axis a of its body-vector part."""
    comps = pca.components_[group.name]  # (k, f)
    if group.axis is not None:
        return {group.axis: comps}
    per = comps.reshape(comps.shape[0], int(pca.counts_[group.component]), 3)
    return {a: per[:, :, a] for a in range(3)}


def _skeleton_space_changes(model, pca, group) -> dict:
    """{coordinate c: (k, n)}: how the group's k components move coordinate c of every vertex in
    skeleton space (coordinates they leave alone are absent)."""
    parts = _axis_parts(pca, group)
    if group.component == "displacements":
        return parts
    k = next(iter(parts.values())).shape[0]
    gathered = {(i, a): np.take(p, model.idx[:, i], axis=1) for i in range(model.k_inf) for a, p in parts.items()}
    if group.component == "translations":  # a translation moves its own coordinate: sum_i w_vi T_{j_vi}
        out = {}
        for a in parts:
            out[a] = np.zeros((k, model.n))
            for i in range(model.k_inf):
                out[a] += model.w[:, i] * gathered[i, a]
        return out
    out = {}  # a scale along joint axis a moves a vertex along that axis: g[i, a, v, c]
    for c in range(3):
        acc = np.zeros((k, model.n))
        for (i, a), values in gathered.items():
            acc += model.g[i, a, :, c] * values
        out[c] = acc
    return out


def build_point_maps(pca, template: Template) -> PointMaps:
    """The :class:`PointMaps` of a fitted GroupedPCA on its template (K coefficients, n vertices)."""
    model = _model(template, None)
    g = template.geom_bind_transform
    # Points leave skeleton space through the inverse geomBindTransform; a change of points
    # needs only its linear part, which mixes the coordinates.
    back = None if np.array_equal(g, np.eye(4)) else np.linalg.inv(g[:3, :3])
    blocks, joints, start = [], [], 0
    for group in pca.groups_:
        k = pca.n_components_[group.name]
        rows = np.arange(start, start + k)
        start += k
        changes = _skeleton_space_changes(model, pca, group)
        if back is not None:
            changes = {c: sum(v * back[a, c] for a, v in changes.items()) for c in range(3)}
        for c in sorted(changes):
            blocks.append((c, rows, np.ascontiguousarray(changes[c], dtype=np.float64)))
        moves = np.zeros((k, model.m, 3))
        if group.component == "translations":
            for a, p in _axis_parts(pca, group).items():
                moves[:, :, a] = p
        joints.append(moves)
    return PointMaps(tuple(blocks), np.concatenate(joints))


class ParameterSteps:
    """One body's points and joints as a function of its parameter change dx (p,).

    Every change model of :class:`~usdbody.method.model.BodyShapeModel` (the paper's regression,
    the person model, the pairs' change) moves a given body's coefficients linearly in dx, by
    ``S dx`` with S (K, p) fixed for that body. The points then move by ``dx @ (S^T M)``: p
    precomputed (n, 3) arrays, so each decode costs p multiply-adds instead of the full map's
    products. A change model that fails the linearity check keeps the full map.

    delta : function dx (p,) -> (K,) coefficient change ; maps : PointMaps ;
    points (n, 3), joints (m, 3) : the body itself (dx = 0).
    """

    def __init__(self, maps: PointMaps, delta, n_params: int, points: np.ndarray, joints: np.ndarray):
        self.maps, self.delta, self.points, self.joints = maps, delta, points, joints
        slopes = np.array([delta(e) for e in np.eye(n_params)])  # (p, K): S^T
        probe = np.linspace(1.5, -0.75, n_params)  # never a unit vector, even for one parameter
        want = delta(probe)
        linear = np.allclose(probe @ slopes, want, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(want).max())))
        self.steps = None
        if linear:
            self.steps = maps.changes(slopes)  # per unit of each parameter

    def at(self, dx: np.ndarray) -> tuple:
        """(points (n, 3), joints (m, 3)) of the body moved by the parameter change dx (p,)."""
        if self.steps is None:
            return self.maps.moved(self.points, self.joints, self.delta(dx))
        points, joints = self.points.copy(), self.joints.copy()
        for d, (p, j) in zip(np.asarray(dx, dtype=np.float64).tolist(), self.steps):
            if d:
                points += d * p
                joints += d * j
        return points, joints


_CACHE: "weakref.WeakKeyDictionary[Template, dict]" = weakref.WeakKeyDictionary()


def point_maps(pca, template: Template) -> PointMaps:
    """The cached :class:`PointMaps` of (pca, template): built once per process and pair (a batch
    worker modifies many bodies with one model)."""
    per = _CACHE.setdefault(template, {})
    hit = per.get(id(pca))
    if hit is None or hit[0] is not pca:
        if len(per) > 8:
            per.clear()
        hit = per[id(pca)] = (pca, build_point_maps(pca, template))  # pca kept alive: its id stays its
    return hit[1]
