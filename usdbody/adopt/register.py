"""Registration of a reference template's surface onto a rig's rest shape (clean meshes, same dress pose).

A studio rig is a clean mesh in a dress pose close to the reference's: a similarity from stature and
footprint (then trimmed closest points), and a check that every limb lies where the reference's does.
A rig whose rest shape the scaled reference already covers (within ``REFINE_THRESHOLD``) needs no more.
Any other body is fitted by scan registration (:func:`usdbody.registration.register_surface`: a
statistical shape prior, skinning about the regressed joints, Laplacian refinement) when a shape prior
in the reference's topology is given; without one, by a few rounds of closest-point deformation held
smooth by the reference's graph Laplacian (which lets the correspondence slide along the surface by
about a centimetre on bodies unlike the reference: give a prior).
"""

from __future__ import annotations

import re

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from ..errors import InputError
from .surface import closest_points, triangulate

# A reference vertex this far from the rig's surface (after the similarity) is "off". MakeHuman bodies
# far from the reference (24 wide-range bodies: weight, muscle, proportions 0..1) have at most 1 % of
# any part off; an arm turned 10 degrees has none, 15 degrees 59 %; a leg turned 10 degrees 58 %.
POSE_TOLERANCE = 0.08  # m
POSE_FRACTION = 0.25  # a part with more of its vertices off than this is in another pose
BODY_TOLERANCE, NOT_A_BODY_FRACTION = 0.05, 0.6  # this much of the reference 5 cm off: not a body like it
REFINE_THRESHOLD = 1e-3  # m: mean distance below which the aligned reference already lies on the rig
STIFFNESS = (30.0, 10.0, 3.0, 1.0)  # Laplacian weights of the deformation rounds, stiff to loose
TRIM_ROUNDS = 4  # rounds of the trimmed similarity fit
TRIM_KEEP = 0.6  # share of the closest pairs each round fits

__all__ = ["similarity", "refine_similarity", "part_labels", "pose_problem", "extremities", "Registration"]


def similarity(ref_points, rig_points):
    """Uniform scale and translation taking the reference onto the rig: (scale, translation (3,)).

    Stature ratio for the scale; soles (minimum height) and the horizontal bounding-box centre for the
    translation. Both bodies are metres, Y up, facing +Z.
    """
    ref_points, rig_points = np.asarray(ref_points), np.asarray(rig_points)
    s = np.ptp(rig_points[:, 1]) / np.ptp(ref_points[:, 1])
    lo_r, hi_r = ref_points.min(0) * s, ref_points.max(0) * s
    lo_p, hi_p = rig_points.min(0), rig_points.max(0)
    t = 0.5 * (lo_p + hi_p) - 0.5 * (lo_r + hi_r)
    t[1] = lo_p[1] - lo_r[1]
    return float(s), t


def refine_similarity(ref_points, rig_points, rig_triangles, scale, translation, rounds: int = TRIM_ROUNDS):
    """Trimmed closest-point fit of the uniform scale and translation: (scale, translation).

    Each round pairs the scaled reference with its closest points on the rig and refits on the
    ``TRIM_KEEP`` closest share, so one limb in another pose (which also moves the bounding box) does
    not pull the rest off.
    """
    s, t = float(scale), np.asarray(translation, np.float64)
    for _ in range(int(rounds)):
        x = ref_points * s + t
        idx, bary, dist = closest_points(rig_points, rig_triangles, x)
        c = np.einsum("ik,ikc->ic", bary, rig_points[idx])
        keep = dist <= np.quantile(dist, TRIM_KEEP)
        r, c = ref_points[keep], c[keep]
        rc, cc = r - r.mean(0), c - c.mean(0)
        s = float(np.sum(rc * cc) / np.sum(rc * rc))
        t = c.mean(0) - s * r.mean(0)
    return s, t


_SIDE = [(re.compile(r"(_l|\.l)$|^l_|left", re.I), "left"),
         (re.compile(r"(_r|\.r)$|^r_|right", re.I), "right")]
_LIMB = [(re.compile(r"clav|shoulder|arm|elbow|hand|wrist|thumb|index|middle|ring|pinky|finger", re.I), "arm"),
         (re.compile(r"thigh|leg|knee|calf|shin|foot|ankle|ball|toe", re.I), "leg"),
         (re.compile(r"neck|head|jaw|eye", re.I), "head")]


def part_labels(joint_names) -> list:
    """A body-part label per joint from its name ("left arm", "right leg", "head", "torso"), as
    MakeHuman, Mixamo and most studio rigs name bones; a joint no rule recognises keeps its own name."""
    out = []
    for nm in joint_names:
        limb = next((lab for rx, lab in _LIMB if rx.search(nm)), None)
        side = next((lab for rx, lab in _SIDE if rx.search(nm)), None)
        if limb is None:
            out.append("torso" if re.search(r"pelvis|hip|spine|chest|root|torso|belly", nm, re.I) else nm)
        elif limb == "head":
            out.append("head")
        else:
            out.append(f"{side} {limb}" if side else limb)
    return out


