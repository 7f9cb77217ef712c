"""The fast paths of usdbody.method.sections against their references: numpy hulls against qhull, chain
labels against scipy's connected components, a cached band against cutting the whole region, and
measuring some fields against measuring all."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull

from usdbody.method.anthropometry import MEASUREMENT_FIELDS, measure
from usdbody.method.landmarks import load_landmarks
from usdbody.method.sections import (
    SectionPoints,
    chain_labels,
    heights,
    polygon_hulls,
    region_mesh,
    section_points,
    Band,
)


def _groups(rng, n_groups):
    """Point groups like sections and worse: smooth loops with dents, duplicates, collinear runs."""
    pts = []
    for g in range(n_groups):
        m = int(rng.integers(3, 90))
        kind = g % 4
        t = np.sort(rng.uniform(0, 2 * np.pi, m))
        r = 0.1 + 0.03 * np.sin(3 * t) * (kind == 1) + rng.normal(scale=0.002, size=m) * (kind != 3)
        p = np.column_stack([r * np.cos(t), 0.7 * r * np.sin(t)]) + rng.normal(scale=0.05, size=2)
        if kind == 2:  # exact duplicates
            p = np.concatenate([p, p[rng.integers(0, m, size=m // 3)]])
        if kind == 3:  # a square with points along its sides and inside
            s = rng.uniform(-1, 1, size=(m, 2))
            s[: m // 2, 0] = np.sign(s[: m // 2, 0])
            p = 0.1 * s
        pts.append(p)
    uv = np.concatenate(pts)
    bounds = np.concatenate([[0], np.cumsum([len(p) for p in pts])])
    return SectionPoints(uv, bounds, np.zeros(n_groups, bool))


def test_numpy_hulls_agree_with_qhull():
    sp = _groups(np.random.default_rng(0), 400)
    per, area = polygon_hulls(sp)
    ref = np.array([[ConvexHull(sp.uv[a:b]).area, ConvexHull(sp.uv[a:b]).volume]
                    for a, b in zip(sp.bounds[:-1], sp.bounds[1:])])
    assert np.allclose(per, ref[:, 0], rtol=1e-12, atol=0)
    assert np.allclose(area, ref[:, 1], rtol=1e-11, atol=0)


def test_chain_labels_are_scipys_connected_components():
    rng = np.random.default_rng(1)
    for trial in range(30):
        # Random chains and cycles over shuffled node ids, as the sections of several loops.
        ids = rng.permutation(400)
        segs, at = [], 0
        while at < 390:
            nodes = ids[at : at + int(rng.integers(2, 40))]
            if nodes.size < 2:
                break
            segs += list(zip(nodes[:-1], nodes[1:]))
            if rng.random() < 0.6 and nodes.size > 2:
                segs.append((nodes[-1], nodes[0]))
            at += nodes.size
        n_nodes = at
        keep = ids[:at]
        remap = np.full(400, -1)
        remap[np.sort(keep)] = np.arange(n_nodes)
        segs = np.array(segs)
        s0, s1 = remap[segs[:, 0]], remap[segs[:, 1]]
        flip = rng.random(s0.size) < 0.5
        s0, s1 = np.where(flip, s1, s0), np.where(flip, s0, s1)
        inc = [[] for _ in range(n_nodes)]
        for i, (a, b) in enumerate(zip(s0, s1)):
            inc[a].append(i)
            inc[b].append(i)
        first = np.array([x[0] for x in inc])
        second = np.array([x[1] if len(x) > 1 else -1 for x in inc])
        n, label = chain_labels(s0, s1, first, second)
        graph = coo_matrix((np.ones(s0.size), (s0, s1)), shape=(n_nodes, n_nodes))
        n_ref, ref = connected_components(graph, directed=False)
        assert n == n_ref and np.array_equal(label, ref)


@pytest.fixture(scope="module")
def women():
    from usdbody.samples import sample_path
    from usdbody.usdio import examples as examples_io
    from usdbody.usdio import skel as skel_io

    template = skel_io.read_template(sample_path("template"))
    return template, examples_io.read_examples(sample_path("examples_female"), template)


def test_band_gives_the_cut_of_the_whole_region(women):
    template, bodies = women
    lm = load_landmarks()
    g = lm.girths["hip"]
    mesh = region_mesh(template.face_vertex_counts, template.face_vertex_indices, lm.regions[g.region])
    from usdbody.method.anthropometry import _girth_planes

    pts = bodies.points[:8]
    normals, levels, seeds = _girth_planes(pts, g)
    h = heights(pts, normals)
    lo, hi = levels.min(axis=1, keepdims=True), levels.max(axis=1, keepdims=True)
    band = Band(mesh, h[:2], lo[:2], hi[:2])
    assert band.edges.size < mesh.edge_a.size / 5
    holds = [band.holds(h[i : i + 1], lo[i : i + 1], hi[i : i + 1]) for i in range(8)]
    assert any(holds)
    for i in np.flatnonzero(holds):
        a = section_points(pts[i : i + 1], mesh, normals[i : i + 1], levels[i : i + 1], seeds[i : i + 1])
        b = section_points(pts[i : i + 1], mesh, normals[i : i + 1], levels[i : i + 1], seeds[i : i + 1], band=band)
        assert np.array_equal(a.uv, b.uv) and np.array_equal(a.bounds, b.bounds) and np.array_equal(a.open, b.open)
    # Planes 30 cm higher on the same body cross edges the band left out: it must not be trusted.
    assert band.holds(h[:1] + 1.0, lo[:1] + 1.0, hi[:1] + 1.0)
    assert not band.holds(h[:1], lo[:1] + 0.3, hi[:1] + 0.3)


def test_some_fields_measure_as_all_do(women):
    template, bodies = women
    c, f = template.face_vertex_counts, template.face_vertex_indices
    full = measure(bodies.points[:6], c, f, bodies.sexes[:6])
    for fields in (("fat_percent", "hip_waist_ratio", "stature_cm"), ("calf_cm",), ("neck_cm", "upper_arm_cm")):
        part = measure(bodies.points[:6], c, f, bodies.sexes[:6], fields=fields)
        for name in fields:
            assert np.array_equal(part.column(name), full.column(name)), name
        assert np.isnan(part.chest_cm).all()
    male = measure(bodies.points[:2], c, f, "male", fields=("fat_percent",))
    assert np.array_equal(male.fat_percent, measure(bodies.points[:2], c, f, "male").fat_percent)
    with pytest.raises(Exception, match="unknown"):
        measure(bodies.points[:1], c, f, "female", fields=("shoe_size",))
    assert set(MEASUREMENT_FIELDS) >= {"fat_percent"}


def test_numpy_hulls_are_qhulls_on_body_sections(women):
    """Every girth search of 8 sample women: the hull that measuring reports (numpy) is qhull's
    to 1e-12 relative, section by section (448 sections)."""
    from usdbody.method.anthropometry import _girth_planes

    template, bodies = women
    lm = load_landmarks()
    pts = bodies.points[:8]
    checked = 0
    for name, g in lm.girths.items():
        mesh = region_mesh(template.face_vertex_counts, template.face_vertex_indices, lm.regions[g.region])
        normals, levels, seeds = _girth_planes(pts, g)
        sp = section_points(pts, mesh, normals, levels, seeds)
        per, area = polygon_hulls(sp)
        for k, (a, b) in enumerate(zip(sp.bounds[:-1], sp.bounds[1:])):
            if b - a < 3:
                continue
            hull = ConvexHull(sp.uv[a:b])
            assert abs(per[k] - hull.area) <= 1e-12 * hull.area, (name, k)
            assert abs(area[k] - hull.volume) <= 1e-11 * hull.volume, (name, k)
            checked += 1
    assert checked > 400
