"""Scan surfaces: vertex normals, area-weighted samples, closest points and point-to-surface distances."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class Surface:
    """A triangle mesh with a KD-tree on its vertices.

    points : (n, 3) float64 ; triangles : (f, 3) int64
    """

    def __init__(self, points: np.ndarray, triangles: np.ndarray):
        import trimesh

        self.points = np.asarray(points, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int64)
        mesh = trimesh.Trimesh(self.points, self.triangles, process=False, validate=False)
        normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
        # Scans come with either winding: point the normals away from the vertical axis through the centroid.
        centre = self.points.mean(axis=0)
        radial = self.points - centre
        radial[:, 1] = 0.0
        if np.sum(np.einsum("ij,ij->i", normals, radial)) < 0:
            normals = -normals
        self.normals = normals
        self.face_areas = np.asarray(mesh.area_faces, dtype=np.float64)
        self.area = float(self.face_areas.sum())
        self.tree = cKDTree(self.points)
        self._mesh = mesh

    def samples(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """Indices (count,) of vertices drawn evenly over the surface (by area around each vertex)."""
        weight = np.zeros(len(self.points))
        np.add.at(weight, self.triangles.ravel(), np.repeat(self.face_areas / 3.0, 3))
        used = np.flatnonzero(weight > 0)
        count = min(int(count), len(used))
        p = weight[used] / weight[used].sum()
        return np.sort(rng.choice(used, size=count, replace=False, p=p))

    def closest_points(self, queries: np.ndarray, k: int = 8) -> np.ndarray:
        """Closest surface points (q, 3), searched among the faces of the k nearest vertices."""
        from trimesh.triangles import closest_point

        queries = np.asarray(queries, dtype=np.float64)
        _, near = self.tree.query(queries, k=min(k, len(self.points)))
        near = near.reshape(len(queries), -1)
        cand = self._mesh.vertex_faces[near].reshape(len(queries), -1)  # -1 padded
        best = self.points[near[:, 0]].copy()
        best_d = np.linalg.norm(queries - best, axis=1)
        for col in range(cand.shape[1]):
            f = cand[:, col]
            ok = np.flatnonzero(f >= 0)
            if not ok.size:
                continue
            cp = closest_point(self.points[self.triangles[f[ok]]], queries[ok])
            d = np.linalg.norm(cp - queries[ok], axis=1)
            better = d < best_d[ok]
            best[ok[better]] = cp[better]
            best_d[ok[better]] = d[better]
        return best

    def distance(self, queries: np.ndarray, k: int = 8) -> np.ndarray:
        """Exact distances (q,) from points to the surface (see :meth:`closest_points`)."""
        return np.linalg.norm(self.closest_points(queries, k) - np.asarray(queries, dtype=np.float64), axis=1)


def vertex_normals(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (n, 3) of a triangle mesh with outward winding."""
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    fn = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    n = np.zeros_like(p)
    for c in range(3):
        np.add.at(n, t[:, c], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
