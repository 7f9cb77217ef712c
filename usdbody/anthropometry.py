"""Body measurements on the template topology: stature, tape girths, hip-to-waist ratio and Hodgdon fat %."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

from .errors import InputError, ParameterError, TopologyError
from .types import SEXES

MEASUREMENT_FIELDS = (
    "stature_cm",
    "neck_cm",
    "waist_cm",
    "abdomen_cm",
    "hip_cm",
    "chest_cm",
    "thigh_cm",
    "upper_arm_cm",
    "calf_cm",
    "hip_waist_ratio",
    "fat_percent",
)
GIRTH_NAMES = ("neck", "waist", "abdomen", "hip", "chest", "thigh", "upper_arm", "calf")
LANDMARKS_FORMAT = "usdbody.landmarks/1"
UP = np.array([0.0, 1.0, 0.0])
_CM_PER_INCH = 2.54
# A cross-section whose hull encloses less than this (m^2) cannot be a body part.
_MIN_SECTION_AREA = 1e-8


# ----------------------------------------------------------------------------- landmark data


def _ranges_to_indices(ranges, what):
    """[[first, last], ...] inclusive ranges or plain ints -> sorted unique (n,) int64."""
    out = []
    for r in ranges:
        if isinstance(r, (list, tuple)):
            if len(r) != 2 or int(r[0]) > int(r[1]):
                raise ParameterError(f"{what}: range {r!r} is not [first, last] with first <= last")
            out.append(np.arange(int(r[0]), int(r[1]) + 1))
        else:
            out.append(np.array([int(r)]))
    return np.unique(np.concatenate(out)) if out else np.zeros(0, np.int64)


def _indices_to_ranges(idx):
    """(n,) sorted unique ints -> [[first, last], ...] inclusive ranges."""
    idx = np.asarray(idx, np.int64)
    if idx.size == 0:
        return []
    breaks = np.nonzero(np.diff(idx) != 1)[0]
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [idx.size - 1]])
    return [[int(idx[s]), int(idx[e])] for s, e in zip(starts, ends)]


def _frozen_ints(a):
    arr = np.array(a, dtype=np.int64, copy=True).reshape(-1)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class GirthLandmark:
    """How one tape girth is placed on the template.

    The plane point at fraction f is ``mean(points[from]) + f * (mean(points[to]) - mean(points[from]))``;
    ``samples`` fractions evenly spaced over ``fractions`` are tried and ``pick`` ("min" or "max")
    keeps one (one sample: the plane at ``fractions[0]``). The normal is the up axis or the direction
    between the means of two vertex sets. Only polygons whose vertices all lie in ``region`` are cut,
    and of the loops in that cut the tape takes the one around the seed: the mean of ``seed`` vertices
    projected along the normal, or the plane point itself when ``seed`` is empty.

    name, description, region : str
    from_vertices, to_vertices, seed : (k,) int64 vertex indices
    normal_from, normal_to : (k,) int64, both empty for the up axis
    fractions : (f0, f1) floats; samples : int; pick : "min" or "max"
    """

    name: str
    description: str
    region: str
    from_vertices: np.ndarray
    to_vertices: np.ndarray
    fractions: tuple
    samples: int
    pick: str
    normal_from: np.ndarray
    normal_to: np.ndarray
    seed: np.ndarray

    def __post_init__(self):
        for f in ("from_vertices", "to_vertices", "normal_from", "normal_to", "seed"):
            object.__setattr__(self, f, _frozen_ints(getattr(self, f)))
        object.__setattr__(self, "fractions", tuple(float(x) for x in self.fractions))
        where = f"landmark {self.name!r}"
        if len(self.fractions) != 2:
            raise ParameterError(f"{where}: fractions must be [f0, f1], got {self.fractions!r}")
        if int(self.samples) < 1:
            raise ParameterError(f"{where}: samples must be >= 1, got {self.samples!r}")
        if self.pick not in ("min", "max"):
            raise ParameterError(f"{where}: pick must be 'min' or 'max', got {self.pick!r}")
        if self.from_vertices.size == 0 or self.to_vertices.size == 0:
            raise ParameterError(f"{where}: 'from' and 'to' need at least one vertex each")
        if (self.normal_from.size == 0) != (self.normal_to.size == 0):
            raise ParameterError(f"{where}: normal needs both 'from' and 'to' vertices, or 'up'")

    @property
    def uses_up_normal(self) -> bool:
        return self.normal_from.size == 0

    def to_dict(self) -> dict:
        normal = "up" if self.uses_up_normal else {"from": self.normal_from.tolist(), "to": self.normal_to.tolist()}
        d = {"description": self.description, "region": self.region, "from": self.from_vertices.tolist(),
             "to": self.to_vertices.tolist(), "fractions": list(self.fractions), "samples": int(self.samples),
             "pick": self.pick, "normal": normal}
        if self.seed.size:
            d["seed"] = self.seed.tolist()
        return d

    @classmethod
    def from_dict(cls, name: str, d: Mapping) -> "GirthLandmark":
        try:
            normal = d.get("normal", "up")
            nf, nt = ([], []) if normal == "up" else (normal["from"], normal["to"])
            return cls(name, str(d.get("description", "")), str(d["region"]), d["from"], d["to"],
                       d.get("fractions", (0.0, 0.0)), int(d.get("samples", 1)), str(d.get("pick", "max")),
                       nf, nt, d.get("seed", []))
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError(f"landmark {name!r}: malformed entry ({exc!r})") from exc


@dataclass(frozen=True, eq=False)
class Landmarks:
    """Measuring landmarks defined on one template topology.

    n_vertices : int, the template's vertex count
    regions : mapping name -> (k,) int64 sorted vertex indices
    girths : mapping girth name -> GirthLandmark, one per GIRTH_NAMES
    info : mapping of provenance strings
    """

    n_vertices: int
    regions: Mapping
    girths: Mapping
    info: Mapping

    def __post_init__(self):
        regions = {str(k): _frozen_ints(v) for k, v in dict(self.regions).items()}
        object.__setattr__(self, "regions", MappingProxyType(regions))
        object.__setattr__(self, "girths", MappingProxyType(dict(self.girths)))
        object.__setattr__(self, "info", MappingProxyType(dict(self.info or {})))
        n = int(self.n_vertices)
        missing = [g for g in GIRTH_NAMES if g not in self.girths]
        if missing:
            raise ParameterError(f"landmarks: girths {missing} missing; required {list(GIRTH_NAMES)}")
        for name, idx in regions.items():
            if idx.size == 0 or idx.min() < 0 or idx.max() >= n:
                raise ParameterError(f"landmarks: region {name!r} must hold vertex indices in [0, {n - 1}]")
        for g in self.girths.values():
            if g.region not in regions:
                raise ParameterError(
                    f"landmark {g.name!r}: region {g.region!r} unknown; defined: {sorted(regions)}"
                )
            for f in ("from_vertices", "to_vertices", "normal_from", "normal_to", "seed"):
                idx = getattr(g, f)
                if idx.size and (idx.min() < 0 or idx.max() >= n):
                    raise ParameterError(f"landmark {g.name!r}: {f} outside [0, {n - 1}]")

    def to_dict(self) -> dict:
        return {"format": LANDMARKS_FORMAT, "info": dict(self.info), "n_vertices": int(self.n_vertices),
                "regions": {k: _indices_to_ranges(v) for k, v in self.regions.items()},
                "girths": {k: g.to_dict() for k, g in self.girths.items()}}

    def to_json(self) -> str:
        text = json.dumps(self.to_dict(), indent=1)
        # Keep flat lists of numbers on one line so the file stays readable.
        return re.sub(r"\[\s+([-\d.,\s]+?)\s+\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text)

    @classmethod
    def from_dict(cls, d: Mapping) -> "Landmarks":
        if d.get("format") != LANDMARKS_FORMAT:
            raise ParameterError(f"landmarks: format {d.get('format')!r}, expected {LANDMARKS_FORMAT!r}")
        try:
            regions = {k: _ranges_to_indices(v, f"region {k!r}") for k, v in d["regions"].items()}
            girths = {k: GirthLandmark.from_dict(k, v) for k, v in d["girths"].items()}
            return cls(int(d["n_vertices"]), regions, girths, d.get("info", {}))
        except (KeyError, TypeError, AttributeError) as exc:
            raise ParameterError(f"landmarks: malformed document ({exc!r})") from exc

    @classmethod
    def from_json(cls, text: str) -> "Landmarks":
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError(f"landmarks: not valid JSON ({exc})") from exc
        return cls.from_dict(d)


def load_landmarks(path=None) -> Landmarks:
    """Landmarks from a JSON file; default: the package's data/landmarks.json (MakeHuman HM08 body)."""
    if path is None:
        text = resources.files("usdbody").joinpath("data/landmarks.json").read_text()
    else:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ParameterError(f"landmarks: cannot read {str(path)!r} ({exc.strerror})") from exc
    return Landmarks.from_json(text)


