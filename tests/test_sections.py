"""The fast paths of usdbody.method.sections against their references: numpy hulls against qhull, chain
labels against scipy's connected components, a cached band against cutting the whole region,
measuring some fields against measuring all, one body's cut against the batch's, cuts joined
against each alone, the hulls' python tail against numpy passes, and the packed sort against argsort."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull

from usdbody.method.anthropometry import MEASUREMENT_FIELDS, measure
from usdbody.method.landmarks import load_landmarks
from usdbody.method import sections
from usdbody.method.sections import (
    SectionPoints,
    chain_labels,
    crossings,
    heights,
    hulls_of,
    polygon_hulls,
    region_mesh,
    section_points,
    sections_of,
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


def _girth_searches(template, pts):
    """(girth name, its region's RegionMesh, its planes (normals, levels, seeds)) for every girth
    search of the bodies pts (B, n, 3)."""
    from usdbody.method.anthropometry import _girth_planes

    lm = load_landmarks()
    for name, g in lm.girths.items():
        mesh = region_mesh(template.face_vertex_counts, template.face_vertex_indices, lm.regions[g.region])
        yield name, mesh, _girth_planes(pts, g)


def test_numpy_hulls_are_qhulls_on_body_sections(women):
    """Every girth search of 8 sample women: the hull that measuring reports (numpy) is qhull's
    to 1e-12 relative, section by section (448 sections)."""
    pts = women[1].points[:8]
    checked = 0
    for name, mesh, (normals, levels, seeds) in _girth_searches(women[0], pts):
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


def _same_sections(a, b):
    return np.array_equal(a.uv, b.uv) and np.array_equal(a.bounds, b.bounds) and np.array_equal(a.open, b.open)


def _group(sp, g):
    """SectionPoints of group g of sp alone."""
    lo, hi = sp.bounds[g], sp.bounds[g + 1]
    return SectionPoints(sp.uv[lo:hi], np.array([0, hi - lo]), sp.open[g : g + 1])


def test_one_body_cuts_are_the_batch_cuts(women):
    """Cutting bodies one at a time (its own code path: no body index) gives, section by section,
    the points of cutting them together, bit for bit, with and without a band; and their hulls are
    qhull's."""
    pts = women[1].points[:6]
    checked = 0
    for name, mesh, (normals, levels, seeds) in _girth_searches(women[0], pts):
        h = heights(pts, normals)
        lo, hi = levels.min(axis=1, keepdims=True), levels.max(axis=1, keepdims=True)
        band = Band(mesh, h, lo, hi)
        batch = section_points(pts, mesh, normals, levels, seeds)
        per_batch, _ = polygon_hulls(batch)
        n_k = levels.shape[1]
        for i in range(pts.shape[0]):
            one = [section_points(pts[i : i + 1], mesh, normals[i : i + 1], levels[i : i + 1], seeds[i : i + 1],
                                  h=h[i : i + 1], band=b) for b in (None, band)]
            assert _same_sections(one[0], one[1]), name
            per_one, _ = polygon_hulls(one[0])
            for k in range(n_k):
                assert _same_sections(_group(one[0], k), _group(batch, i * n_k + k)), (name, i, k)
                assert per_one[k] == per_batch[i * n_k + k]
                a, b = one[0].bounds[k], one[0].bounds[k + 1]
                if b - a >= 3:
                    hull = ConvexHull(one[0].uv[a:b])
                    assert abs(per_one[k] - hull.area) <= 1e-12 * hull.area, (name, i, k)
                    checked += 1
    assert checked > 300


def test_joined_cuts_are_each_cut_alone(women):
    """Sections and hulls of several cuts found together (as measuring a body's girths does) are
    each cut's alone, bit for bit."""
    from usdbody.method.anthropometry import _girth_planes

    template, bodies = women
    lm = load_landmarks()
    for pts in (bodies.points[3:4], bodies.points[:5]):
        cuts = []
        for name in ("neck", "hip", "upper_arm", "waist"):
            g = lm.girths[name]
            mesh = region_mesh(template.face_vertex_counts, template.face_vertex_indices, lm.regions[g.region])
            cuts.append(crossings(pts, mesh, *_girth_planes(pts, g)))
        together = sections_of(cuts)
        alone = [sections_of([c])[0] for c in cuts]
        assert all(_same_sections(a, b) for a, b in zip(together, alone))
        for (p, a), sp in zip(hulls_of(together), alone):
            p1, a1 = polygon_hulls(sp)
            assert np.array_equal(p, p1) and np.array_equal(a, a1)


@pytest.mark.parametrize("few", [0, 4, 1000000])
def test_hulls_python_tail_strikes_as_numpy_passes(women, monkeypatch, few):
    """The last passes of the hull, struck one vertex at a time in python, end where numpy passes
    to the end do (few=0), on awkward point sets and on body sections."""
    from usdbody.method.anthropometry import _girth_planes

    template, bodies = women
    lm = load_landmarks()
    sets = [_groups(np.random.default_rng(seed), 80) for seed in range(4)]
    sets += [SectionPoints(np.round(sp.uv * 40) / 40, sp.bounds, sp.open) for sp in sets]  # exact collinear runs
    for name in ("hip", "chest", "thigh"):
        g = lm.girths[name]
        mesh = region_mesh(template.face_vertex_counts, template.face_vertex_indices, lm.regions[g.region])
        sets.append(section_points(bodies.points[:4], mesh, *_girth_planes(bodies.points[:4], g)))
    default = [polygon_hulls(sp) for sp in sets]
    monkeypatch.setattr(sections, "_FEW_REFLEX", few)
    for sp, (p, a) in zip(sets, default):
        p1, a1 = polygon_hulls(sp)
        assert np.array_equal(p, p1) and np.array_equal(a, a1)


def test_packed_sort_is_argsort():
    rng = np.random.default_rng(3)
    for n, bound in ((1, 5), (7, 10), (3000, 200_000), (3000, 1 << 40), (50, 1 << 60)):
        key = rng.choice(bound, size=n, replace=False) if bound < 1 << 20 else \
            np.unique(rng.integers(0, bound, size=n, dtype=np.int64))
        rng.shuffle(key)
        perm = sections._argsort_distinct(key, bound)
        assert perm.dtype == np.int64 and np.array_equal(perm, np.argsort(key)), (n, bound)


def test_chain_labels_bounded_by_the_longest_component():
    rng = np.random.default_rng(4)
    # Cycles of lengths 3..9 over shuffled node ids: doubling up to the longest one is enough.
    lengths = rng.integers(3, 10, size=40)
    ids = rng.permutation(int(lengths.sum()))
    segs, at = [], 0
    for m in lengths:
        ring = ids[at : at + m]
        segs += list(zip(ring, np.roll(ring, -1)))
        at += m
    s0, s1 = np.array(segs).T
    inc = [[] for _ in range(at)]
    for i, (a, b) in enumerate(zip(s0, s1)):
        inc[a].append(i)
        inc[b].append(i)
    first = np.array([x[0] for x in inc])
    second = np.array([x[1] for x in inc])
    n, label = chain_labels(s0, s1, first, second)
    n_b, label_b = chain_labels(s0, s1, first, second, longest=int(lengths.max()))
    graph = coo_matrix((np.ones(s0.size), (s0, s1)), shape=(at, at))
    n_ref, ref = connected_components(graph, directed=False)
    assert n == n_b == n_ref == lengths.size and np.array_equal(label, ref) and np.array_equal(label_b, ref)
