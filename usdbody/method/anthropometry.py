"""Body measurements: stature, tape girths, hip-to-waist ratio and Hodgdon fat %, where the landmarks say."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, ParameterError, TopologyError
from ..types import SEXES, FrozenCache
from .landmarks import GIRTH_NAMES, GirthLandmark, load_landmarks
from .sections import UP, plane_basis as _plane_basis, region_mesh as _region_mesh  # noqa: F401  (tools use them)
from .sections import band_for, crossings, heights, hulls_of, polygon_hulls, section_points, sections_of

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
SHORT = {"stature_cm": "stature", "neck_cm": "neck", "waist_cm": "waist", "abdomen_cm": "abdomen",
         "hip_cm": "hip", "chest_cm": "chest", "thigh_cm": "thigh", "upper_arm_cm": "upper arm",
         "calf_cm": "calf", "hip_waist_ratio": "hip/waist", "fat_percent": "fat %"}  # table and figure labels
_CM_PER_INCH = 2.54
# A cross-section whose hull encloses less than this (m^2) cannot be a body part.
_MIN_SECTION_AREA = 1e-8


# ----------------------------------------------------------------------------- mesh cutting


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
    sp = section_points(points, mesh, normals, levels, seeds, select_all)
    perimeter, area = polygon_hulls(sp)
    shape = levels.shape
    return _Sections(perimeter.reshape(shape), area.reshape(shape), sp.n_points.reshape(shape),
                     sp.open.reshape(shape))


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
    sexes = [sex] if scalar else list(sex)
    bad = [s for s in sexes if s not in SEXES]
    if bad:
        raise ParameterError(f"hodgdon_fat_percent: sex {bad[0]!r} is not one of {list(SEXES)}")
    female = np.array([s == "female" for s in sexes], bool)
    shape, any_female, any_male = female.shape, bool(female.any()), not female.all()

    def inches(name, v, needed):
        if v is None:
            if needed:
                raise ParameterError(f"hodgdon_fat_percent: {name} is required for the {needed} equation")
            return np.full(shape, np.nan)
        v = np.asarray(v, np.float64)
        return (v if v.shape == shape else np.broadcast_to(v, shape)) / _CM_PER_INCH

    h = inches("height_cm", height_cm, "female or male")
    neck = inches("neck_cm", neck_cm, "female or male")
    waist = inches("waist_cm", waist_cm, "female" if any_female else "")
    hip = inches("hip_cm", hip_cm, "female" if any_female else "")
    abdomen = inches("abdomen_cm", abdomen_cm, "male" if any_male else "")
    span = np.where(female, waist + hip - neck, abdomen - neck)
    if not ((h > 0).all() and (span > 0).all()):
        i = int(np.nonzero(~(h > 0) | ~(span > 0))[0][0])
        what = "waist + hip - neck" if female[i] else "abdomen - neck"
        who = f"body {names[i]!r}" if names is not None else f"body {i}"
        raise ParameterError(
            f"hodgdon_fat_percent: {who} has height {h[i] * _CM_PER_INCH:.4g} cm and "
            f"{what} = {span[i] * _CM_PER_INCH:.4g} cm; both must be > 0"
        )
    with np.errstate(invalid="ignore"):
        if not any_male:  # one sex: its equation alone gives the same values
            out = 163.205 * np.log10(span) - 97.684 * np.log10(h) - 78.387
        elif not any_female:
            out = 86.010 * np.log10(span) - 70.041 * np.log10(h) + 36.76
        else:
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
    if isinstance(points, np.ndarray) and points.ndim == 3 and points.shape[1:] == (n_vertices, 3) and \
            len(points) and (names is None or len(names) == len(points) and not isinstance(names, str)):
        pts = np.asarray(points, np.float64)
        # One sum is finite exactly when every coordinate is (an overflow only sends it to the check).
        if np.isfinite(np.add.reduce(pts, axis=None)) or np.isfinite(pts).all():
            return pts, (tuple(f"body_{i}" for i in range(len(pts))) if names is None
                         else tuple(str(n) for n in names))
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
    a = lm.set_mean(points, "from_vertices")
    b = lm.set_mean(points, "to_vertices")
    fr = lm.level_fractions
    centres = a[:, None] + fr[None, :, None] * (b - a)[:, None]  # (B, K, 3)
    up = lm.uses_up_normal
    if up:
        normals = np.empty_like(a)
        normals[:] = UP
    else:
        normals = lm.set_mean(points, "normal_to") - lm.set_mean(points, "normal_from")
        with np.errstate(invalid="ignore", divide="ignore"):  # coinciding vertices: _measure_girth says so
            normals /= np.sqrt(np.add.reduce(normals * normals, axis=1, keepdims=True))  # np.linalg.norm's sum
    # With the up axis a dot product is the y coordinate: the other products are zeros, so einsum's
    # sum is y itself (up to the sign of a zero, which no comparison or sum downstream can see), as
    # heights() already has it.
    levels = centres[:, :, 1].copy() if up else np.einsum("bkc,bc->bk", centres, normals)
    if lm.seed.size:
        s = lm.set_mean(points, "seed")  # (B, 3)
        off = (s[:, 1] if up else np.einsum("bc,bc->b", s, normals))[:, None] - levels  # (B, K)
        seeds = s[:, None, :] - off[..., None] * normals[:, None, :]
    else:
        seeds = centres
    return normals, levels, seeds


def _landmark_key(lm: GirthLandmark):
    """What places a landmark's planes, as a hashable key (a landmark's band depends on it)."""
    return (lm.region, lm.from_vertices.tobytes(), lm.to_vertices.tobytes(), lm.fractions, int(lm.samples),
            lm.normal_from.tobytes(), lm.normal_to.tobytes())


def _measure_girth(points, topology, lm: GirthLandmark, regions, names, first=0, key=None) -> np.ndarray:
    """(B,) girth in metres of one landmark on every body; ``first`` numbers the bodies in messages,
    ``key`` is the landmark's :func:`_landmark_key` (computed when not given)."""
    out = _measure_cut(points, topology, [lm], regions, names, first, [key or _landmark_key(lm)])[0]
    if isinstance(out, tuple):
        raise out[1]
    return out


