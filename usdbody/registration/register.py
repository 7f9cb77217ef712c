"""register_surface: a scan of any topology to a body in the template's vertex order and dress pose."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..meshfiles import fan_triangles
from . import checks
from .alignment import candidate_placements, footprint_axis, heading_rotation
from .posing import Skinning, rotation_vector
from .prior import ShapePrior, features
from .refine import graph_laplacian, refine
from .statfit import FitSettings, FitState, StatisticalFit, symmetric_distance
from .surface import Surface


@dataclass(frozen=True)
class RegistrationSettings:
    """Everything that steers a registration (recorded in provenance)."""

    fit: FitSettings = field(default_factory=FitSettings)
    headings: int = 2            # candidate headings tried (4 when the footprint is nearly round)
    round_footprint: float = 1.5  # major/minor SD ratio of the footprint below which it counts as round
    coarse_vertices: int = 2500  # model vertices used while choosing the heading
    coarse_samples: int = 4000   # scan samples used while choosing the heading
    fit_vertices: int = 5000     # model vertices used in the final statistical fit
    rigid_cutoffs: tuple = (0.2, 0.15, 0.1, 0.08)
    limb_cutoffs: tuple = (0.15, 0.1, 0.08)
    shape_cutoffs: tuple = (0.1, 0.07, 0.05, 0.04, 0.03, 0.03, 0.02, 0.02)
    pose_cutoffs: tuple = (0.03, 0.02, 0.02, 0.02, 0.02, 0.02)
    refine_cutoffs: tuple = (0.015, 0.01)
    smoothness: float = 20.0
    seed: int = 0                # scan subsampling (fixed: same scan, same result)

    def as_dict(self) -> dict:
        import dataclasses

        d = dataclasses.asdict(self)
        d["fit"] = dataclasses.asdict(self.fit)
        return d


@dataclass(frozen=True, eq=False)
class Quality:
    """How well the registered body matches the scan.

    Distances are from the registered body's vertices (posed as fitted) to the scan surface, metres.
    scan_share : share of the scan within 2 cm of the body ; coverage : share of the body within 3 cm of the scan.
    """

    mean: float
    p95: float
    max: float
    scan_share: float
    coverage: float
    scan_mean: float

    def as_dict(self) -> dict:
        return {"surface_distance_mean_mm": round(1000 * self.mean, 3), "surface_distance_p95_mm": round(1000 * self.p95, 3),
                "surface_distance_max_mm": round(1000 * self.max, 3), "scan_share_used": round(self.scan_share, 4),
                "body_coverage": round(self.coverage, 4), "scan_to_body_mean_mm": round(1000 * self.scan_mean, 3)}


@dataclass(frozen=True, eq=False)
class Registration:
    """The result of :func:`register_surface`.

    points : (n, 3) the body in the template's order, frame and dress pose (metres)
    posed : (n, 3) the same body as fitted, in the scan's frame and pose
    placement : (4, 4) USD row-vector matrix taking scan points into the template frame
    coefficients : (K,) prior coefficients ; pose : (m, 3) rotation vectors of the fitted pose
    heading_deg : the scan's heading about the up axis relative to the template
    candidates : the heading candidates' scores (symmetric mean distance, m) ; history : fit iterations
    posed_joints : ((joint index, name), ...) of the joints whose rotation was fitted
    """

    points: np.ndarray
    posed: np.ndarray
    placement: np.ndarray
    coefficients: np.ndarray
    pose: np.ndarray
    quality: Quality
    heading_deg: float
    candidates: tuple = ()
    history: tuple = ()
    posed_joints: tuple = ()


def _placement_matrix(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Row-vector 4x4 of the inverse of y = R x + t, i.e. scan -> model frame: x = R^T (y - t)."""
    m = np.eye(4)
    m[:3, :3] = rotation  # x_row = y_row @ R  (== R^T y as columns)
    m[3, :3] = -translation @ rotation
    return m