# ----------------------------------------------------------------------------- mesh cutting


class _RegionMesh:
    """The polygons of one vertex region, as edge and corner arrays ready for cutting.

    edge_a, edge_b : (n_edges,) int64 endpoint vertex indices
    corner_edge : (n_corners,) int64 local edge of each polygon corner, corners grouped by polygon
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


_MESH_CACHE: dict = {}


def _region_mesh(counts, indices, region) -> _RegionMesh:
    counts = np.ascontiguousarray(counts, np.int64)
    indices = np.ascontiguousarray(indices, np.int64)
    reg = None if region is None else np.ascontiguousarray(region, np.int64)
    key = (hash(counts.tobytes()), hash(indices.tobytes()), None if reg is None else hash(reg.tobytes()))
    mesh = _MESH_CACHE.get(key)
    if mesh is None:
        if len(_MESH_CACHE) > 64:
            _MESH_CACHE.clear()
        mesh = _MESH_CACHE[key] = _RegionMesh(counts, indices, reg)
    return mesh


def _plane_basis(normals):
    """normals (B, 3) unit -> u, v (B, 3) unit, completing a right-handed frame (u, v, n)."""
    ref = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    u = np.cross(normals, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(normals, u)


@dataclass(frozen=True)
class _Sections:
    """perimeter, area : (B, K) convex-hull perimeter and area (m, m^2); n_points : (B, K) int;
    open : (B, K) bool, the kept loop ends at the region's boundary (the plane meets an excluded part)."""

    perimeter: np.ndarray
    area: np.ndarray
    n_points: np.ndarray
    open: np.ndarray