def _measure_cut(points, topology, lms, regions, names, first, keys) -> list:
    """Girths (m) of several landmarks of one region and normal, cut together (their levels side
    by side), on B bodies: one (B,) array per landmark, or (kind, InputError) refusing it, kind
    "normal" (the plane's normal vertices coincide) or "section" (a section of no area).

    Cutting the landmarks together gives each the sections it gets alone: a section's points and
    loops depend only on its own body and level.
    """
    return _measure_cuts(points, topology, [(lms, keys)], regions, names, first)[0]


def _measure_cuts(points, topology, cuts, regions, names, first) -> list:
    """:func:`_measure_cut` of each (lms, keys) in ``cuts`` on the same B bodies: one list of
    outcomes per cut. The cuts' loops and hulls are found together (each section's depend on
    its own points only), paying their fixed cost once."""
    planned = [_plan_cut(points, topology, lms, regions, names, first, keys) for lms, keys in cuts]
    live = [c for c in planned if c.crossings is not None]
    if live:
        sps = sections_of([c.crossings for c in live])
        for c, sp, (perimeter, area) in zip(live, sps, hulls_of(sps)):
            _score_cut(c, sp, perimeter, area, names, first)
    return [c.outcomes for c in planned]


@dataclass(eq=False)
class _PlannedCut:
    """One cut under way: its landmarks, their planes (normals, levels, seeds) and outcomes so
    far, the landmarks still live, and the Crossings of their levels (None: nothing to cut)."""

    lms: list
    planes: list
    outcomes: list
    live: list
    crossings: object = None