def register_surface(template, scan_points: np.ndarray, scan_triangles: np.ndarray, prior: ShapePrior, *,
                     settings: RegistrationSettings | None = None, landmarks: tuple | None = None,
                     where: str = "scan", check: bool = True, mesh_scale: float = 1.0,
                     mesh_up: str = "y") -> Registration:
    """Register a scan (metres, up = +Y, standing at any heading and place) to the template.

    template : usdbody.types.Template (topology, skin weights, hierarchy, joint regressor)
    scan_points : (s, 3) float64 ; scan_triangles : (f, 3) int
    prior : ShapePrior in the template's order and frame
    landmarks : optional (template vertex indices (L,), scan points (L, 3)) known to correspond
    check : apply the body-likeness rules (ScanError when they fail)
    mesh_scale, mesh_up : how the caller converted the file (only to word the hints of those errors)
    """
    settings = settings or RegistrationSettings()
    scan_points = np.asarray(scan_points, dtype=np.float64)
    scan_triangles = np.asarray(scan_triangles, dtype=np.int64).reshape(-1, 3)
    checks.check_mesh(scan_points, scan_triangles, where)
    if check:
        checks.check_upright(scan_points, where, mesh_up)
        checks.check_units(scan_points, where, mesh_scale)
        checks.check_footprint(scan_points, where)
    tris = fan_triangles(template.face_vertex_counts, template.face_vertex_indices)
    skin = Skinning.from_template(template)
    scan = Surface(scan_points, scan_triangles)
    rng = np.random.default_rng(settings.seed)
    rows = scan.samples(settings.fit.scan_samples, rng)
    coarse_rows = rows[np.sort(rng.choice(len(rows), size=min(settings.coarse_samples, len(rows)), replace=False))]
    n = template.n_vertices
    coarse_vertices = np.sort(rng.choice(n, size=min(settings.coarse_vertices, n), replace=False))
    m = skin.n_joints
    area_w = np.zeros(len(scan.points))
    np.add.at(area_w, scan.triangles.ravel(), np.repeat(scan.face_areas / 3, 3))

    # A starting shape of the scan's stature and depth (prior.init), placed by floor and footprint.
    c0 = np.clip(prior.initial_coefficients(features(scan.points[rows])), -3 * prior.sd, 3 * prior.sd)
    start_shape = prior.shape(c0)
    if landmarks is not None:
        lv, lq = np.asarray(landmarks[0], dtype=np.int64), np.asarray(landmarks[1], dtype=np.float64)
        starts = [_kabsch(start_shape[lv], lq)]
    else:
        lv = None
        # A footprint that is nearly round gives no reliable shoulder line: try right angles too.
        _, elongation = footprint_axis(scan.points, area_w)
        headings = max(settings.headings, 4 if elongation < settings.round_footprint else 2)
        starts = candidate_placements(scan.points, area_w, start_shape, headings)
    coarse = StatisticalFit(prior, skin, tris, settings.fit, vertex_subset=coarse_vertices,
                            landmarks=None if lv is None else (lv, lq))
    tried = []
    for rot, trans in starts:
        st = FitState(c0.copy(), np.broadcast_to(np.eye(3), (m, 3, 3)).copy(), rot, trans)
        # Placement alone first, then limbs, then shape alone: a free pose and shape together this
        # early trade against each other.
        st = coarse.run(st, scan, coarse_rows, cutoffs=settings.rigid_cutoffs, shape=False, pose=False)
        # Limbs far from the dress pose are found with the starting shape, before the shape moves.
        st = coarse.run(st, scan, coarse_rows, cutoffs=settings.limb_cutoffs, shape=False, pose=True)
        st = coarse.run(st, scan, coarse_rows, cutoffs=settings.shape_cutoffs, shape=True, pose=False)
        y = coarse.evaluate(st)["y"]
        tried.append((symmetric_distance(y, scan, coarse_rows), st))
    scores = [s for s, _ in tried]
    best = tried[int(np.argmin(scores))][1]
    fit_vertices = np.sort(rng.choice(n, size=min(settings.fit_vertices, n), replace=False))
    full = StatisticalFit(prior, skin, tris, settings.fit, vertex_subset=fit_vertices,
                          landmarks=None if lv is None else (lv, lq))
    best = full.run(best, scan, rows, cutoffs=settings.shape_cutoffs[-3:], shape=True, pose=False)
    best = full.run(best, scan, rows, cutoffs=settings.pose_cutoffs, shape=True, pose=True)
    ev = full.evaluate(best)
    lap = graph_laplacian(n, tris)
    refined, _, _ = refine(ev["y"], tris, scan, rows, cutoffs=settings.refine_cutoffs,
                           smoothness=settings.smoothness, laplacian=lap)
    # Back to the model frame, then unposed through each vertex's blend.
    posed_model = (refined - best.translation) @ best.rotation
    rest = skin.unpose(posed_model, ev["a"], ev["b"])
    # Shape and translation trade during the fit (the examples' own origins vary with their shape), so
    # place the body where the prior puts a body of its shape: remove the translation that the prior's
    # components do not explain.
    shift = prior_offset(prior, rest)
    rest = rest - shift
    best.translation = best.translation + best.rotation @ shift
    quality = measure_quality(refined, scan, rows)
    if check:
        checks.check_fit(where, quality.scan_share, quality.coverage, quality.scan_mean)
    fwd = best.rotation @ np.array([0.0, 0.0, 1.0])
    heading = float(np.degrees(np.arctan2(fwd[0], fwd[2])))
    return Registration(points=rest, posed=refined, placement=_placement_matrix(best.rotation, best.translation),
                        coefficients=best.coefficients.copy(), pose=rotation_vector(best.local), quality=quality,
                        heading_deg=heading, candidates=tuple(float(s) for s in scores),
                        history=tuple(best.history),
                        posed_joints=tuple((int(j), template.rig.joint_names[j]) for j in skin.posed))


