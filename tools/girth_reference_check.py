"""Held-back check: usdbody girths against an independent tape-style reference (not run by CI).

The reference slices the whole body mesh with trimesh (``trimesh.intersections.mesh_plane``:
triangles, no vertex region), chains the segments into loops by matching their endpoints in
space (not by mesh edges), keeps the loop whose convex hull holds the seed (the smallest if
several, else the nearest), and measures that loop's convex-hull perimeter. Planes are placed by
the same landmarks, but the min/max searches use a grid ``--dense`` times finer.

Usage: python tools/girth_reference_check.py [--bodies 12] [--dense 4] [--seed 1] [MAKEHUMAN_ROOT]
Prints, per girth, the mean and worst relative difference of usdbody from the reference
(about 15 s per body: trimesh slices the whole mesh once per plane).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, Delaunay

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from usdbody.method.anthropometry import _plane_basis, measure  # noqa: E402
from usdbody.method.landmarks import GIRTH_NAMES, load_landmarks
from usdbody.makehuman.source import MakeHumanSource, Macros  # noqa: E402


def triangles(counts, indices):
    """Fan-triangulate polygons: counts (F,), indices (sum,) -> (T, 3) int64."""
    tris, start = [], 0
    for c in counts:
        f = indices[start : start + c]
        tris += [(f[0], f[i], f[i + 1]) for i in range(1, c - 1)]
        start += c
    return np.array(tris, np.int64)


def loops_from_segments(seg2d, tol=1e-9):
    """seg2d (S, 2, 2) -> list of (k, 2) point arrays, one per chain of touching segments."""
    ends = seg2d.reshape(-1, 2)
    key = np.round(ends / tol).astype(np.int64)
    _, node = np.unique(key, axis=0, return_inverse=True)
    node = node.reshape(-1)
    parent = np.arange(node.max() + 1)

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in node.reshape(-1, 2):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
    roots = np.array([find(i) for i in node])
    return [ends[roots == r] for r in np.unique(roots)]


def reference_girth(mesh, origin, normal, seed):
    """Convex-hull perimeter (m) of the loop around ``seed`` in the plane (origin, normal)."""
    seg = trimesh.intersections.mesh_plane(mesh, normal, origin)
    if len(seg) == 0:
        return np.nan
    u, v = _plane_basis(np.asarray(normal, float)[None])
    rel = seg - seed
    seg2d = np.stack([rel @ u[0], rel @ v[0]], axis=-1)
    best, best_key = None, None
    for pts in loops_from_segments(seg2d, tol=1e-7):
        if len(pts) < 3:
            continue
        hull = ConvexHull(pts)
        inside = Delaunay(pts[hull.vertices]).find_simplex(np.zeros(2)) >= 0
        key = (0, hull.volume) if inside else (1, np.min(np.hypot(pts[:, 0], pts[:, 1])))
        if best_key is None or key < best_key:
            best, best_key = hull.area, key
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", nargs="?", default=str(Path(__file__).resolve().parents[1] / "sample_assets" / "makehuman"))
    ap.add_argument("--bodies", type=int, default=12)
    ap.add_argument("--dense", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    src = MakeHumanSource(args.root)
    bm = src.base_mesh()
    n = bm.n_body
    rng = np.random.default_rng(args.seed)
    macros = [Macros(gender=float(i % 2), age=rng.uniform(0.5, 0.8), muscle=rng.uniform(0, 1),
                     weight=rng.uniform(0, 1), height=rng.uniform(0.2, 0.8), proportions=rng.uniform(0, 1))
              for i in range(args.bodies)]
    pts = np.array([src.body_points(m)[:n] for m in macros])
    sexes = ["male" if m.gender else "female" for m in macros]
    lm = load_landmarks()
    ours = measure(pts, bm.face_vertex_counts, bm.face_vertex_indices, sexes, lm)
    tris = triangles(bm.face_vertex_counts, bm.face_vertex_indices)
    ref = {g: np.zeros(len(pts)) for g in GIRTH_NAMES}
    for b, p in enumerate(pts):
        mesh = trimesh.Trimesh(p, tris, process=False)
        for g in GIRTH_NAMES:
            L = lm.girths[g]
            a, z = p[L.from_vertices].mean(0), p[L.to_vertices].mean(0)
            k = L.samples if L.samples == 1 else (L.samples - 1) * args.dense + 1
            fr = np.linspace(L.fractions[0], L.fractions[1], k)
            if L.uses_up_normal:
                nrm = np.array([0.0, 1.0, 0.0])
            else:
                nrm = p[L.normal_to].mean(0) - p[L.normal_from].mean(0)
                nrm /= np.linalg.norm(nrm)
            vals = []
            for f in fr:
                o = a + f * (z - a)
                s = p[L.seed].mean(0) if L.seed.size else o
                s = s - ((s - o) @ nrm) * nrm
                vals.append(reference_girth(mesh, o, nrm, s))
            ref[g][b] = (np.nanmin if L.pick == "min" else np.nanmax)(vals)
    print(f"{len(pts)} MakeHuman bodies ({sexes.count('female')} women), search grid x{args.dense}")
    print(f"{'girth':10s} {'usdbody cm':>18s} {'reference cm':>18s} {'mean |rel|':>11s} {'max |rel|':>10s}")
    for g in GIRTH_NAMES:
        o, r = ours.column(f"{g}_cm"), 100 * ref[g]
        rel = np.abs(o / r - 1)
        print(f"{g:10s} {o.min():7.1f}..{o.max():7.1f}   {r.min():7.1f}..{r.max():7.1f}   "
              f"{100 * rel.mean():9.2f} % {100 * rel.max():8.2f} %")


if __name__ == "__main__":
    main()
