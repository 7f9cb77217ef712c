"""Plane sections of a mesh region: edge tables, cutting many bodies at many levels, the tape's loop, hulls.

The measuring code (:mod:`usdbody.method.anthropometry`) calls :func:`section_points` for the points of
every section and then takes their convex hulls with :func:`polygon_hulls` (numpy, every section at
once; qhull's to about 1e-15 relative, which tests/test_sections.py checks). Measuring needs no scipy:
its import cost more than the measuring in a `modify` process.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

UP = np.array([0.0, 1.0, 0.0])
BAND_MARGIN = 0.03  # metres: how far from a landmark's planes a band's boundary vertices stay


class RegionMesh:
    """The polygons of one vertex region, as edge and corner arrays ready for cutting.

    edge_a, edge_b : (n_edges,) int64 endpoint vertex indices
    corner_edge : (n_corners,) int64 local edge of each polygon corner, corners grouped by polygon
    vertices : (k,) int64 sorted vertices of the kept polygons
    bands : {key: Band}, filled by :func:`band_for`
    """

    def __init__(self, counts, indices, region):
        counts = np.asarray(counts, np.int64)
        indices = np.asarray(indices, np.int64)
        face = np.repeat(np.arange(counts.size), counts)
        start = np.cumsum(counts) - counts
        nxt = np.arange(indices.size) + 1
        ends = start + counts  # a polygon's last corner closes onto its first
        nxt[ends - 1] = start
        a, b = indices, indices[nxt]
        if region is not None:
            inside = np.zeros(int(indices.max()) + 1, bool)
            inside[region[region <= indices.max()]] = True
            keep_face = np.ones(counts.size, bool)
            np.logical_and.at(keep_face, face, inside[indices])
            keep = keep_face[face]
            a, b = a[keep], b[keep]
        key = np.minimum(a, b) * (int(indices.max()) + 1) + np.maximum(a, b)
        uniq, self.corner_edge = np.unique(key, return_inverse=True)
        n = int(indices.max()) + 1
        self.edge_a, self.edge_b = uniq // n, uniq % n
        self.corner_edge = self.corner_edge.reshape(-1)
        self.vertices = np.union1d(self.edge_a, self.edge_b)
        self.bands: dict = {}


_MESH_CACHE: dict = {}


def region_mesh(counts, indices, region) -> RegionMesh:
    """The cached RegionMesh of polygons (counts, indices) restricted to ``region`` (or all)."""
    counts = np.ascontiguousarray(counts, np.int64)
    indices = np.ascontiguousarray(indices, np.int64)
    reg = None if region is None else np.ascontiguousarray(region, np.int64)
    key = (hash(counts.tobytes()), hash(indices.tobytes()), None if reg is None else hash(reg.tobytes()))
    mesh = _MESH_CACHE.get(key)
    if mesh is None:
        if len(_MESH_CACHE) > 64:
            _MESH_CACHE.clear()
        mesh = _MESH_CACHE[key] = RegionMesh(counts, indices, reg)
    return mesh


def plane_basis(normals):
    """normals (B, 3) unit -> u, v (B, 3) unit, completing a right-handed frame (u, v, n)."""
    ref = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    u = _cross(normals, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, _cross(normals, u)


def _cross(a, b):
    """(B, 3) x (B, 3): np.cross's own products and differences, without its axis handling."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


def heights(points, normals):
    """(B, n_vertices) offsets of every vertex along its body's plane normal (B, 3)."""
    if np.all(normals == UP):
        return points[:, :, 1]
    return np.einsum("bvc,bc->bv", points, normals)