def _cut(points, mesh, normals, levels, seeds, select_all=False) -> _Sections:
    """Convex hulls of plane sections of many bodies at many levels.

    points : (B, n_vertices, 3); normals : (B, 3) unit; levels : (B, K) plane offsets along the normal;
    seeds : (B, K, 3) a point in each plane, inside (or nearest to) the loop the tape goes around.
    With select_all the hull spans every loop of the section instead.
    """
    n_b, n_k = levels.shape
    if np.all(normals == UP):
        h = points[:, :, 1]
    else:
        h = np.einsum("bvc,bc->bv", points, normals)  # (B, n_vertices)
    ha, hb = h[:, mesh.edge_a], h[:, mesh.edge_b]
    # Only edges spanning some body's range of levels can cross a plane; cutting just those
    # keeps the (B, E, K) work proportional to the band being searched, not the region.
    lo, hi = levels.min(axis=1, keepdims=True), levels.max(axis=1, keepdims=True)
    cand = np.nonzero(np.any((np.maximum(ha, hb) >= lo) & (np.minimum(ha, hb) < hi), axis=0))[0]
    remap = np.full(mesh.edge_a.size, -1, np.int64)
    remap[cand] = np.arange(cand.size)
    corner_edge = remap[mesh.corner_edge]
    corner_edge = corner_edge[corner_edge >= 0]  # still grouped by polygon, in polygon order
    ha, hb = ha[:, cand], hb[:, cand]
    pa, pb = points[:, mesh.edge_a[cand]], points[:, mesh.edge_b[cand]]  # (B, E, 3)
    above_a = ha[:, :, None] >= levels[:, None, :]
    cross = above_a != (hb[:, :, None] >= levels[:, None, :])  # (B, E, K)
    b_i, e_i, k_i = np.nonzero(cross)
    node_of = np.full(cross.shape, -1, np.int64)
    node_of[b_i, e_i, k_i] = np.arange(b_i.size)
    t = (levels[b_i, k_i] - ha[b_i, e_i]) / (hb[b_i, e_i] - ha[b_i, e_i])
    xyz = pa[b_i, e_i] + t[:, None] * (pb[b_i, e_i] - pa[b_i, e_i])
    u_ax, v_ax = _plane_basis(normals)
    rel = xyz - seeds[b_i, k_i]
    uv = np.stack([np.einsum("nc,nc->n", rel, u_ax[b_i]), np.einsum("nc,nc->n", rel, v_ax[b_i])], 1)
    group = b_i * n_k + k_i
    n_groups = n_b * n_k

    group_open = np.zeros(n_groups, bool)
    if select_all:
        chosen = np.ones(b_i.size, bool)
    else:
        # A closed polygon crosses a plane an even number of times, so consecutive crossing
        # corners of one polygon, in (body, level, corner) order, pair up into section segments.
        cb, ck, cc = np.nonzero(cross[:, corner_edge, :].transpose(0, 2, 1))
        nodes = node_of[cb, corner_edge[cc], ck]
        s0, s1 = nodes[0::2], nodes[1::2]
        n_nodes = b_i.size
        graph = coo_matrix((np.ones(s0.size, np.int8), (s0, s1)), shape=(n_nodes, n_nodes))
        n_comp, label = connected_components(graph, directed=False)
        # Ray casting from the seed along +u: a loop around the seed is crossed an odd number of times.
        u0, v0, u1, v1 = uv[s0, 0], uv[s0, 1], uv[s1, 0], uv[s1, 1]
        straddle = (v0 > 0) != (v1 > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            u_hit = u0 + (0.0 - v0) * (u1 - u0) / (v1 - v0)
        hits = np.bincount(label[s0], weights=(straddle & (u_hit > 0)), minlength=n_comp)
        outside = (np.round(hits).astype(np.int64) % 2) == 0
        dist = np.full(n_comp, np.inf)
        np.minimum.at(dist, label, np.einsum("nc,nc->n", uv, uv))
        comp_group = np.zeros(n_comp, np.int64)
        comp_group[label] = group
        order = np.lexsort((dist, outside, comp_group))
        first = np.ones(order.size, bool)
        first[1:] = comp_group[order[1:]] != comp_group[order[:-1]]
        picked = np.zeros(n_comp, bool)
        picked[order[first]] = True
        chosen = picked[label]
        # Inside the region every crossed edge joins two segments; a chain end means the loop
        # runs into polygons outside the region.
        degree = np.bincount(s0, minlength=n_nodes) + np.bincount(s1, minlength=n_nodes)
        comp_open = np.zeros(n_comp, bool)
        comp_open[label[degree == 1]] = True
        group_open[comp_group[picked]] = comp_open[picked]

    perimeter = np.zeros(n_groups)
    area = np.zeros(n_groups)
    n_points = np.bincount(group[chosen], minlength=n_groups)
    order = np.argsort(group[chosen], kind="stable")
    sel_uv = uv[chosen][order]
    bounds = np.concatenate([[0], np.cumsum(n_points)])
    for g in np.nonzero(n_points >= 3)[0]:
        pts = sel_uv[bounds[g] : bounds[g + 1]]
        try:
            hull = ConvexHull(pts)
        except QhullError:
            continue  # collinear or coincident points: a section of zero area
        perimeter[g], area[g] = hull.area, hull.volume  # in 2-D qhull's "area" is the perimeter
    shape = (n_b, n_k)
    return _Sections(perimeter.reshape(shape), area.reshape(shape), n_points.reshape(shape),
                     group_open.reshape(shape))


def girth(points, counts, indices, plane_point, plane_normal, region=None, seed=None) -> float:
    """Tape girth (m): convex-hull perimeter of one mesh's section by one plane.

    points : (n_vertices, 3); counts : (n_faces,) polygon sizes; indices : (sum(counts),) vertex ids;
    plane_point, plane_normal : (3,); region : optional (k,) vertex ids, only polygons entirely inside
    are cut; seed : optional (3,) point: keep only the loop around it (or nearest to it), else the
    hull spans every loop in the plane. Raises InputError if the section encloses no area.
    """
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise TopologyError(f"girth: points must be (n_vertices, 3), got shape {p.shape}")
    n = np.asarray(plane_normal, np.float64).reshape(3)
    norm = np.linalg.norm(n)
    if not np.isfinite(norm) or norm == 0:
        raise ParameterError(f"girth: plane_normal {n.tolist()} must be a non-zero finite vector")
    n = n / norm
    q = np.asarray(plane_point, np.float64).reshape(3)
    s = q if seed is None else np.asarray(seed, np.float64).reshape(3)
    level = float(q @ n)
    s = s - (s @ n - level) * n
    mesh = _region_mesh(counts, indices, None if region is None else np.unique(region))
    sec = _cut(p[None], mesh, n[None], np.array([[level]]), s[None, None], select_all=seed is None)
    if sec.area[0, 0] < _MIN_SECTION_AREA:
        raise InputError(
            f"girth: the section by the plane through {q.tolist()} with normal {n.tolist()} "
            f"encloses {sec.area[0, 0]:.3g} m^2 over {int(sec.n_points[0, 0])} points; "
            f"expected a section of area > {_MIN_SECTION_AREA:g} m^2"
        )
    return float(sec.perimeter[0, 0])


# ----------------------------------------------------------------------------- body fat


def hodgdon_fat_percent(sex, height_cm, neck_cm, waist_cm=None, hip_cm=None, abdomen_cm=None, *, names=None):
    """Body fat % by the Hodgdon-Friedl (US DoD) circumference equations, inputs in cm.

    Women: 163.205 log10(waist + hip - neck) - 97.684 log10(height) - 78.387;
    men: 86.010 log10(abdomen - neck) - 70.041 log10(height) + 36.76, lengths in inches.
    sex : "female"/"male" or a sequence of them, (n,); lengths : scalars or (n,) arrays;
    names : optional (n,) body names for error messages. Returns a float for one body, else (n,) float64.
    """
    scalar = isinstance(sex, str)
    sexes = np.array([sex] if scalar else list(sex), dtype=object)
    bad = [s for s in sexes if s not in SEXES]
    if bad:
        raise ParameterError(f"hodgdon_fat_percent: sex {bad[0]!r} is not one of {list(SEXES)}")
    female = sexes == "female"

    def inches(name, v, needed):
        if v is None:
            if needed:
                raise ParameterError(f"hodgdon_fat_percent: {name} is required for the {needed} equation")
            return np.full(sexes.shape, np.nan)
        return np.broadcast_to(np.asarray(v, np.float64), sexes.shape) / _CM_PER_INCH

    h = inches("height_cm", height_cm, "female or male")
    neck = inches("neck_cm", neck_cm, "female or male")
    waist = inches("waist_cm", waist_cm, "female" if female.any() else "")
    hip = inches("hip_cm", hip_cm, "female" if female.any() else "")
    abdomen = inches("abdomen_cm", abdomen_cm, "male" if (~female).any() else "")
    span = np.where(female, waist + hip - neck, abdomen - neck)
    if np.any(~(h > 0)) or np.any(~(span > 0)):
        i = int(np.nonzero(~(h > 0) | ~(span > 0))[0][0])
        what = "waist + hip - neck" if female[i] else "abdomen - neck"
        who = f"body {names[i]!r}" if names is not None else f"body {i}"
        raise ParameterError(
            f"hodgdon_fat_percent: {who} has height {h[i] * _CM_PER_INCH:.4g} cm and "
            f"{what} = {span[i] * _CM_PER_INCH:.4g} cm; both must be > 0"
        )
    with np.errstate(invalid="ignore"):
        women = 163.205 * np.log10(span) - 97.684 * np.log10(h) - 78.387
        men = 86.010 * np.log10(span) - 70.041 * np.log10(h) + 36.76
    out = np.where(female, women, men)
    return float(out[0]) if scalar and np.ndim(height_cm) == 0 else out


# ----------------------------------------------------------------------------- measuring bodies


@dataclass(frozen=True, eq=False)
class Measurements:
    """Measurements of n bodies: names, sexes (n,) tuples and one (n,) float64 array per field.

    Lengths in cm; hip_waist_ratio = hip / waist; fat_percent by Hodgdon-Friedl.
    """

    names: tuple
    sexes: tuple
    stature_cm: np.ndarray
    neck_cm: np.ndarray
    waist_cm: np.ndarray
    abdomen_cm: np.ndarray
    hip_cm: np.ndarray
    chest_cm: np.ndarray
    thigh_cm: np.ndarray
    upper_arm_cm: np.ndarray
    calf_cm: np.ndarray
    hip_waist_ratio: np.ndarray
    fat_percent: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "sexes", tuple(str(s) for s in self.sexes))
        for f in MEASUREMENT_FIELDS:
            a = np.array(getattr(self, f), np.float64, copy=True).reshape(-1)
            if a.shape != (len(self.names),):
                raise ParameterError(f"Measurements: {f} has {a.size} values for {len(self.names)} bodies")
            a.setflags(write=False)
            object.__setattr__(self, f, a)

    def __len__(self) -> int:
        return len(self.names)

    def column(self, field: str) -> np.ndarray:
        """(n,) float64 values of one of MEASUREMENT_FIELDS."""
        if field not in MEASUREMENT_FIELDS:
            raise ParameterError(f"measurement {field!r} is unknown; fields: {', '.join(MEASUREMENT_FIELDS)}")
        return getattr(self, field)

    def as_records(self) -> list:
        """One dict per body: name, sex and every field as a float."""
        return [
            {"name": n, "sex": s, **{f: float(getattr(self, f)[i]) for f in MEASUREMENT_FIELDS}}
            for i, (n, s) in enumerate(zip(self.names, self.sexes))
        ]