def _plan_cut(points, topology, lms, regions, names, first, keys) -> _PlannedCut:
    """The planes of a cut's landmarks and the crossings of the live ones (see _measure_cut)."""
    planes = [_girth_planes(points, lm) for lm in lms]
    outcomes = [None] * len(lms)
    for j, (lm, (normals, _, _)) in enumerate(zip(lms, planes)):
        if not lm.uses_up_normal and not np.isfinite(normals).all():
            i = int(np.nonzero(~np.isfinite(normals).all(axis=1))[0][0])
            outcomes[j] = ("normal", InputError(f"body {names[first + i]!r}: the {lm.name} plane's normal vertices "
                                                f"coincide; expected two distinct vertex sets along the part"))
    live = [j for j in range(len(lms)) if outcomes[j] is None]
    cut = _PlannedCut(lms, planes, outcomes, live)
    if live:
        normals = planes[live[0]][0]
        levels = planes[live[0]][1] if len(live) == 1 else np.concatenate([planes[j][1] for j in live], axis=1)
        seeds = planes[live[0]][2] if len(live) == 1 else np.concatenate([planes[j][2] for j in live], axis=1)
        mesh = topology.region(lms[live[0]].region, regions[lms[live[0]].region])
        h = heights(points, normals)
        band = band_for(mesh, tuple(keys[j] for j in live), h, levels.min(axis=1, keepdims=True),
                        levels.max(axis=1, keepdims=True))
        cut.crossings = crossings(points, mesh, normals, levels, seeds, h=h, band=band)
    return cut


def _score_cut(cut: _PlannedCut, sp, perimeter, area, names, first) -> None:
    """Each live landmark's girth from its levels' hulls (or its refusal), into cut.outcomes."""
    n_b = cut.planes[cut.live[0]][1].shape[0]
    n_all = sp.open.size // n_b
    # (B, K_all) views, group b*K_all + k of sp; each landmark owns a run of columns.
    perimeter, area, is_open = (v.reshape(n_b, n_all) for v in (perimeter, area, sp.open))
    offset = 0
    for j in cut.live:
        lm = cut.lms[j]
        n_k = cut.planes[j][1].shape[1]
        cols = slice(offset, offset + n_k)
        offset += n_k
        bad = area[:, cols] < _MIN_SECTION_AREA
        if bad.any():
            i, k = (int(x[0]) for x in np.nonzero(bad))
            g = i * n_all + cols.start + k
            cut.outcomes[j] = ("section", InputError(
                f"body {names[first + i]!r}: the {lm.name} cross-section (plane {k + 1} of {lm.samples}, "
                f"{int(sp.n_points[g])} points) encloses {area[i, cols.start + k]:.3g} m^2; expected a closed "
                f"section of area > {_MIN_SECTION_AREA:g} m^2 (is the body degenerate or not in the dress pose?)"
            ))
            continue
        # Levels where the loop runs into an excluded part (an arm at the armpit) are not a girth
        # of this part; they count only when no level of the search is closed.
        closed = ~is_open[:, cols]
        usable = closed | ~closed.any(axis=1, keepdims=True)
        sign = 1.0 if lm.pick == "min" else -1.0
        score = np.where(usable, sign * perimeter[:, cols], np.inf)
        cut.outcomes[j] = sign * score.min(axis=1)


class _Topology:
    """Checked polygon arrays of one template topology and the region meshes cut from them."""

    def __init__(self, counts, indices):
        self.counts, self.indices = counts, indices
        self._meshes = {}

    def region(self, name, vertices):
        hit = self._meshes.get((name, id(vertices)))
        if hit is not None and hit[0] is vertices:  # Landmarks hold read-only regions
            return hit[1]
        mesh = _region_mesh(self.counts, self.indices, vertices)
        if len(self._meshes) > 64:
            self._meshes.clear()
        self._meshes[(name, id(vertices))] = (vertices, mesh)  # kept alive, so the id stays its
        return mesh


_TOPOLOGIES = FrozenCache(16)


def _topology(faces_counts, faces_indices, n_vertices) -> _Topology:
    """The checked topology, cached per pair of arrays when both are read-only and own their data
    (a Template's are), so measuring one body at a time does not re-hash the faces each time."""
    return _TOPOLOGIES.get((faces_counts, faces_indices),
                           lambda: _Topology(*_check_faces(faces_counts, faces_indices, n_vertices)),
                           extra=(int(n_vertices),))