class Band:
    """The edges a landmark's planes can cross, as a superset that a body can cheaply confirm.

    Built from some bodies' vertex heights: vertices at least ``margin`` above every plane are
    *upper*, at least ``margin`` below every plane *lower*. Every edge with both ends upper or
    both ends lower is left out. A body whose upper vertices all lie at or above its highest
    plane and whose lower vertices all lie below its lowest plane cannot have a crossing among
    the left-out edges, so cutting the band's edges finds every crossing the full region has.

    edges : (k,) int64 sorted local edge ids; a, b : (k,) their endpoint vertex ids; corners :
    _EdgeCorners of those edges; upper, lower : vertex ids.
    """

    def __init__(self, mesh: RegionMesh, h, lo, hi, margin=BAND_MARGIN):
        hv = h.take(mesh.vertices, axis=1)
        up = np.zeros(int(mesh.vertices.max()) + 1, bool)
        down = np.zeros_like(up)
        up[mesh.vertices] = np.all(hv >= hi + margin, axis=0)
        down[mesh.vertices] = np.all(hv < lo - margin, axis=0)
        a, b = mesh.edge_a, mesh.edge_b
        self.edges = np.flatnonzero(~((up[a] & up[b]) | (down[a] & down[b])))
        self.a, self.b = a[self.edges], b[self.edges]
        remap = np.full(a.size, -1, np.int64)
        remap[self.edges] = np.arange(self.edges.size)
        ce = remap[mesh.corner_edge]
        self.corners = _EdgeCorners(ce[ce >= 0], self.edges.size)
        self.upper = np.flatnonzero(up)
        self.lower = np.flatnonzero(down)

    def holds(self, h, lo, hi) -> bool:
        """h (B, n_vertices), lo, hi (B, 1): does every body keep its crossings inside the band?"""
        if self.upper.size and not np.all(h.take(self.upper, axis=1).min(axis=1) >= hi[:, 0]):
            return False
        return not (self.lower.size and not np.all(h.take(self.lower, axis=1).max(axis=1) < lo[:, 0]))


def band_for(mesh: RegionMesh, key, h, lo, hi):
    """A Band of ``mesh`` (cached under ``key``) that holds for these bodies, or None.

    None means: cut the full region this time. The band is then rebuilt from these bodies, so a
    run of similar bodies (the variants of one person, a population) reuses it.
    """
    band = mesh.bands.get(key)
    if band is not None and band.holds(h, lo, hi):
        return band
    if len(mesh.bands) > 64:
        mesh.bands.clear()
    mesh.bands[key] = Band(mesh, h, lo, hi)
    return None


@dataclass(frozen=True)
class SectionPoints:
    """The points each hull is taken over, grouped by section (body b, level k) -> group b*K + k.

    uv : (n, 2) in-plane coordinates (u, v of :func:`plane_basis`) relative to the seed, grouped
    by section, within a group in crossing order; bounds : (n_groups + 1,) group g is
    uv[bounds[g]:bounds[g + 1]]; open : (n_groups,) bool, the kept loop ends at the region's
    boundary (the plane meets an excluded part).
    """

    uv: np.ndarray
    bounds: np.ndarray
    open: np.ndarray

    @property
    def n_points(self) -> np.ndarray:
        return np.diff(self.bounds)


@dataclass(frozen=True)
class Crossings:
    """The crossing nodes of one cut of many bodies at many levels: one per edge crossing a plane,
    sorted by group (section b*K + k), then edge.

    group, edge : (n,) int64, edge a position in the cut's edge list; uv : (n, 2) in-plane
    coordinates relative to the section's seed; corners : _EdgeCorners of the cut's edges;
    n_groups : B*K.
    """

    group: np.ndarray
    edge: np.ndarray
    uv: np.ndarray
    corners: "_EdgeCorners"
    n_groups: int


def crossings(points, mesh: RegionMesh, normals, levels, seeds, h=None, band: Band | None = None) -> Crossings:
    """The Crossings of many bodies' planes with a region (arguments as :func:`section_points`)."""
    n_b, n_k = levels.shape
    if h is None:
        h = heights(points, normals)
    if band is not None:
        a, b, corners = band.a, band.b, band.corners
    else:
        a, b, corners = _spanning_edges(mesh, h, levels)
    group, edge, uv = _crossings(points, h, a, b, normals, levels, seeds)
    return Crossings(group, edge, uv, corners, n_b * n_k)


def section_points(points, mesh: RegionMesh, normals, levels, seeds, select_all=False, h=None,
                   band: Band | None = None) -> SectionPoints:
    """The section points of many bodies at many levels.

    points : (B, n_vertices, 3); normals : (B, 3) unit; levels : (B, K) plane offsets along the normal;
    seeds : (B, K, 3) a point in each plane, inside (or nearest to) the loop the tape goes around.
    With select_all every loop of a section is kept instead. h : optional (B, n_vertices) from
    :func:`heights`; band : optional Band that holds for these bodies (a shortcut, same result).
    """
    return sections_of([crossings(points, mesh, normals, levels, seeds, h, band)], select_all)[0]


