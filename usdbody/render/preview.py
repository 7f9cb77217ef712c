"""A headless numpy z-buffer renderer for shaded front/side previews of bodies, and a PNG writer."""

from __future__ import annotations

import math
import os
import struct
import zlib
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ._font import GLYPH_H, draw_text, text_size
from ..atomic import write_bytes
from ..errors import OutputError, ParameterError

BACKGROUND = np.array([0.925, 0.925, 0.92])  # light grey, sRGB 0..1
GROUND_COLOUR = (150, 150, 150)
TEXT_COLOUR = (45, 45, 50)
TITLE_COLOUR = (120, 120, 125)
ALBEDO = np.array([0.74, 0.55, 0.44])  # warm clay, linear 0..1
BONE_COLOUR = (20, 90, 200)
JOINT_COLOUR = (225, 60, 20)

# View-space lights (x right, y up, z towards the camera): a key light from the
# upper left front, a weaker fill from the right and a rim term that brightens
# grazing normals so the silhouette reads against the background.
AMBIENT = 0.12
LIGHTS = ((np.array([-0.60, 0.50, 0.60]), 0.90), (np.array([0.75, 0.00, 0.35]), 0.22))
RIM = 0.15
OUTLINE_SHADE = 0.55   # contour pixels are darkened by this factor
OUTLINE_DEPTH = 0.04   # metres of depth step that count as a contour

# Camera frames as rows (screen right, screen up, towards camera) in world space.
# Front: camera on +Z looking along -Z.  Side: camera on -X looking along +X, so
# the body's front (+Z) faces screen right.
VIEWS = {
    "front": np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    "side": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
}

DEFAULT_PIXELS_PER_METRE = 250.0
MAX_PIXELS = 40_000_000  # of the supersampled raster of one panel, and of the final image
_PAD = 20           # horizontal pixels left and right of a body in its column
_TOP = 34           # pixels above the tallest body (holds the row title)
_LABEL_SCALE = 2
_LABEL_GAP = 10     # pixels between the ground line and the label
_CHUNK = 1 << 16    # candidate pixels rasterised per batch (bounds memory)
_EPS = 1e-9         # inclusive edge test so shared edges leave no cracks


@dataclass(frozen=True, eq=False)
class PreviewBody:
    """One body to draw.

    label : str, drawn under the body (``\\n`` starts a new line).
    points : (n_vertices, 3) float64, metres, +Y up, facing +Z.
    joints : (n_joints, 3) float64 or None, joint centres in the same space.
    joint_parents : (n_joints,) int64 or None, parent index per joint, -1 for roots.
    joint_drawn : (n_joints,) bool or None (all): joints to draw; a bone is drawn when both its
        ends are. Hide joints that move no vertex (MakeHuman's Root, at the floor).
    """

    label: str
    points: np.ndarray
    joints: np.ndarray | None = None
    joint_parents: np.ndarray | None = None
    joint_drawn: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "label", str(self.label))
        try:
            object.__setattr__(self, "points", np.asarray(self.points, dtype=np.float64))
            if self.joints is not None:
                object.__setattr__(self, "joints", np.asarray(self.joints, dtype=np.float64))
            if self.joint_parents is not None:
                object.__setattr__(self, "joint_parents", np.asarray(self.joint_parents, dtype=np.int64))
            if self.joint_drawn is not None:
                object.__setattr__(self, "joint_drawn", np.asarray(self.joint_drawn, dtype=bool))
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"body {self.label!r}: points or joints are not "
                                 f"numeric arrays ({exc})") from None


def triangulate(face_vertex_counts, face_vertex_indices, n_vertices: int) -> np.ndarray:
    """Fan-triangulate polygons.

    face_vertex_counts : (n_faces,) int, each >= 3; face_vertex_indices : (sum(counts),) int
    in [0, n_vertices).  Returns (n_triangles, 3) int64 with n_triangles = sum(counts - 2).
    """
    counts = np.asarray(face_vertex_counts, dtype=np.int64).ravel()
    indices = np.asarray(face_vertex_indices, dtype=np.int64).ravel()
    if counts.size == 0:
        raise ParameterError("the mesh has no faces")
    if counts.min() < 3:
        raise ParameterError(f"face vertex counts must be >= 3, found {int(counts.min())}")
    if int(counts.sum()) != indices.size:
        raise ParameterError(f"face vertex counts sum to {int(counts.sum())} "
                             f"but there are {indices.size} face vertex indices")
    if indices.min() < 0 or indices.max() >= n_vertices:
        raise ParameterError(f"face vertex indices must lie in [0, {n_vertices}), "
                             f"found {int(indices.min())}..{int(indices.max())}")
    starts = np.cumsum(counts) - counts
    n_tri = counts - 2
    face = np.repeat(np.arange(counts.size), n_tri)
    k = np.arange(int(n_tri.sum())) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri) + 1
    first = starts[face]
    return np.stack([indices[first], indices[first + k], indices[first + k + 1]], axis=1)