def _check_bodies(points, n_vertices, names):
    """points: (B, n, 3) array or sequence of (n, 3) -> (B, n, 3) float64, names (B,) tuple."""
    if isinstance(points, np.ndarray) and points.ndim == 2:
        points = points[None]
    bodies = [np.asarray(p, np.float64) for p in points]
    if names is None:
        names = tuple(f"body_{i}" for i in range(len(bodies)))
    else:
        names = (str(names),) if isinstance(names, str) else tuple(str(n) for n in names)
        if len(names) != len(bodies):
            raise ParameterError(f"measure: {len(names)} names for {len(bodies)} bodies")
    if not bodies:
        raise ParameterError("measure: no bodies given; expected points of shape (n_bodies, n_vertices, 3)")
    for name, p in zip(names, bodies):
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != n_vertices:
            raise TopologyError(
                f"body {name!r}: points of shape {p.shape}, expected ({n_vertices}, 3), "
                f"the template's {n_vertices} vertices"
            )
        if not np.all(np.isfinite(p)):
            raise InputError(f"body {name!r}: points hold NaN or infinite coordinates; expected finite metres")
    return np.stack(bodies), names


def _check_faces(counts, indices, n_vertices):
    counts = np.asarray(counts, np.int64).reshape(-1)
    indices = np.asarray(indices, np.int64).reshape(-1)
    if counts.size == 0 or counts.min() < 3 or counts.sum() != indices.size:
        raise TopologyError(
            f"measure: face_vertex_counts (n={counts.size}, sum {int(counts.sum())}) must be >= 3 each "
            f"and sum to len(face_vertex_indices) = {indices.size}"
        )
    if indices.min() < 0 or indices.max() >= n_vertices:
        raise TopologyError(
            f"measure: face_vertex_indices span [{int(indices.min())}, {int(indices.max())}], "
            f"expected [0, {n_vertices - 1}] for the template's {n_vertices} vertices"
        )
    return counts, indices