def sections_of(cuts, select_all=False) -> list:
    """The SectionPoints of each of several Crossings, their tape loops found in one go.

    A loop lies in one section, so each cut gets the loops it gets alone; joining them pays the
    fixed cost of the segment pairing and loop labelling once.
    """
    c = cuts[0] if len(cuts) == 1 else _join_crossings(cuts)
    if select_all:
        group, uv, group_open = c.group, c.uv, np.zeros(c.n_groups, bool)
    else:
        chosen, group_open = _tape_loops(c.group, c.edge, c.uv, c.corners, c.n_groups)
        group, uv = c.group[chosen], c.uv.compress(chosen, axis=0)
    bounds = np.zeros(c.n_groups + 1, np.int64)
    np.cumsum(np.bincount(group, minlength=c.n_groups), out=bounds[1:])
    if len(cuts) == 1:
        return [SectionPoints(uv, bounds, group_open)]
    out, g0 = [], 0
    for cut in cuts:
        b = bounds[g0 : g0 + cut.n_groups + 1]
        out.append(SectionPoints(uv[b[0] : b[-1]], b - b[0], group_open[g0 : g0 + cut.n_groups]))
        g0 += cut.n_groups
    return out


def _join_crossings(cuts) -> Crossings:
    """One Crossings of several: groups and edges numbered on, cut after cut (so still sorted)."""
    g_off = np.cumsum([0] + [c.n_groups for c in cuts])
    e_off = np.cumsum([0] + [c.corners.count.size for c in cuts])
    group = np.concatenate([c.group + g for c, g in zip(cuts, g_off.tolist())])
    edge = np.concatenate([c.edge + e for c, e in zip(cuts, e_off.tolist())])
    uv = np.concatenate([c.uv for c in cuts])
    return Crossings(group, edge, uv, _EdgeCorners.joined([c.corners for c in cuts]), int(g_off[-1]))


def _spanning_edges(mesh: RegionMesh, h, levels):
    """The edges of ``mesh`` spanning some body's range of levels: endpoint vertices a, b (E,) and
    their _EdgeCorners. Only these can cross a plane; cutting just them keeps the (B, K, E) work
    proportional to the band being searched, not the region."""
    ha, hb = h.take(mesh.edge_a, axis=1), h.take(mesh.edge_b, axis=1)
    lo, hi = levels.min(axis=1, keepdims=True), levels.max(axis=1, keepdims=True)
    cand = np.flatnonzero(np.any((np.maximum(ha, hb) >= lo) & (np.minimum(ha, hb) < hi), axis=0))
    remap = np.full(mesh.edge_a.size, -1, np.int64)
    remap[cand] = np.arange(cand.size)
    corner_edge = remap[mesh.corner_edge]
    corners = _EdgeCorners(corner_edge[corner_edge >= 0], cand.size)  # still in polygon order
    return mesh.edge_a[cand], mesh.edge_b[cand], corners