def vertex_normals(points: np.ndarray, tris: np.ndarray) -> tuple:
    """Area-weighted vertex normals and unit face normals.

    points : (n, 3); tris : (t, 3).  Returns ((n, 3) unit vertex normals, zero where
    undefined; (t, 3) unit face normals, zero for degenerate triangles).
    """
    p0, p1, p2 = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    face = np.cross(p1 - p0, p2 - p0)  # length = 2 * area, so the sum is area-weighted
    idx = tris.ravel()
    acc = np.stack([np.bincount(idx, np.repeat(face[:, c], 3), minlength=len(points))
                    for c in range(3)], axis=1)
    return _unit(acc), _unit(face)


def _unit(v: np.ndarray) -> np.ndarray:
    """(k, 3) vectors scaled to unit length; zero vectors stay zero."""
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def rasterise(xy: np.ndarray, depth: np.ndarray, tris: np.ndarray, height: int, width: int) -> tuple:
    """Z-buffer triangles onto a (height, width) grid, sampling pixel centres.

    xy : (n, 2) pixel coordinates (x right, y down; pixel (r, c) has its centre at
    (c + 0.5, r + 0.5)); depth : (n,) smaller is nearer; tris : (t, 3).
    Returns (tri_id (height, width) int64, -1 where empty; bary (height, width, 3)
    float64 barycentric weights of the visible triangle's vertices).  Ties in depth
    go to the lower triangle index, so the result is deterministic.
    """
    t = _triangle_setup(xy, depth, tris, height, width)
    pix_l, z_l, tri_l, b1_l, b2_l = [], [], [], [], []
    for start, stop in _chunks(t["count"]):
        for arr, out in zip(_fragments(t, start, stop, width), (pix_l, z_l, tri_l, b1_l, b2_l)):
            out.append(arr)
    tri_id = np.full(height * width, -1, dtype=np.int64)
    bary = np.zeros((height * width, 3))
    if pix_l:
        pix = np.concatenate(pix_l)
        win = _nearest_fragments(pix, np.concatenate(z_l), height * width)
        b1, b2 = np.concatenate(b1_l)[win], np.concatenate(b2_l)[win]
        tri_id[pix[win]] = np.concatenate(tri_l)[win]
        bary[pix[win]] = np.stack([1.0 - b1 - b2, b1, b2], axis=1)
    return tri_id.reshape(height, width), bary.reshape(height, width, 3)


def _nearest_fragments(pix: np.ndarray, z: np.ndarray, n_pixels: int) -> np.ndarray:
    """Indices into the (f,) fragments ``pix``/``z`` of the nearest one per pixel, the
    lowest index among equal depths (fragments come in triangle order)."""
    zbuf = np.full(n_pixels, np.inf)
    np.minimum.at(zbuf, pix, z)  # unbuffered, so repeated pixels all count
    tied = np.flatnonzero(z == zbuf[pix])
    first = np.full(n_pixels, len(pix), dtype=np.int64)
    np.minimum.at(first, pix[tied], tied)
    return first[first < len(pix)]


def _chunks(count: np.ndarray) -> list:
    """Split (t,) candidate counts into consecutive (start, stop) triangle ranges of
    about _CHUNK candidates each (a single larger triangle gets a range of its own)."""
    cs = np.cumsum(count)
    if len(cs) == 0 or cs[-1] == 0:
        return []
    stops = np.searchsorted(cs, np.arange(_CHUNK, cs[-1], _CHUNK), side="right")
    stops = np.unique(np.r_[stops[stops > 0], len(cs)])
    return list(zip(np.r_[0, stops[:-1]].tolist(), stops.tolist()))


