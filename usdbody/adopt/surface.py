"""Surface maps between two topologies: each target vertex as a barycentric point on a source triangle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..errors import TopologyError

N_CANDIDATES = 24  # triangles (by centroid) searched per query point


def triangulate(counts, indices) -> np.ndarray:
    """Fan-triangulate polygons: counts (f,) sizes, indices (sum(counts),) -> (t, 3) int64 vertex ids."""
    counts = np.asarray(counts, np.int64)
    indices = np.asarray(indices, np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tris = []
    for k in range(1, int(counts.max(initial=0)) - 1):  # fan corner k of every polygon with > k + 1 corners
        sel = counts > k + 1
        s = starts[sel]
        tris.append(np.stack([indices[s], indices[s + k], indices[s + k + 1]], axis=1))
    if not tris:
        raise TopologyError("the mesh has no polygon with 3 or more corners")
    return np.concatenate(tris)


def _closest_on_triangles(p, a, b, c):
    """Closest points on triangles (Ericson, Real-Time Collision Detection 5.1.5), vectorised.

    p, a, b, c : (n, 3). Returns barycentric (n, 3) of the closest point of triangle abc to p.
    """
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    n = len(p)
    out = np.empty((n, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v, w = vb / denom, vc / denom
        out[:] = np.stack([1 - v - w, v, w], 1)  # interior
        # Edges, then vertices, override in the order Ericson tests them (later rules win here,
        # so vertices come last).
        t = d1 / (d1 - d3)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        out[m] = np.stack([1 - t[m], t[m], np.zeros(m.sum())], 1)
        t = d2 / (d2 - d6)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        out[m] = np.stack([1 - t[m], np.zeros(m.sum()), t[m]], 1)
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        out[m] = np.stack([np.zeros(m.sum()), 1 - t[m], t[m]], 1)
    m = (d1 <= 0) & (d2 <= 0)
    out[m] = (1, 0, 0)
    m = (d3 >= 0) & (d4 <= d3)
    out[m] = (0, 1, 0)
    m = (d6 >= 0) & (d5 <= d6)
    out[m] = (0, 0, 1)
    bad = ~np.isfinite(out).all(axis=1)  # degenerate triangle: its nearest corner
    if bad.any():
        corners = np.stack([a[bad], b[bad], c[bad]], 1)
        k = np.argmin(np.linalg.norm(corners - p[bad, None], axis=2), axis=1)
        out[bad] = np.eye(3)[k]
    return out


def closest_points(points, triangles, queries, n_candidates: int = N_CANDIDATES):
    """Closest point on a triangle mesh for each query.

    points : (n, 3) mesh vertices; triangles : (t, 3) int; queries : (q, 3).
    Returns (vertex_ids (q, 3) int64, barycentric (q, 3) float64, distance (q,) float64).
    Candidates are the ``n_candidates`` triangles with the nearest centroids (exact for the
    evenly meshed bodies this is used on; deterministic).
    """
    points = np.asarray(points, np.float64)
    queries = np.asarray(queries, np.float64)
    tris = np.asarray(triangles, np.int64)
    tree = cKDTree(points[tris].mean(axis=1))
    k = min(int(n_candidates), len(tris))
    _, cand = tree.query(queries, k=k)
    cand = cand.reshape(len(queries), k)
    best_d = np.full(len(queries), np.inf)
    best_t = np.zeros(len(queries), np.int64)
    best_b = np.zeros((len(queries), 3))
    for j in range(k):
        t = tris[cand[:, j]]
        bary = _closest_on_triangles(queries, points[t[:, 0]], points[t[:, 1]], points[t[:, 2]])
        q = np.einsum("ik,ikc->ic", bary, points[t])
        d = np.linalg.norm(q - queries, axis=1)
        better = d < best_d - 1e-15
        best_d[better], best_t[better], best_b[better] = d[better], cand[better, j], bary[better]
    return tris[best_t], best_b, best_d


@dataclass(frozen=True, eq=False)
class SurfaceMap:
    """Points of a target topology as barycentric points on a source topology's triangles.

    indices : (n_target, 3) int64 source vertex ids; weights : (n_target, 3) float64, rows sum to 1.
    ``source_vertices`` is the source's vertex count (for checks).
    """

    indices: np.ndarray
    weights: np.ndarray
    source_vertices: int

    def __post_init__(self):
        idx = np.ascontiguousarray(self.indices, np.int64)
        w = np.ascontiguousarray(self.weights, np.float64)
        if idx.ndim != 2 or idx.shape != w.shape:
            raise TopologyError(f"surface map: indices {idx.shape} and weights {w.shape} must be equal (n, k)")
        if idx.size and (idx.min() < 0 or idx.max() >= int(self.source_vertices)):
            raise TopologyError(f"surface map refers to vertices outside 0..{int(self.source_vertices) - 1}")
        if not np.isfinite(w).all() or not np.allclose(w.sum(axis=1), 1.0, atol=1e-6):
            raise TopologyError("surface map: weights must be finite with rows summing to 1")
        object.__setattr__(self, "indices", idx)
        object.__setattr__(self, "weights", w)

    @property
    def target_vertices(self) -> int:
        return len(self.indices)

    @classmethod
    def project(cls, source_points, source_triangles, target_points) -> "SurfaceMap":
        """Each target point's closest point on the source surface."""
        idx, bary, _ = closest_points(source_points, source_triangles, target_points)
        return cls(idx, bary, len(source_points))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """points : (..., n_source, 3) -> (..., n_target, 3)"""
        p = np.asarray(points, np.float64)
        if p.shape[-2] != self.source_vertices:
            raise TopologyError(f"surface map: points have {p.shape[-2]} vertices, the map's source has "
                                f"{self.source_vertices}")
        return np.einsum("tk,...tkc->...tc", self.weights, p[..., self.indices, :])

    def matrix(self):
        """The map as a scipy.sparse CSR matrix (n_target, n_source)."""
        import scipy.sparse

        rows = np.repeat(np.arange(self.target_vertices), self.indices.shape[1])
        return scipy.sparse.csr_matrix((self.weights.ravel(), (rows, self.indices.ravel())),
                                       shape=(self.target_vertices, self.source_vertices))