def _crossings(points, h, a, b, normals, levels, seeds):
    """Where edges a -> b (E,) vertex ids cross the planes, one node per crossing, sorted by group
    (section b*K + k), then edge: group (n,) int64, edge (n,) int64 position in a and b, uv (n, 2)
    in-plane coordinates relative to the section's seed.
    """
    n_b, n_k = levels.shape
    n_e = a.size
    if n_b == 1:  # no body index to carry: gather from the one body's rows
        h0, p0, lev = h[0], points[0], levels[0]
        ha, hb = h0[a], h0[b]
        above = lev[:, None]
        group, edge = np.divmod(np.flatnonzero((ha >= above) != (hb >= above)), n_e)  # (K, E) cut
        ha, hb = ha[edge], hb[edge]
        t = (lev[group] - ha) / (hb - ha)
        # (take gathers rows several times faster than fancy indexing does)
        pa = p0.take(a[edge], axis=0)
        xyz = pa + t[:, None] * (p0.take(b[edge], axis=0) - pa)
        # One einsum for u and v: it sums each product triple as the batch's "nc,nc->n" does.
        return group, edge, np.einsum("nc,jc->nj", xyz - seeds[0].take(group, axis=0), _basis_one(normals[0]))
    ha, hb = h.take(a, axis=1), h.take(b, axis=1)  # (B, E)
    above = levels[:, :, None]
    # (B, K, E) with the edges innermost: long contiguous comparisons, nodes come out by group.
    group, edge = np.divmod(np.flatnonzero((ha[:, None, :] >= above) != (hb[:, None, :] >= above)), n_e)
    body = group // n_k
    at = body * n_e + edge
    ha, hb = ha.reshape(-1)[at], hb.reshape(-1)[at]
    t = (levels.reshape(-1)[group] - ha) / (hb - ha)
    flat = points.reshape(-1, 3)
    at = body * points.shape[1]
    pa = flat.take(at + a[edge], axis=0)
    xyz = pa + t[:, None] * (flat.take(at + b[edge], axis=0) - pa)
    u_ax, v_ax = plane_basis(normals)
    rel = xyz - seeds.reshape(-1, 3).take(group, axis=0)
    uv = np.stack([np.einsum("nc,nc->n", rel, u_ax.take(body, axis=0)),
                   np.einsum("nc,nc->n", rel, v_ax.take(body, axis=0))], 1)
    return group, edge, uv


def _basis_one(n):
    """(2, 3) rows u, v of :func:`plane_basis` for one normal n (3,), in python floats: the same
    products, sums and square root, without numpy's fixed cost on (1, 3) arrays."""
    n0, n1, n2 = n.tolist()
    r0, r1, r2 = (1.0, 0.0, 0.0) if abs(n0) < 0.9 else (0.0, 0.0, 1.0)
    u0, u1, u2 = n1 * r2 - n2 * r1, n2 * r0 - n0 * r2, n0 * r1 - n1 * r0
    norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / norm, u1 / norm, u2 / norm
    return np.array([[u0, u1, u2], [n1 * u2 - n2 * u1, n2 * u0 - n0 * u2, n0 * u1 - n1 * u0]])


def _segments(group, edge, corners, n_groups):
    """The section segments joining crossing nodes: s0, s1 (n_seg,) their end nodes, first, second
    (n_nodes,) each node's segments (second -1 when the edge has one polygon).

    A closed polygon crosses a plane an even number of times, so consecutive crossing corners of
    one polygon, in (group, corner) order, pair up into section segments.
    """
    n_nodes = group.size
    deg = corners.count[edge]  # a crossed edge's polygons each hold one end of a segment
    entry_start = np.cumsum(deg) - deg
    entry_node = np.repeat(np.arange(n_nodes), deg)
    entry_corner = corners.corner[corners.start[edge][entry_node] + np.arange(entry_node.size)
                                  - entry_start[entry_node]]
    perm = _argsort_distinct(group[entry_node] * corners.n_corners + entry_corner, n_groups * corners.n_corners)
    nodes = entry_node[perm]
    seg_of = np.empty_like(perm)  # the segment each (node, polygon) entry ended up in
    seg_of[perm] = np.arange(perm.size) // 2
    first = seg_of[entry_start]
    second = np.where(deg == 2, seg_of[np.minimum(entry_start + 1, seg_of.size - 1)], -1)
    return nodes[0::2], nodes[1::2], first, second


def _argsort_distinct(key, bound):
    """argsort of distinct int64 keys in [0, bound): the keys are sorted with their positions packed
    into the low bits, as numpy sorts values much faster than it argsorts them."""
    n = key.size
    bits = max(int(n).bit_length(), 1)
    if bound > 1 << (62 - bits):
        return np.argsort(key)
    packed = (key << bits) | np.arange(n)
    if bound <= 1 << (31 - bits):  # fits int32, which sorts about twice as fast
        packed = packed.astype(np.int32)
    packed.sort()
    return (packed & ((1 << bits) - 1)).astype(np.int64, copy=False)