def _triangle_setup(xy, depth, tris, height, width) -> dict:
    """Per-triangle rasterisation constants, each (t,): origin, edge vectors / area,
    depth deltas, clipped pixel bounding box (x0, x1, y0, ny rows, 0 if degenerate)
    and ``count``, the bounding box's pixel count (an upper bound on fragments)."""
    x, y = xy[:, 0][tris], xy[:, 1][tris]
    z = depth[tris]
    e1x, e1y = x[:, 1] - x[:, 0], y[:, 1] - y[:, 0]
    e2x, e2y = x[:, 2] - x[:, 0], y[:, 2] - y[:, 0]
    area2 = e1x * e2y - e2x * e1y
    ok = np.abs(area2) > 1e-12
    inv = np.divide(1.0, area2, out=np.zeros_like(area2), where=ok)
    x0 = np.clip(np.ceil(x.min(axis=1) - 0.5), 0, width)
    x1 = np.clip(np.floor(x.max(axis=1) - 0.5), -1, width - 1)
    y0 = np.clip(np.ceil(y.min(axis=1) - 0.5), 0, height)
    y1 = np.clip(np.floor(y.max(axis=1) - 0.5), -1, height - 1)
    nx = np.maximum(x1 - x0 + 1, 0)
    ny = np.where(ok & (nx > 0), np.maximum(y1 - y0 + 1, 0), 0).astype(np.int64)
    return dict(ox=x[:, 0], oy=y[:, 0], e1x=e1x * inv, e1y=e1y * inv, e2x=e2x * inv, e2y=e2y * inv,
                z0=z[:, 0], dz1=z[:, 1] - z[:, 0], dz2=z[:, 2] - z[:, 0],
                x0=x0, x1=x1, y0=y0, ny=ny, count=(nx * ny).astype(np.int64))


def _row_spans(t: dict, start: int, stop: int) -> tuple:
    """Scanline spans of triangles start..stop-1: for every (triangle, pixel row) of
    their bounding boxes, the columns whose centres can lie inside (slightly widened,
    the exact test follows).  Returns (r,) arrays: triangle, row, first column, width.
    """
    ny = t["ny"][start:stop]
    tri = np.repeat(np.arange(start, stop), ny)
    row = t["y0"][tri] + (np.arange(len(tri)) - np.repeat(np.cumsum(ny) - ny, ny))
    dy = row + 0.5 - t["oy"][tri]
    # Along the row each barycentric is linear in u = X - ox: b = a * u + c >= 0.
    a1, a2 = t["e2y"][tri], -t["e1y"][tri]
    c1, c2 = -dy * t["e2x"][tri], dy * t["e1x"][tri]
    lo = np.full(len(tri), -np.inf)
    hi = np.full(len(tri), np.inf)
    for a, c in ((a1, c1), (a2, c2), (-a1 - a2, 1.0 - c1 - c2)):
        bound = np.divide(-_EPS - c, a, out=np.zeros_like(a), where=a != 0)
        lo = np.where(a > 0, np.maximum(lo, bound), lo)
        hi = np.where(a < 0, np.minimum(hi, bound), hi)
        hi = np.where((a == 0) & (c < -_EPS), -np.inf, hi)
    ox = t["ox"][tri]
    first = np.maximum(np.ceil(np.maximum(ox + lo, -1.0) - 0.5 - 1e-6), t["x0"][tri])
    last = np.minimum(np.floor(np.minimum(ox + hi, 1e9) - 0.5 + 1e-6), t["x1"][tri])
    return tri, row, first, np.maximum(last - first + 1, 0).astype(np.int64)


def _fragments(t: dict, start: int, stop: int, width: int) -> tuple:
    """Covered fragments of triangles start..stop-1.

    Returns five (f,) arrays: flat pixel index, depth, triangle index, b1, b2.
    """
    tri_r, row, first, n = _row_spans(t, start, stop)
    tri = np.repeat(tri_r, n)
    px = np.repeat(first, n) + (np.arange(len(tri)) - np.repeat(np.cumsum(n) - n, n))
    py = np.repeat(row, n)
    fx = px + 0.5 - t["ox"][tri]
    fy = py + 0.5 - t["oy"][tri]
    b1 = fx * t["e2y"][tri] - fy * t["e2x"][tri]
    b2 = fy * t["e1x"][tri] - fx * t["e1y"][tri]
    inside = (b1 >= -_EPS) & (b2 >= -_EPS) & (b1 + b2 <= 1.0 + _EPS)
    tri, b1, b2 = tri[inside], b1[inside], b2[inside]
    z = t["z0"][tri] + b1 * t["dz1"][tri] + b2 * t["dz2"][tri]
    return (py[inside] * width + px[inside]).astype(np.int64), z, tri, b1, b2


