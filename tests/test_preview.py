"""Tests of the headless preview renderer: coverage, z-buffer, scale, views, joints, PNG, errors."""

from __future__ import annotations


import numpy as np
import pytest

from usdbody.render import preview as pv
from usdbody.render._font import GLYPH_H, GLYPHS, text_mask
from usdbody.errors import OutputError, ParameterError
from usdbody.render.preview import PreviewBody, encode_png, rasterise, render_views, triangulate, write_png

BG = tuple(np.round(pv.BACKGROUND * 255).astype(int))


def uv_sphere(n_lat=48, n_lon=64):
    """Unit sphere: points (n, 3), quads (counts (f,), indices (4f,)); pole quads are degenerate."""
    th = np.linspace(0, np.pi, n_lat + 1)
    ph = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    pts = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_lat), np.arange(n_lon), indexing="ij")
    a, b = i * n_lon + j, i * n_lon + (j + 1) % n_lon
    quads = np.stack([a, b, b + n_lon, a + n_lon], -1).reshape(-1, 4)
    return pts, np.full(len(quads), 4), quads.ravel()


def box(lo, hi):
    """Axis-aligned box: points (8, 3), outward quads (counts (6,), indices (24,))."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pts = np.array([[(hi if (k >> a) & 1 else lo)[a] for a in range(3)] for k in range(8)])
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    return pts, np.full(6, 4), np.array(quads).ravel()


def ground_rows(img):
    """Row indices of the full-width ground lines."""
    return np.flatnonzero((img == pv.GROUND_COLOUR).all(axis=(1, 2)))


def body_mask(img, row=0, n_rows=1):
    """(h, w) bool: non-background pixels of view row ``row`` between the title band and the ground."""
    h = img.shape[0] // n_rows
    g = ground_rows(img)[::2][row]
    mask = np.zeros(img.shape[:2], bool)
    band = slice(row * h + pv._TOP, g)
    mask[band] = (img[band] != BG).any(axis=2)
    return mask


# -- rasteriser ---------------------------------------------------------------------------


def test_triangulate_fans_polygons():
    tris = triangulate([3, 5], [0, 1, 2, 3, 4, 5, 6, 7], 8)
    assert tris.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7]]


def test_shared_edges_leave_no_cracks_and_no_overdraw_gaps():
    # A jittered 40x40 grid of quads covering exactly [2, 82)^2 pixels.
    rng = np.random.default_rng(1)
    g = np.linspace(2, 82, 41)
    x, y = np.meshgrid(g, g)
    inner = (slice(1, -1), slice(1, -1))
    x[inner] += rng.uniform(-0.7, 0.7, x[inner].shape)
    y[inner] += rng.uniform(-0.7, 0.7, y[inner].shape)
    xy = np.stack([x.ravel(), y.ravel()], 1)
    i, j = np.meshgrid(np.arange(40), np.arange(40), indexing="ij")
    a = (i * 41 + j).ravel()
    tris = triangulate(np.full(a.size, 4), np.stack([a, a + 1, a + 42, a + 41], 1).ravel(), len(xy))
    tri_id, bary = rasterise(xy, np.zeros(len(xy)), tris, 90, 90)
    covered = tri_id >= 0
    assert covered[2:82, 2:82].all()
    assert covered.sum() == 80 * 80
    assert np.allclose(bary[covered].sum(axis=1), 1.0)


@pytest.mark.parametrize("near_first", [True, False])
def test_zbuffer_keeps_nearer_triangle(near_first):
    xy = np.array([[0, 0], [30, 0], [0, 30], [10, 10], [40, 10], [10, 40]], float)
    depth = np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])  # second triangle is nearer
    tris = np.array([[0, 1, 2], [3, 4, 5]])
    if not near_first:
        tris = tris[::-1]
    near = 1 if near_first else 0
    tri_id, _ = rasterise(xy, depth, tris, 50, 50)
    assert tri_id[12, 12] == near       # overlap
    assert tri_id[2, 2] == 1 - near     # only the far one
    assert tri_id[12, 32] == near       # only the near one


def test_rasterise_interpolates_depth_for_intersecting_triangles():
    # Two triangles crossing at x = 20: the tilted one is nearer left of the crossing.
    xy = np.array([[0, 0], [40, 0], [0, 40], [0, 0], [40, 0], [0, 40]], float)
    depth = np.array([0.0, 0.0, 0.0, -1.0, 1.0, -1.0])
    tri_id, _ = rasterise(xy, depth, np.array([[0, 1, 2], [3, 4, 5]]), 40, 40)
    assert tri_id[5, 10] == 1 and tri_id[5, 30] == 0


# -- render_views: scale, area, views -----------------------------------------------------


def test_sphere_silhouette_matches_projected_disc_area():
    r, ppm = 0.6, 150.0
    pts, counts, idx = uv_sphere()
    img = render_views([PreviewBody("ball", pts * r)], counts, idx, pixels_per_metre=ppm, supersample=1)
    for row in range(2):
        mask = body_mask(img, row, 2)
        expected = np.pi * (r * ppm) ** 2
        assert abs(mask.sum() - expected) < 0.02 * expected
        ys, xs = np.nonzero(mask)
        assert np.ptp(ys) + 1 == pytest.approx(2 * r * ppm, abs=2)
        # Filled, no holes: every pixel well inside the disc is covered.
        cy, cx = ys.mean(), xs.mean()
        yy, xx = np.mgrid[: img.shape[0], : img.shape[1]]
        inner = (yy - cy) ** 2 + (xx - cx) ** 2 < (r * ppm - 2) ** 2
        assert mask[inner].all()


def test_front_and_side_views_look_along_z_and_x():
    # Box 1.0 wide (X), 0.4 deep (Z); the top corner at +X, +Z is raised.
    pts, counts, idx = box([-0.5, 0, -0.2], [0.5, 1.0, 0.2])
    pts[(pts[:, 0] > 0) & (pts[:, 2] > 0) & (pts[:, 1] > 0.5), 1] = 1.4
    ppm = 100.0
    img = render_views([PreviewBody("box", pts)], counts, idx, pixels_per_metre=ppm, supersample=1)
    for row, width in ((0, 1.0), (1, 0.4)):
        ys, xs = np.nonzero(body_mask(img, row, 2))
        assert np.ptp(xs) + 1 == pytest.approx(width * ppm, abs=2)
        left, right = xs < xs.mean() - 10, xs > xs.mean() + 10
        # Front: the body's +X is on screen right; side: its front (+Z) faces screen right.
        assert ys[right].min() < ys[left].min() - 0.2 * ppm


def test_twice_as_tall_body_is_twice_as_many_pixels_high_and_stands_on_the_same_line():
    pts, counts, idx = uv_sphere()
    base = pts * [0.25, 0.4, 0.2] + [0, 0.4, 0]
    tall = base * [1, 2, 1]
    img = render_views([PreviewBody("short", base), PreviewBody("tall", tall)], counts, idx,
                       views=("front",), pixels_per_metre=200, supersample=1)
    mask = body_mask(img)
    w0 = int(pv._layout([PreviewBody("short", base), PreviewBody("tall", tall)], ("front",),
                        200, None, True)["col_w"][0])
    h = []
    for part in (mask[:, :w0], mask[:, w0:]):
        ys = np.nonzero(part)[0]
        h.append((ys.min(), ys.max()))
    assert h[0][1] == h[1][1]  # same bottom row
    assert (h[1][1] - h[1][0] + 1) == pytest.approx(2 * (h[0][1] - h[0][0] + 1), abs=2)
    assert h[1][0] > pv._TOP - 2  # the tall one is not cut off at the top
    assert (h[1][1] - h[1][0] + 1) == pytest.approx(1.6 * 200, abs=2)


def test_height_px_sets_the_tallest_body_height():
    pts, counts, idx = uv_sphere()
    bodies = [PreviewBody("a", pts * [0.3, 0.9, 0.3]), PreviewBody("b", pts * [0.3, 0.6, 0.3])]
    img = render_views(bodies, counts, idx, views=("side",), height_px=300, supersample=1)
    ys = np.nonzero(body_mask(img))[0]
    assert np.ptp(ys) + 1 == pytest.approx(300, abs=2)


def test_feet_align_or_keep_world_heights():
    pts, counts, idx = box([-0.2, 0, -0.2], [0.2, 1, 0.2])
    bodies = [PreviewBody("floor", pts), PreviewBody("raised", pts + [0, 0.5, 0])]
    kw = dict(views=("front",), pixels_per_metre=100, supersample=1)
    aligned, world = (body_mask(render_views(bodies, counts, idx, align_feet=al, **kw)) for al in (True, False))
    w0 = aligned.shape[1] // 2
    assert np.nonzero(aligned[:, :w0])[0].max() == np.nonzero(aligned[:, w0:])[0].max()
    assert np.nonzero(world[:, :w0])[0].max() - np.nonzero(world[:, w0:])[0].max() == pytest.approx(50, abs=1)


def test_key_light_comes_from_the_upper_left():
    pts, counts, idx = uv_sphere()
    img = render_views([PreviewBody("s", pts * 0.5)], counts, idx, views="front",
                       pixels_per_metre=200, supersample=1).astype(int)
    ys, xs = np.nonzero(body_mask(img))
    cy, cx = int(ys.mean()), int(xs.mean())
    assert img[cy - 40, cx - 40].sum() > img[cy + 40, cx + 40].sum() + 60


def test_nearer_quad_hides_the_farther_one_in_the_render():
    # Q1 facing the camera at z = 0; Q2 tilted (shaded differently) either in front or behind.
    q1 = np.array([[-1, 0, 0], [0.2, 0, 0], [0.2, 1, 0], [-1, 1, 0]], float)

    def q2(z0):
        return np.array([[-0.2, 0, z0], [1, 0, z0], [1, 1, z0 + 0.6], [-0.2, 1, z0 + 0.6]], float)

    def render(z0):
        body = PreviewBody("q", np.concatenate([q1, q2(z0)]))
        return render_views([body], [4, 4], [0, 1, 2, 3, 4, 5, 6, 7], views=("front",),
                            pixels_per_metre=100, supersample=1)

    front, behind = render(0.3), render(-1.0)
    g = ground_rows(front)[0]
    row = g - 50
    cx = front.shape[1] // 2  # x = 0 lies in the overlap
    only_q1, only_q2 = cx - 70, cx + 70
    assert not np.array_equal(front[row, only_q1], front[row, only_q2])
    assert np.array_equal(front[row, cx], front[row, only_q2])
    assert np.array_equal(behind[row, cx], behind[row, only_q1])


# -- joints, labels, determinism ----------------------------------------------------------


def test_joints_are_drawn_on_top_of_the_body():
    pts, counts, idx = uv_sphere()
    pts = pts * [0.3, 0.8, 0.3] + [0, 0.8, 0]
    joints = np.array([[0, 0.4, 0], [0, 0.9, 0], [0, 1.3, 0]])  # inside the body
    parents = np.array([-1, 0, 1])
    kw = dict(views=("front",), pixels_per_metre=200, supersample=1)
    plain = render_views([PreviewBody("b", pts)], counts, idx, **kw)
    rigged = render_views([PreviewBody("b", pts, joints, parents)], counts, idx, **kw)
    is_joint = (rigged == pv.JOINT_COLOUR).all(axis=2)
    is_bone = (rigged == pv.BONE_COLOUR).all(axis=2)
    assert not (plain == pv.JOINT_COLOUR).all(axis=2).any()
    g = ground_rows(rigged)[0]
    cx = rigged.shape[1] // 2
    for y in (0.4, 0.9, 1.3):
        r = int(g - y * 200)
        assert is_joint[r - 1:r + 2, cx - 1:cx + 2].any()
    assert is_bone[int(g - 0.65 * 200), cx - 2:cx + 3].any()  # between joints 0 and 1


def test_labels_are_drawn_under_each_body():
    pts, counts, idx = box([-0.2, 0, -0.1], [0.2, 1, 0.1])
    kw = dict(views=("front",), pixels_per_metre=100, supersample=1)
    img = render_views([PreviewBody("thin", pts), PreviewBody("fat 38 %", pts * [2, 1, 2])], counts, idx, **kw)
    g = ground_rows(img)[0]
    ink = (img[g + 2:] == pv.TEXT_COLOUR).all(axis=2)
    cols = np.nonzero(ink.any(axis=0))[0]
    w0 = int(pv._layout([PreviewBody("thin", pts), PreviewBody("fat 38 %", pts * [2, 1, 2])], ("front",),
                        100, None, True)["col_w"][0])
    assert (cols < w0).any() and (cols >= w0).any()
    assert ink.sum() == text_mask("thin").sum() + text_mask("fat 38 %").sum()


def test_font_covers_the_label_alphabet():
    for ch in "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.:%=+ ()":
        assert ch in GLYPHS and GLYPHS[ch].shape == (GLYPH_H, 5)
    assert text_mask("a~", 2).shape == (14, 22)
    assert np.array_equal(text_mask("a"), text_mask("A"))
    assert np.array_equal(text_mask("~")[:, :10], text_mask("?")[:, :10])


def test_render_is_deterministic():
    pts, counts, idx = uv_sphere(20, 24)
    bodies = [PreviewBody("a", pts * 0.5 + [0, 0.5, 0], np.zeros((2, 3)), [-1, 0]), PreviewBody("b", pts)]
    a = encode_png(render_views(bodies, counts, idx, pixels_per_metre=120))
    b = encode_png(render_views(bodies, counts, idx, pixels_per_metre=120))
    assert a == b


# -- PNG ----------------------------------------------------------------------------------


@pytest.mark.parametrize("channels", [3, 4])
def test_png_round_trip_through_pillow(tmp_path, channels):
    image_mod = pytest.importorskip("PIL.Image")
    rng = np.random.default_rng(7)
    img = rng.integers(0, 256, (37, 53, channels), dtype=np.uint8)
    path = tmp_path / "x.png"
    write_png(path, img)
    with image_mod.open(path) as im:
        decoded = np.asarray(im)
    assert decoded.shape == img.shape and np.array_equal(decoded, img)
    assert [p.name for p in tmp_path.iterdir()] == ["x.png"]  # no temp file left behind


def test_rendered_png_round_trip_through_matplotlib(tmp_path):
    mpimg = pytest.importorskip("matplotlib.image")
    pts, counts, idx = uv_sphere(16, 20)
    img = render_views([PreviewBody("s", pts)], counts, idx, pixels_per_metre=60)
    path = tmp_path / "s.png"
    write_png(path, img)
    decoded = mpimg.imread(path)
    assert np.array_equal(np.round(decoded * 255).astype(np.uint8), img)
    assert path.read_bytes() == encode_png(img)


def test_write_png_replaces_an_existing_file(tmp_path):
    path = tmp_path / "p.png"
    path.write_bytes(b"old")
    write_png(path, np.zeros((2, 3, 3), np.uint8))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# -- errors -------------------------------------------------------------------------------


def _one_line(exc_info):
    msg = str(exc_info.value)
    assert msg and "\n" not in msg
    return msg


def test_errors_name_the_body():
    pts, counts, idx = box([0, 0, 0], [1, 1, 1])
    with pytest.raises(ParameterError) as e:
        render_views([], counts, idx)
    assert "no bodies" in _one_line(e)
    with pytest.raises(ParameterError) as e:
        render_views([PreviewBody("ok", pts), PreviewBody("short_one", pts[:7])], counts, idx)
    assert "short_one" in _one_line(e)
    bad = pts.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ParameterError) as e:
        render_views([PreviewBody("ok", pts), PreviewBody("nan_body", bad)], counts, idx)
    assert "nan_body" in _one_line(e)
    with pytest.raises(ParameterError) as e:
        render_views([PreviewBody("j", pts, np.zeros((2, 3)), [-1, 5])], counts, idx)
    assert "'j'" in _one_line(e)


def test_errors_for_bad_topology_views_scale_and_images(tmp_path):
    pts, counts, idx = box([0, 0, 0], [1, 1, 1])
    body = [PreviewBody("b", pts)]
    for kwargs in (dict(views=("top",)), dict(views=()), dict(pixels_per_metre=-1.0),
                   dict(height_px=0), dict(height_px=2.5), dict(pixels_per_metre="big"),
                   dict(pixels_per_metre=float("nan")), dict(supersample=0), dict(pixels_per_metre=1e6)):
        with pytest.raises(ParameterError) as e:
            render_views(body, counts, idx, **kwargs)
        _one_line(e)
    with pytest.raises(ParameterError):
        render_views(body, counts, idx[:-1])
    with pytest.raises(ParameterError):
        render_views(body, counts, np.where(idx == 7, 8, idx))
    with pytest.raises(ParameterError):
        encode_png(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(OutputError) as e:
        write_png(tmp_path / "missing" / "x.png", np.zeros((2, 2, 3), np.uint8))
    _one_line(e)