def _check_sexes(sexes, names):
    sexes = (sexes,) * len(names) if isinstance(sexes, str) else tuple(sexes)
    if len(sexes) != len(names):
        raise ParameterError(f"measure: {len(sexes)} sexes for {len(names)} bodies")
    for name, s in zip(names, sexes):
        if s not in SEXES:
            raise ParameterError(f"body {name!r}: sex {s!r} is not one of {list(SEXES)}")
    return sexes


def _girth_planes(points, lm: GirthLandmark):
    """Planes of one landmark on B bodies: normals (B, 3), levels (B, K), seeds (B, K, 3)."""
    a = points[:, lm.from_vertices].mean(axis=1)
    b = points[:, lm.to_vertices].mean(axis=1)
    fr = np.linspace(lm.fractions[0], lm.fractions[1], int(lm.samples))
    centres = a[:, None] + fr[None, :, None] * (b - a)[:, None]  # (B, K, 3)
    if lm.uses_up_normal:
        normals = np.broadcast_to(UP, a.shape).copy()
    else:
        normals = points[:, lm.normal_to].mean(axis=1) - points[:, lm.normal_from].mean(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):  # coinciding vertices: _measure_girth says so
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    levels = np.einsum("bkc,bc->bk", centres, normals)
    if lm.seed.size:
        s = points[:, lm.seed].mean(axis=1)  # (B, 3)
        off = np.einsum("bc,bc->b", s, normals)[:, None] - levels  # (B, K)
        seeds = s[:, None, :] - off[..., None] * normals[:, None, :]
    else:
        seeds = centres
    return normals, levels, seeds