def shade(tri_id: np.ndarray, bary: np.ndarray, tris: np.ndarray, normals: np.ndarray,
          face_normals: np.ndarray) -> np.ndarray:
    """Lambert-shade visible pixels with the fixed view-space lights.

    tri_id : (h, w) int, -1 empty; bary : (h, w, 3); tris : (t, 3); normals : (n, 3)
    and face_normals : (t, 3), both in view space.  Returns (h, w, 3) float sRGB in
    [0, 1] with the background where empty.  Faces turned away from the camera are
    lit from their back side, so inside-out meshes still read.
    """
    out = np.broadcast_to(BACKGROUND, tri_id.shape + (3,)).copy()
    hit = np.flatnonzero(tri_id.ravel() >= 0)
    t = tri_id.ravel()[hit]
    b = bary.reshape(-1, 3)[hit]
    n = np.einsum("fk,fkc->fc", b, normals[tris[t]])
    n = _unit(n * np.where(face_normals[t, 2:3] < 0, -1.0, 1.0))
    light = np.full(len(t), AMBIENT)
    for direction, strength in LIGHTS:
        light += strength * np.clip(n @ (direction / np.linalg.norm(direction)), 0.0, None)
    light += RIM * (1.0 - np.clip(n[:, 2], 0.0, 1.0)) ** 3
    # Gamma-encode the linear albedo * light; the power of a product splits, so
    # only the scalar light needs a per-pixel power.
    gamma = 1.0 / 2.2
    encoded = np.minimum(ALBEDO ** gamma * (light ** gamma)[:, None], 1.0)
    out.reshape(-1, 3)[hit] = encoded
    return out


def _check_inputs(bodies, views, pixels_per_metre, height_px) -> None:
    """Raise ParameterError for an unusable body list, view list or scale."""
    if len(bodies) == 0:
        raise ParameterError("no bodies to render")
    bad = [v for v in views if v not in VIEWS]
    if not views or bad or len(set(views)) != len(views):
        raise ParameterError(f"views must be distinct names from {sorted(VIEWS)}, got {list(views)}")
    if height_px is None and not _positive(pixels_per_metre, integer=False):
        raise ParameterError(f"pixels_per_metre must be a positive number, got {pixels_per_metre!r}")
    if height_px is not None and not _positive(height_px, integer=True):
        raise ParameterError(f"height_px must be a positive integer, got {height_px!r}")
    n = bodies[0].points.shape[0] if bodies[0].points.ndim == 2 else -1
    for body in bodies:
        _check_body(body, n)