def pose_problem(ref_template, aligned_ref, rig_points, rig_triangles, what: str) -> str | None:
    """Why the rig's dress pose is not the reference's, or None.

    Each reference vertex belongs to the part of its most-weighted joint; a part with more than
    ``POSE_FRACTION`` of its vertices farther than ``POSE_TOLERANCE`` from the rig's surface (after the
    similarity) is in another pose.
    """
    _, _, dist = closest_points(rig_points, rig_triangles, aligned_ref)
    far = np.mean(dist > BODY_TOLERANCE)
    if far > NOT_A_BODY_FRACTION:
        return (f"{what}: does not look like a body: {100 * far:.0f} % of the reference's surface is more "
                f"than {100 * BODY_TOLERANCE:.0f} cm from it after matching its scale and position; expected a "
                f"human rig in the reference's dress pose")
    off = dist > POSE_TOLERANCE
    labels = np.asarray(part_labels(ref_template.rig.joint_names))
    dominant = ref_template.joint_indices[np.arange(ref_template.n_vertices),
                                         np.argmax(ref_template.joint_weights, axis=1)]
    part = labels[dominant]
    bad = []
    for name in sorted(set(part.tolist())):
        sel = part == name
        if sel.sum() >= 20 and off[sel].mean() > POSE_FRACTION:
            bad.append(f"{name} ({100 * off[sel].mean():.0f} % off, median {100 * np.median(dist[sel]):.0f} cm)")
    if bad:
        return (f"{what}: its dress pose is far from the reference's at the {', '.join(bad)}; expected the "
                f"reference's dress pose (pose the rig like it, or pass a --reference in the rig's pose)")
    return None


def extremities(points) -> np.ndarray:
    """(7,) vertex ids of shape-independent extreme points of a body standing in a dress pose (metres,
    Y up, facing +Z): the top of the head, the outermost point on each side (the hands), and the front
    and back of each foot (toes and heels, in the lowest tenth of the stature)."""
    p = np.asarray(points)
    low = p[:, 1] <= p[:, 1].min() + 0.1 * np.ptp(p[:, 1])
    out = [int(np.argmax(p[:, 1])), int(np.argmax(p[:, 0])), int(np.argmin(p[:, 0]))]
    for side in (p[:, 0] > 0, p[:, 0] <= 0):
        sel = np.nonzero(low & side)[0]
        out += [int(sel[np.argmax(p[sel, 2])]), int(sel[np.argmin(p[sel, 2])])]
    return np.array(out, np.int64)


def _laplacian(n, triangles):
    """Uniform graph Laplacian (n, n) CSR of a triangle mesh: I - D^-1 A."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    adj = scipy.sparse.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    adj.data[:] = 1.0  # duplicates from shared edges count once
    deg = np.asarray(adj.sum(axis=1)).ravel()
    deg[deg == 0] = 1.0
    return (scipy.sparse.identity(n, format="csr") - scipy.sparse.diags(1.0 / deg) @ adj).tocsr()


class Registration:
    """The reference's surface registered onto a rig's rest shape.

    Attributes after :meth:`fit`: ``scale_``, ``translation_`` (the similarity), ``points_`` (n_ref, 3)
    the registered reference vertices, ``distance_`` (n_ref,) their distance to the rig's surface,
    ``rounds_`` the deformation rounds run (0 when the similarity already lies on the rig).
    """

    def __init__(self, stiffness=STIFFNESS, refine_threshold: float = REFINE_THRESHOLD):
        self.stiffness = tuple(float(s) for s in stiffness)
        self.refine_threshold = float(refine_threshold)

    def fit(self, ref_template, rig_points, rig_triangles, what: str = "rig", prior=None) -> "Registration":
        """prior : usdbody.registration.ShapePrior in the reference's topology, a function returning
        one or None (called only when needed), or None."""
        ref_tris = triangulate(ref_template.face_vertex_counts, ref_template.face_vertex_indices)
        s, t = similarity(ref_template.points, rig_points)
        s, t = refine_similarity(ref_template.points, rig_points, rig_triangles, s, t)
        x0 = ref_template.points * s + t
        why = pose_problem(ref_template, x0, rig_points, rig_triangles, what)
        if why:
            raise InputError(why)
        x = x0
        idx, bary, dist = closest_points(rig_points, rig_triangles, x)
        rounds, self.method_ = 0, "similarity"
        if dist.mean() > self.refine_threshold and callable(prior) and not hasattr(prior, "n_components"):
            prior = prior()
        if dist.mean() > self.refine_threshold and prior is not None:
            from ..registration import register_surface

            # The rig already stands as the reference does: extremities paired on both bodies fix the
            # heading and placement, where a search over headings could settle facing backwards.
            marks = (extremities(x0), rig_points[extremities(rig_points)])
            x = register_surface(ref_template, rig_points, rig_triangles, prior, where=what, check=False,
                                 landmarks=marks).posed
            idx, bary, dist = closest_points(rig_points, rig_triangles, x)
            self.method_ = f"scan registration ({prior.source or 'shape prior'})"
        elif dist.mean() > self.refine_threshold:
            self.method_ = "Laplacian deformation (no shape prior)"
            lap = _laplacian(len(x0), ref_tris)
            ltl = (lap.T @ lap).tocsc()
            eye = scipy.sparse.identity(len(x0), format="csc")
            delta0 = lap @ x0
            for a in self.stiffness:
                solve = scipy.sparse.linalg.factorized((a * ltl + eye).tocsc())
                for _ in range(3):
                    target = np.einsum("ik,ikc->ic", bary, rig_points[idx])
                    rhs = a * (lap.T @ delta0) + target
                    x = np.stack([solve(rhs[:, c]) for c in range(3)], axis=1)
                    idx, bary, dist = closest_points(rig_points, rig_triangles, x)
                    rounds += 1
        self.scale_, self.translation_, self.points_, self.distance_, self.rounds_ = s, t, x, dist, rounds
        return self