def _tape_loops(group, edge, uv, corners, n_groups):
    """Which crossing nodes (group, edge, uv of :func:`_crossings`) lie on the loop the tape takes
    in each section: chosen (n,) bool, and open (n_groups,) bool, that loop ends at the region's
    boundary. The tape takes the loop around the seed, else the one passing nearest to it."""
    n_nodes = group.size
    s0, s1, first, second = _segments(group, edge, corners, n_groups)
    if corners.manifold:
        # A loop lies in one section, so it is at most as long as the largest section.
        longest = int(np.bincount(group).max()) if n_nodes else 0
        n_comp, label = chain_labels(s0, s1, first, second, longest)
    else:
        n_comp, label = _scipy_labels(s0, s1, n_nodes)
    # Ray casting from the seed along +u: a loop around the seed is crossed an odd number of times.
    e0, e1 = uv.take(s0, axis=0), uv.take(s1, axis=0)
    u0, v0, u1, v1 = e0[:, 0], e0[:, 1], e1[:, 0], e1[:, 1]
    straddle = (v0 > 0) != (v1 > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        u_hit = u0 + (0.0 - v0) * (u1 - u0) / (v1 - v0)
    hits = np.bincount(label[s0[straddle & (u_hit > 0)]], minlength=n_comp)
    outside = (hits & 1) == 0
    dist = np.full(n_comp, np.inf)
    u, v = uv[:, 0], uv[:, 1]
    np.minimum.at(dist, label, u * u + v * v)  # einsum's sum of two products, without its cost
    comp_group = np.zeros(n_comp, np.int64)
    comp_group[label] = group
    order = np.lexsort((dist, outside, comp_group))
    lead = np.ones(order.size, bool)
    lead[1:] = comp_group[order[1:]] != comp_group[order[:-1]]
    picked = np.zeros(n_comp, bool)
    picked[order[lead]] = True
    # Inside the region every crossed edge joins two segments; a chain end means the loop
    # runs into polygons outside the region.
    degree = np.bincount(s0, minlength=n_nodes) + np.bincount(s1, minlength=n_nodes)
    comp_open = np.zeros(n_comp, bool)
    comp_open[label[degree == 1]] = True
    group_open = np.zeros(n_groups, bool)
    group_open[comp_group[picked]] = comp_open[picked]
    return picked[label], group_open


class _EdgeCorners:
    """The polygon corners of each edge, as a table: corner ids (positions in the corner list)
    start[e]:start[e] + count[e] of ``corner``, ascending; manifold: no edge has more than two."""

    def __init__(self, corner_edge, n_edges):
        self.n_corners = corner_edge.size
        self.count = np.bincount(corner_edge, minlength=n_edges)
        self.start = np.cumsum(self.count) - self.count
        self.corner = np.argsort(corner_edge, kind="stable")
        self.manifold = bool(self.count.max(initial=0) <= 2)

    @classmethod
    def joined(cls, parts) -> "_EdgeCorners":
        """The table of several tables' edges and corners, each numbered on after the previous
        ones; cached while the parts (a run of bodies' bands) stay the same."""
        key = tuple(id(p) for p in parts)
        hit = _JOINED.get(key)
        if hit is not None and all(a is b for a, b in zip(hit[0], parts)):
            return hit[1]
        j = cls.__new__(cls)
        off = np.cumsum([0] + [p.n_corners for p in parts]).tolist()
        j.n_corners = off[-1]
        j.count = np.concatenate([p.count for p in parts])
        j.start = np.concatenate([p.start + o for p, o in zip(parts, off)])
        j.corner = np.concatenate([p.corner + o for p, o in zip(parts, off)])
        j.manifold = all(p.manifold for p in parts)
        if len(_JOINED) > 16:
            _JOINED.clear()
        _JOINED[key] = (tuple(parts), j)  # holding the parts keeps their ids theirs
        return j


_JOINED: dict = {}


def chain_labels(s0, s1, first, second, longest=None):
    """Connected components of the section graph: (n_comp, label (n_nodes,) int).

    Nodes are crossed edges, segments (s0[i], s1[i]) join them, and first/second (n_nodes,) are
    each node's segments (second -1 at a chain end). The labels are those of
    scipy.sparse.csgraph.connected_components: components numbered in the order of their lowest
    node. With at most two segments per node the components are chains and cycles, and pointer
    doubling along them finds each one's lowest node in log2(length) steps. ``longest`` bounds
    the segments of any one component (default: all segments).
    """
    n_seg, n_nodes = s0.size, first.size
    if n_nodes == 0:
        return 0, np.zeros(0, np.int64)
    if n_seg == 0 or np.any(s0 == s1):
        return _scipy_labels(s0, s1, n_nodes)
    longest = n_seg if longest is None else min(int(longest), n_seg)
    # Half-segment 2i runs s0[i] -> s1[i], 2i + 1 runs s1[i] -> s0[i]; its successor leaves the
    # head node by the head's other segment, or stays put at a chain end.
    head = np.empty(2 * n_seg, np.int64)
    head[0::2], head[1::2] = s1, s0
    own = np.arange(2 * n_seg) // 2
    f, s = first[head], second[head]
    other = np.where(f == own, s, f)
    succ = np.where(other < 0, np.arange(2 * n_seg), 2 * other + (s0[other] != head))
    low = np.repeat(np.minimum(s0, s1), 2)
    span = 1
    while span < longest:
        low = np.minimum(low, low[succ])
        succ = succ[succ]
        span *= 2
    low = np.minimum(low, low[succ])
    node_low = np.minimum(low[0::2], low[1::2])[first]
    is_low = np.zeros(n_nodes, bool)
    is_low[node_low] = True
    rank = np.cumsum(is_low) - 1
    return int(rank[-1]) + 1, rank[node_low]


def _scipy_labels(s0, s1, n_nodes):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(s0.size, np.int8), (s0, s1)), shape=(n_nodes, n_nodes))
    return connected_components(graph, directed=False)