def _measure_girth(points, counts, indices, lm: GirthLandmark, regions, names) -> np.ndarray:
    """(B,) girth in metres of one landmark on every body."""
    normals, levels, seeds = _girth_planes(points, lm)
    if not np.all(np.isfinite(normals)):
        i = int(np.nonzero(~np.isfinite(normals).all(axis=1))[0][0])
        raise InputError(f"body {names[i]!r}: the {lm.name} plane's normal vertices coincide; "
                         f"expected two distinct vertex sets along the part")
    mesh = _region_mesh(counts, indices, regions[lm.region])
    sec = _cut(points, mesh, normals, levels, seeds)
    bad = sec.area < _MIN_SECTION_AREA
    if bad.any():
        i, k = (int(x[0]) for x in np.nonzero(bad))
        raise InputError(
            f"body {names[i]!r}: the {lm.name} cross-section (plane {k + 1} of {lm.samples}, "
            f"{int(sec.n_points[i, k])} points) encloses {sec.area[i, k]:.3g} m^2; expected a closed "
            f"section of area > {_MIN_SECTION_AREA:g} m^2 (is the body degenerate or not in the dress pose?)"
        )
    # Levels where the loop runs into an excluded part (an arm at the armpit) are not a girth
    # of this part; they count only when no level of the search is closed.
    usable = ~sec.open | ~np.any(~sec.open, axis=1, keepdims=True)
    if lm.pick == "min":
        return np.where(usable, sec.perimeter, np.inf).min(axis=1)
    return np.where(usable, sec.perimeter, -np.inf).max(axis=1)