def prior_offset(prior: ShapePrior, points: np.ndarray) -> np.ndarray:
    """(3,) the translation in ``points - prior.mean`` that the prior's components leave unexplained.

    Least squares of the offset on [components, translation]; the translation part is returned.
    """
    k = prior.n_components
    n = points.shape[0]
    design = np.concatenate([prior.basis.reshape(k, -1).T, np.tile(np.eye(3), (n, 1))], axis=1)  # (3n, K + 3)
    coef, *_ = np.linalg.lstsq(design, (points - prior.mean).ravel(), rcond=None)
    return coef[k:]


def measure_quality(body: np.ndarray, scan: Surface, scan_rows: np.ndarray) -> Quality:
    """Surface distances body -> scan (exact, to triangles) and the scan's share explained by the body."""
    from scipy.spatial import cKDTree

    d = scan.distance(body)
    d_scan, _ = cKDTree(body).query(scan.points[scan_rows])
    # Body vertices are about 1 cm apart, so nearest-vertex distances from the scan overstate by up to
    # a few mm; 2 cm is the tolerance for "explained".
    return Quality(mean=float(d.mean()), p95=float(np.percentile(d, 95)), max=float(d.max()),
                   scan_share=float(np.mean(d_scan < 0.02)), coverage=float(np.mean(d < 0.03)),
                   scan_mean=float(d_scan.mean()))


def _kabsch(model: np.ndarray, target: np.ndarray) -> tuple:
    """Rotation about Y only and translation taking model landmarks onto target ones (the scan stands)."""
    mc, tc = model.mean(axis=0), target.mean(axis=0)
    a, b = model - mc, target - tc
    # Best heading about Y: maximise sum of (R a) . b over the XZ plane.
    num = np.sum(a[:, 0] * b[:, 2] - a[:, 2] * b[:, 0])
    den = np.sum(a[:, 0] * b[:, 0] + a[:, 2] * b[:, 2])
    phi = np.arctan2(num, den)  # rotation angle taking a's angles to b's
    r = heading_rotation(-phi)
    return r, tc - r @ mc