CHUNK = 64  # bodies measured together: enough to vectorise, small enough to stay in cache

# The girths each derived field needs (fat % by sex).
_NEEDS = {"hip_waist_ratio": ("hip", "waist"), "fat_percent/female": ("neck", "waist", "hip"),
          "fat_percent/male": ("neck", "abdomen")}


def _girths_for(fields, sexes) -> tuple:
    """The girth names (in GIRTH_NAMES order) that ``fields`` need for bodies of these sexes."""
    need = set()
    for f in fields:
        if f not in MEASUREMENT_FIELDS:
            raise ParameterError(f"measure: field {f!r} is unknown; fields: {', '.join(MEASUREMENT_FIELDS)}")
        if f == "fat_percent":
            for s in set(sexes):
                need.update(_NEEDS[f"fat_percent/{s}"])
        elif f in _NEEDS:
            need.update(_NEEDS[f])
        elif f != "stature_cm":
            need.add(f[: -len("_cm")])
    return tuple(g for g in GIRTH_NAMES if g in need)


def measure(points, faces_counts, faces_indices, sexes, landmarks=None, names=None, fields=None) -> Measurements:
    """Measure bodies in the template's topology and dress pose.

    points : (n_bodies, n_vertices, 3) or (n_vertices, 3) float, metres, +Y up;
    faces_counts : (n_faces,) polygon sizes; faces_indices : (sum(faces_counts),) vertex ids;
    sexes : "female"/"male" or a sequence of n_bodies of them (picks the Hodgdon equation);
    landmarks : Landmarks, default load_landmarks(); names : optional sequence of n_bodies str;
    fields : optional subset of MEASUREMENT_FIELDS to measure (the girths they need are measured,
    every other field is NaN); default all.
    """
    lm = load_landmarks() if landmarks is None else landmarks
    pts, names = _check_bodies(points, lm.n_vertices, names)
    sexes = _check_sexes(sexes, names)
    topology = _topology(faces_counts, faces_indices, lm.n_vertices)
    wanted = GIRTH_NAMES if fields is None else _girths_for(fields, sexes)
    n = len(names)
    cm = dict(zip((f"{g}_cm" for g in GIRTH_NAMES), np.full((len(GIRTH_NAMES), n), np.nan)))  # rows of one array
    # Girths on the same region with the up axis as normal are cut together.
    cuts, shared = [], {}
    for g in wanted:
        gl = lm.girths[g]
        if gl.uses_up_normal:
            if gl.region not in shared:
                shared[gl.region] = []
                cuts.append(shared[gl.region])
            shared[gl.region].append(g)
        else:
            cuts.append([g])
    keys = {g: _landmark_key(lm.girths[g]) for g in wanted}
    refused = {}  # girth -> {kind: first error}; a degenerate normal outranks a degenerate section
    for c in range(0, n, CHUNK):
        chunk = _measure_cuts(pts[c : c + CHUNK], topology, [([lm.girths[g] for g in cut], [keys[g] for g in cut])
                                                              for cut in cuts], lm.regions, names, c)
        for cut, outs in zip(cuts, chunk):
            for g, out in zip(cut, outs):
                if isinstance(out, tuple):
                    refused.setdefault(g, {}).setdefault(*out)
                else:
                    cm[f"{g}_cm"][c : c + CHUNK] = 100.0 * out
    for g in wanted:  # refusals in girth order, as measuring girth by girth raises them
        if g in refused:
            raise refused[g].get("normal", refused[g].get("section"))
    stature = 100.0 * (pts[:, :, 1].max(axis=1) - pts[:, :, 1].min(axis=1))
    if fields is None or "fat_percent" in fields:
        fat = hodgdon_fat_percent(sexes, stature, cm["neck_cm"], cm["waist_cm"], cm["hip_cm"], cm["abdomen_cm"],
                                  names=names)
    else:
        fat = np.full(n, np.nan)
    return Measurements(names, sexes, stature_cm=stature, hip_waist_ratio=cm["hip_cm"] / cm["waist_cm"],
                        fat_percent=fat, **cm)