def measure(points, faces_counts, faces_indices, sexes, landmarks=None, names=None) -> Measurements:
    """Measure bodies in the template's topology and dress pose.

    points : (n_bodies, n_vertices, 3) or (n_vertices, 3) float, metres, +Y up;
    faces_counts : (n_faces,) polygon sizes; faces_indices : (sum(faces_counts),) vertex ids;
    sexes : "female"/"male" or a sequence of n_bodies of them (picks the Hodgdon equation);
    landmarks : Landmarks, default load_landmarks(); names : optional sequence of n_bodies str.
    """
    lm = load_landmarks() if landmarks is None else landmarks
    pts, names = _check_bodies(points, lm.n_vertices, names)
    sexes = _check_sexes(sexes, names)
    counts, indices = _check_faces(faces_counts, faces_indices, lm.n_vertices)
    cm = {f"{g}_cm": 100.0 * _measure_girth(pts, counts, indices, lm.girths[g], lm.regions, names)
          for g in GIRTH_NAMES}
    stature = 100.0 * (pts[:, :, 1].max(axis=1) - pts[:, :, 1].min(axis=1))
    fat = hodgdon_fat_percent(sexes, stature, cm["neck_cm"], cm["waist_cm"], cm["hip_cm"], cm["abdomen_cm"],
                              names=names)
    return Measurements(names, sexes, stature_cm=stature, hip_waist_ratio=cm["hip_cm"] / cm["waist_cm"],
                        fat_percent=fat, **cm)