def _positive(value, integer: bool) -> bool:
    """Whether ``value`` is a finite number > 0 (and whole, if ``integer``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return False
    return math.isfinite(v) and v > 0 and (not integer or v == int(v))


def _check_body(body: PreviewBody, n_vertices: int) -> None:
    """Raise ParameterError naming ``body.label`` if its arrays are malformed."""
    p = body.points
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        raise ParameterError(f"body {body.label!r}: points must be (n, 3), got shape {p.shape}")
    if p.shape[0] != n_vertices:
        raise ParameterError(f"body {body.label!r} has {p.shape[0]} vertices, "
                             f"the first body has {n_vertices}")
    if not np.isfinite(p).all():
        raise ParameterError(f"body {body.label!r}: points contain NaN or infinity")
    j, par = body.joints, body.joint_parents
    if j is None:
        if par is not None:
            raise ParameterError(f"body {body.label!r}: joint_parents given without joints")
        return
    if j.ndim != 2 or j.shape[1] != 3:
        raise ParameterError(f"body {body.label!r}: joints must be (m, 3), got shape {j.shape}")
    if not np.isfinite(j).all():
        raise ParameterError(f"body {body.label!r}: joints contain NaN or infinity")
    if par is not None and (par.shape != (len(j),) or (par < -1).any() or (par >= len(j)).any()):
        raise ParameterError(f"body {body.label!r}: joint_parents must be ({len(j)},) "
                             f"indices in [-1, {len(j)})")
    if body.joint_drawn is not None and body.joint_drawn.shape != (len(j),):
        raise ParameterError(f"body {body.label!r}: joint_drawn must be ({len(j)},) booleans")


def _view_coords(body: PreviewBody, frame: np.ndarray) -> tuple:
    """Body points and joints (or None) in a view frame: ((n, 3), (m, 3) | None)."""
    pts = body.points @ frame.T
    if body.joints is None:
        return pts, None
    drawn = body.joints if body.joint_drawn is None else body.joints[body.joint_drawn]
    return pts, drawn @ frame.T


def _extent(pts: np.ndarray, joints) -> tuple:
    """(xmin, xmax, ymin, ymax) of (n, 3) view points and optional (m, 3) joints."""
    allp = pts if joints is None else np.concatenate([pts, joints])
    return allp[:, 0].min(), allp[:, 0].max(), allp[:, 1].min(), allp[:, 1].max()


def _layout(bodies, views, pixels_per_metre, height_px, align_feet) -> dict:
    """Common scale and panel geometry.

    Returns ppm (float), ground (n_bodies,) world height of each body's ground,
    centre (n_bodies, n_views) view-x shown at the column centre, col_w (n_bodies,)
    int column widths, ground_row (int, row of the ground line inside a panel),
    row_h (int) and label_h (int).
    """
    ext = np.array([[_extent(*_view_coords(b, VIEWS[v])) for v in views] for b in bodies])
    lows = ext[:, 0, 2]
    ground = lows if align_feet else np.full(len(bodies), lows.min())
    tallest = float((ext[:, 0, 3] - ground).max())
    if height_px is not None:
        if tallest <= 0:
            raise ParameterError("height_px needs bodies with a vertical extent")
        pixels_per_metre = float(height_px) / tallest
    ppm = float(pixels_per_metre)
    label_hw = np.array([text_size(b.label, _LABEL_SCALE) for b in bodies])
    body_w = ((ext[:, :, 1] - ext[:, :, 0]).max(axis=1) * ppm)
    col_w = np.ceil(np.maximum(body_w, label_hw[:, 1]) + 2 * _PAD).astype(np.int64)
    ground_row = _TOP + int(math.ceil(tallest * ppm))
    label_h = int(label_hw[:, 0].max())
    row_h = ground_row + 2 + _LABEL_GAP + label_h + _LABEL_GAP
    if row_h * len(views) * int(col_w.sum()) > MAX_PIXELS:
        raise ParameterError(f"the preview would be {int(col_w.sum())} x {row_h * len(views)} pixels; "
                             f"lower pixels_per_metre ({ppm:g})")
    centre = (ext[:, :, 0] + ext[:, :, 1]) / 2.0
    return dict(ppm=ppm, ground=ground, centre=centre, col_w=col_w,
                ground_row=ground_row, row_h=row_h, label_h=label_h)


def _to_pixels(v: np.ndarray, centre_x: float, ground: float, ppm: float, col_w: int,
               ground_row: int, ss: int = 1) -> np.ndarray:
    """(k, 3) view coordinates -> (k, 2) panel pixel coordinates at ``ss``x resolution."""
    u = (v[:, 0] - centre_x) * ppm + col_w / 2.0
    w = ground_row - (v[:, 1] - ground) * ppm
    return np.stack([u, w], axis=1) * ss


def _render_panel(pts, tris, frame, xy, width, height, ss) -> tuple:
    """Shade one body in one view, box-filtered from an ``ss``x supersampled raster.

    pts : (n, 3) world; xy : (n, 2) supersampled panel pixels.  Only the body's
    bounding box (plus a pixel) is rasterised.  Returns ((h, w, 3) float image,
    top row, left column) of that box inside the (height, width) panel.
    """
    lo = np.clip(np.floor(xy.min(axis=0) / ss).astype(np.int64) - 1, 0, [width, height])
    hi = np.clip(np.ceil(xy.max(axis=0) / ss).astype(np.int64) + 1, lo, [width, height])
    (c0, r0), (c1, r1) = lo.tolist(), hi.tolist()
    normals, face_normals = vertex_normals(pts, tris)
    depth = -(pts @ frame[2])  # distance along the viewing direction
    tri_id, bary = rasterise(xy - lo * ss, depth, tris, (r1 - r0) * ss, (c1 - c0) * ss)
    img = shade(tri_id, bary, tris, normals @ frame.T, face_normals @ frame.T)
    img[outline(tri_id, bary, tris, depth, ss)] *= OUTLINE_SHADE
    return _box_filter(img, ss), r0, c0


def _box_filter(img: np.ndarray, ss: int) -> np.ndarray:
    """Average ``ss`` x ``ss`` blocks: (h*ss, w*ss, 3) -> (h, w, 3).  Summing strided
    slices is several times faster than a mean over a 5-d reshape."""
    acc = np.zeros_like(img[::ss, ::ss])
    for dy in range(ss):
        for dx in range(ss):
            acc += img[dy::ss, dx::ss]
    return acc / (ss * ss)


def outline(tri_id: np.ndarray, bary: np.ndarray, tris: np.ndarray, depth: np.ndarray,
            step: int = 1) -> np.ndarray:
    """Contour pixels: (h, w) bool, set on covered pixels whose neighbour ``step`` pixels
    away (4 directions) is empty or nearer by more than OUTLINE_DEPTH metres.

    tri_id : (h, w) int, -1 empty; bary : (h, w, 3); tris : (t, 3); depth : (n,).
    Marking the farther side of a depth step outlines the nearer part (an arm in
    front of the torso) with a line about ``step`` pixels wide.
    """
    hit = tri_id >= 0
    z = np.full(tri_id.shape, -np.inf)  # empty counts as infinitely near: it always outlines
    z[hit] = np.einsum("fk,fk->f", bary[hit], depth[tris[tri_id[hit]]])
    edge = np.zeros_like(hit)
    pad = np.pad(z, step, constant_values=-np.inf)
    h, w = z.shape
    for dy, dx in ((-step, 0), (step, 0), (0, -step), (0, step)):
        near = pad[step + dy:step + dy + h, step + dx:step + dx + w]
        edge |= near < z - OUTLINE_DEPTH
    return edge & hit


def _disc_offsets(radius: float) -> np.ndarray:
    """(k, 2) integer (dx, dy) offsets of a filled disc."""
    r = int(math.ceil(radius))
    dy, dx = np.mgrid[-r:r + 1, -r:r + 1]
    keep = dx * dx + dy * dy <= radius * radius + 0.25
    return np.stack([dx[keep], dy[keep]], axis=1)


def _splat(image: np.ndarray, centres: np.ndarray, radius: float, colour) -> None:
    """Paint discs of ``radius`` at (k, 2) pixel ``centres`` (x, y) into (H, W, 3) ``image``."""
    if len(centres) == 0:
        return
    c = np.floor(centres).astype(np.int64)
    p = (c[:, None, :] + _disc_offsets(radius)[None]).reshape(-1, 2)
    h, w = image.shape[:2]
    ok = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
    image[p[ok, 1], p[ok, 0]] = colour


def draw_skeleton(image: np.ndarray, uv: np.ndarray, parents, drawn=None) -> None:
    """Draw bones (joint to parent) and joint dots on top of (H, W, 3) ``image``.

    uv : (m, 2) pixel coordinates; parents : (m,) int or None; drawn : (m,) bool or None (all).
    """
    drawn = np.ones(len(uv), dtype=bool) if drawn is None else np.asarray(drawn, dtype=bool)
    if parents is not None:
        child = np.flatnonzero((parents >= 0) & drawn)
        child = child[drawn[parents[child]]]
        a, b = uv[child], uv[parents[child]]
        # Two dots per pixel of bone length leave no gaps in a 1-pixel-radius line.
        steps = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) * 2), 1).astype(np.int64)
        seg = np.repeat(np.arange(len(child)), steps + 1)
        s = (np.arange(len(seg)) - np.repeat(np.cumsum(steps + 1) - steps - 1, steps + 1)) / steps[seg]
        _splat(image, a[seg] + (b[seg] - a[seg]) * s[:, None], 1.0, BONE_COLOUR)
    _splat(image, uv[drawn], 3.2, (255, 255, 255))
    _splat(image, uv[drawn], 2.2, JOINT_COLOUR)


def render_views(bodies: Sequence[PreviewBody], face_vertex_counts, face_vertex_indices,
                 views=("front", "side"), pixels_per_metre: float = DEFAULT_PIXELS_PER_METRE,
                 height_px: int | None = None, *, align_feet: bool = True,
                 supersample: int = 2) -> np.ndarray:
    """Draw every body in every view at one common scale.

    Layout: one row per view (titled at its top left), one column per body, the
    label under each body in every row, all feet on one ground line per row.
    The bodies share the topology ``face_vertex_counts`` (n_faces,) and
    ``face_vertex_indices`` (sum(counts),).  Joints, when a body has them, are drawn
    on top without depth test.  ``height_px``, if given, overrides
    ``pixels_per_metre`` so that the tallest body is that many pixels tall.
    ``align_feet`` stands each body's lowest point on the ground line; otherwise
    all share the lowest point of any body.  ``supersample`` (>= 1) antialiases.
    Returns an (H, W, 3) uint8 image.
    """
    bodies = list(bodies)
    views = (views,) if isinstance(views, str) else tuple(views)
    _check_inputs(bodies, views, pixels_per_metre, height_px)
    if not _positive(supersample, integer=True):
        raise ParameterError(f"supersample must be a positive integer, got {supersample}")
    ss = int(supersample)
    tris = triangulate(face_vertex_counts, face_vertex_indices, bodies[0].points.shape[0])
    lay = _layout(bodies, views, pixels_per_metre, height_px, align_feet)
    if lay["row_h"] * ss * int(lay["col_w"].max()) * ss > MAX_PIXELS:
        raise ParameterError("the supersampled panels are too large; lower supersample or pixels_per_metre")
    image = np.empty((lay["row_h"] * len(views), int(lay["col_w"].sum()), 3), dtype=np.uint8)
    image[:] = np.round(BACKGROUND * 255).astype(np.uint8)
    for r, view in enumerate(views):
        _draw_row(image, r, view, bodies, tris, lay, ss)
    return image


def _draw_row(image, r, view, bodies, tris, lay, ss) -> None:
    """Render row ``r`` (one view of every body) into the (H, W, 3) uint8 ``image``."""
    frame = VIEWS[view]
    top, gr = r * lay["row_h"], lay["ground_row"]
    image[top + gr:top + gr + 2, :] = GROUND_COLOUR
    left = 0
    for b, body in enumerate(bodies):
        w = int(lay["col_w"][b])
        args = (lay["centre"][b, r], lay["ground"][b], lay["ppm"], w, gr)
        xy = _to_pixels(body.points @ frame.T, *args, ss=ss)
        sub, r0, c0 = _render_panel(body.points, tris, frame, xy, w, gr, ss)
        image[top + r0:top + r0 + sub.shape[0], left + c0:left + c0 + sub.shape[1]] = \
            np.round(sub * 255).astype(np.uint8)
        if body.joints is not None:
            uv = _to_pixels(body.joints @ frame.T, *args)
            draw_skeleton(image[top:top + gr + _LABEL_GAP, left:left + w], uv, body.joint_parents, body.joint_drawn)
        draw_text(image, body.label, top + gr + 2 + _LABEL_GAP, left + w // 2, TEXT_COLOUR, _LABEL_SCALE)
        left += w
    title_scale = 2
    draw_text(image, view, top + (_TOP - GLYPH_H * title_scale) // 2,
              8 + text_size(view, title_scale)[1] // 2, TITLE_COLOUR, title_scale)


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an (H, W, 3) RGB or (H, W, 4) RGBA uint8 image (8 bit, no interlace)."""
    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] not in (3, 4) or 0 in a.shape[:2]:
        raise ParameterError(f"a PNG needs a non-empty (H, W, 3|4) uint8 image, got {a.dtype} {a.shape}")
    h, w, c = a.shape
    raw = np.zeros((h, 1 + w * c), dtype=np.uint8)  # leading 0 = filter type None per scanline
    raw[:, 1:] = a.reshape(h, w * c)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", w, h, 8, 2 if c == 3 else 6, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), 6)) + chunk(b"IEND", b""))


def write_png(path, image: np.ndarray) -> None:
    """Write (H, W, 3|4) uint8 ``image`` to ``path`` atomically (temp file + os.replace)."""
    data = encode_png(image)
    try:
        write_bytes(path, data)
    except OSError as exc:
        raise OutputError(f"cannot write {os.fspath(path)}: {exc.strerror or exc}") from None
