"""Non-rigid refinement: a smooth per-vertex displacement toward the scan, Laplacian-regularised (scipy.sparse)."""

from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.linalg
from scipy.spatial import cKDTree

from .surface import Surface, vertex_normals


def graph_laplacian(n_vertices: int, triangles: np.ndarray) -> scipy.sparse.csr_matrix:
    """Uniform graph Laplacian (n, n): L = I - D^-1 A over the mesh's edges."""
    t = np.asarray(triangles, dtype=np.int64)
    i = np.concatenate([t[:, 0], t[:, 1], t[:, 2], t[:, 1], t[:, 2], t[:, 0]])
    j = np.concatenate([t[:, 1], t[:, 2], t[:, 0], t[:, 0], t[:, 1], t[:, 2]])
    adj = scipy.sparse.coo_matrix((np.ones(len(i)), (i, j)), shape=(n_vertices, n_vertices)).tocsr()
    adj.data[:] = 1.0
    deg = np.asarray(adj.sum(axis=1)).ravel()
    inv = scipy.sparse.diags(1.0 / np.maximum(deg, 1.0))
    return (scipy.sparse.identity(n_vertices, format="csr") - inv @ adj).tocsr()


def refine(points: np.ndarray, triangles: np.ndarray, scan: Surface, scan_rows: np.ndarray, *,
           cutoffs=(0.02, 0.015, 0.01), smoothness: float = 4.0, tangential: float = 0.1,
           normal_agreement: float = 0.5, laplacian=None) -> tuple:
    """Move ``points`` (n, 3) onto the scan by smooth displacements.

    Each pass matches both ways (model vertex -> scan vertex, scan sample -> model vertex) within
    the cutoff and with agreeing normals, takes the normal part of each offset (and a small
    tangential part, so correspondences do not slide), and solves
    ``(W + smoothness * L^T L) d = W r`` per coordinate. Vertices with no match (holes, outliers)
    get weight 0 and follow their neighbours, so holes keep the prior's shape.
    Returns (refined points (n, 3), matched share of model vertices, matched share of scan samples).
    """
    pts = np.asarray(points, dtype=np.float64).copy()
    n = len(pts)
    lap = graph_laplacian(n, triangles) if laplacian is None else laplacian
    ltl = (lap.T @ lap).tocsc()
    share_model = share_scan = 0.0
    for cutoff in cutoffs:
        nrm = vertex_normals(pts, triangles)
        acc = np.zeros((n, 3))
        wsum = np.zeros(n)
        d, j = scan.tree.query(pts, distance_upper_bound=cutoff)
        ok = np.isfinite(d)
        jc = np.minimum(j, len(scan.points) - 1)
        ok &= np.einsum("ij,ij->i", nrm, scan.normals[jc]) > normal_agreement
        v1 = np.flatnonzero(ok)
        off = scan.points[jc[ok]] - pts[v1]
        sn = scan.normals[jc[ok]]
        share_model = ok.mean()
        tree = cKDTree(pts)
        d2, k2 = tree.query(scan.points[scan_rows], distance_upper_bound=cutoff)
        ok2 = np.isfinite(d2)
        k2c = np.minimum(k2, n - 1)
        ok2 &= np.einsum("ij,ij->i", nrm[k2c], scan.normals[scan_rows]) > normal_agreement
        share_scan = ok2.mean()
        v2 = k2c[ok2]
        off2 = scan.points[scan_rows[ok2]] - pts[v2]
        sn2 = nrm[v2]
        for v, o, nn, wt in ((v1, off, sn, 1.0), (v2, off2, sn2, len(v1) / max(len(v2), 1))):
            along = np.einsum("ij,ij->i", o, nn)[:, None] * nn
            target = along + tangential * (o - along)
            np.add.at(acc, v, wt * target)
            np.add.at(wsum, v, wt)
        has = wsum > 0
        r = np.zeros((n, 3))
        r[has] = acc[has] / wsum[has, None]
        w = np.where(has, np.minimum(wsum, 4.0), 0.0)
        system = (scipy.sparse.diags(w) + smoothness * ltl + 1e-8 * scipy.sparse.identity(n)).tocsc()
        solve = scipy.sparse.linalg.factorized(system)
        rhs = w[:, None] * r
        disp = np.stack([solve(rhs[:, c]) for c in range(3)], axis=1)
        pts = pts + disp
    return pts, float(share_model), float(share_scan)