def polygon_hulls(sp: SectionPoints) -> tuple:
    """(perimeter, area) of every group's convex hull, each (n_groups,) float64, in numpy.

    The points of each group are ordered by angle about their centroid (a star-shaped polygon
    around an interior point); reflex vertices are then struck, all groups at once, until none
    is left. A reflex vertex of such a polygon lies inside the triangle its neighbours make with
    the centroid, so it is never a hull vertex. These agree with qhull to rounding (about 1e-15
    relative); groups of fewer than 3 points give (0, 0).
    """
    return hulls_of([sp])[0]


def hulls_of(sps) -> list:
    """:func:`polygon_hulls` of each of several SectionPoints, struck together (each group's hull
    depends on its own points only, so each gets what it gets alone)."""
    counts = [np.diff(sp.bounds) for sp in sps]
    count = counts[0] if len(sps) == 1 else np.concatenate(counts)
    uv = sps[0].uv if len(sps) == 1 else np.concatenate([sp.uv for sp in sps])
    n_groups = count.size
    group = np.repeat(np.arange(n_groups), count)
    perimeter, area = np.zeros(n_groups), np.zeros(n_groups)
    keep = count[group] >= 3
    if keep.any():
        if not keep.all():
            group, uv = group[keep], uv.compress(keep, axis=0)
        n = np.maximum(count, 1)
        x = uv[:, 0] - (np.bincount(group, uv[:, 0], n_groups) / n)[group]
        y = uv[:, 1] - (np.bincount(group, uv[:, 1], n_groups) / n)[group]
        order = _angle_order(x, y, group, counts)
        x, y, group = x[order], y[order], group[order]
        # Coincident points would hide a reflex vertex behind a zero-length edge.
        dup = np.zeros(group.size, bool)
        dup[1:] = (group[1:] == group[:-1]) & (np.abs(x[1:] - x[:-1]) < 1e-12) & (np.abs(y[1:] - y[:-1]) < 1e-12)
        if dup.any():
            x, y, group = x[~dup], y[~dup], group[~dup]
        x, y, group, nxt = _strike_reflex(x, y, group)
        perimeter += np.bincount(group, np.hypot(x[nxt] - x, y[nxt] - y), n_groups)
        area += 0.5 * np.bincount(group, x * y[nxt] - x[nxt] * y, n_groups)
        small = np.bincount(group, minlength=n_groups) < 3
        perimeter[small], area[small] = 0.0, 0.0
    if len(sps) == 1:
        return [(perimeter, area)]
    at = np.cumsum([0] + [c.size for c in counts]).tolist()
    return [(perimeter[a:b], area[a:b]) for a, b in zip(at[:-1], at[1:])]


def _angle_order(x, y, group, counts):
    """The order (n,) of points x, y (n,) relative to their group's centroid, by group, then angle.

    The groups' angles are kept apart by 8 > 2 pi; coincident angles are points in line with the
    centroid, of which only the farthest can be a hull vertex. Each SectionPoints (its groups'
    sizes in ``counts``) is sorted on its own group numbers, the keys it has alone.
    """
    angle = np.arctan2(y, x)
    if len(counts) == 1:
        return np.argsort(group * 8.0 + angle)
    order = np.empty(group.size, np.int64)
    at = g0 = 0
    for c in counts:
        m = int(c[c >= 3].sum())
        order[at : at + m] = np.argsort((group[at : at + m] - g0) * 8.0 + angle[at : at + m]) + at
        at, g0 = at + m, g0 + c.size
    return order


_FEW_REFLEX = 16  # with at most this many reflex vertices left, striking them in python is cheaper


def _strike_reflex(x, y, group):
    """Strike reflex vertices of the angle-ordered polygons (x, y (n,) by group) until none is
    left, all at once pass by pass: x, y, group of the hull vertices and nxt, each one's successor.

    The last passes strike a few vertices each (a dent peels from both ends); they run in python
    on the vertices next to the struck ones, the only ones whose turn can change.
    """
    xy = np.stack([x, y], axis=1)  # one gather and one compress per pass instead of two
    while True:
        nxt, prv = _ring_links(group)
        d_in = xy - xy.take(prv, axis=0)
        d_out = xy.take(nxt, axis=0) - xy
        turn = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
        convex = turn >= 0
        strike = np.flatnonzero(~convex)
        if strike.size == 0:
            return xy[:, 0], xy[:, 1], group, nxt
        if strike.size <= _FEW_REFLEX:
            alive = np.ones(group.size, bool)
            alive[_strike_rest(xy[:, 0], xy[:, 1], nxt, prv, strike.tolist())] = False
            xy, group = xy.compress(alive, axis=0), group[alive]
            return xy[:, 0], xy[:, 1], group, _ring_links(group)[0]
        xy, group = xy.compress(convex, axis=0), group[convex]


def _ring_links(group):
    """nxt, prv (n,) int64: each point's successor and predecessor in its group's ring, for groups
    (n,) contiguous."""
    brk = np.flatnonzero(group[1:] != group[:-1])
    bounds = np.empty(brk.size + 2, np.int64)  # -1, each group's last point: ends bounds[1:], starts bounds[:-1] + 1
    bounds[0], bounds[1:-1], bounds[-1] = -1, brk, group.size - 1
    starts, ends = bounds[:-1] + 1, bounds[1:]
    nxt = np.arange(1, group.size + 1)
    nxt[ends] = starts
    prv = np.arange(-1, group.size - 1)
    prv[starts] = ends
    return nxt, prv


def _strike_rest(x, y, nxt, prv, strike) -> list:
    """The passes of :func:`_strike_reflex` one vertex at a time, from a first list ``strike`` of
    vertices to strike: the vertices struck. x, y (n,) float64; nxt, prv (n,) int64 ring links,
    updated in place.

    Each pass unlinks the vertices struck (in any order: a linked list ends the same), then
    re-tests the turn at their surviving neighbours with the numpy pass's arithmetic, reading
    single values (as python floats), which beats converting whole arrays for a few vertices.
    """
    xs, ys, after, before = x.item, y.item, nxt.item, prv.item
    gone = set()
    while strike:
        gone.update(strike)
        touched = set()
        for i in strike:
            p, q = before(i), after(i)
            nxt[p], prv[q] = q, p
            touched.add(p)
            touched.add(q)
        strike = []
        for i in touched - gone:
            p, q = before(i), after(i)
            xi, yi = xs(i), ys(i)
            if not (xi - xs(p)) * (ys(q) - yi) - (yi - ys(p)) * (xs(q) - xi) >= 0:
                strike.append(i)
    return list(gone)
