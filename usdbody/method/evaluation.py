"""How good a model is on a user's data: cross-validated E(x) error per region, parameter errors when modifying, the identity test."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .anthropometry import MEASUREMENT_FIELDS
from ..errors import ParameterError
from ..types import BodyVectors, Template

__all__ = ["REGIONS", "vertex_regions", "region_rms", "fold_assignment", "cross_validated_average",
           "parameter_errors", "identity_test", "IdentityRow"]

# Body regions by the joint that carries a vertex most (MakeHuman/Unreal-style names; others are "other").
REGIONS = (("head", r"^(head|neck)"), ("hands", r"^(hand|thumb|index|middle|ring|pinky)"),
           ("arms", r"^(upperarm|lowerarm|clavicle|shoulder|elbow)"), ("feet", r"^(foot|ball|toe)"),
           ("legs", r"^(thigh|calf|knee|leg)"), ("torso", r"^(spine|pelvis|root|hip|chest)"))


def vertex_regions(template: Template) -> tuple:
    """(names (r,), labels (n_vertices,) int): each vertex's region, from its heaviest skin joint."""
    heaviest = template.joint_indices[np.arange(template.n_vertices), np.argmax(template.joint_weights, axis=1)]
    names = [n for n, _ in REGIONS] + ["other"]
    of_joint = []
    for joint in template.rig.joint_names:
        leaf = joint.rsplit("/", 1)[-1].lower()
        of_joint.append(next((i for i, (_, pat) in enumerate(REGIONS) if re.match(pat, leaf)), len(REGIONS)))
    labels = np.asarray(of_joint)[heaviest]
    used = [i for i in range(len(names)) if np.any(labels == i)]
    remap = {old: new for new, old in enumerate(used)}
    return tuple(names[i] for i in used), np.array([remap[v] for v in labels])


def region_rms(sq_err: np.ndarray, labels: np.ndarray, n_regions: int) -> np.ndarray:
    """sq_err (..., n_vertices) squared vertex distances -> (..., n_regions + 1) RMS per region, then whole body."""
    out = [np.sqrt(np.mean(sq_err[..., labels == r], axis=-1)) for r in range(n_regions)]
    return np.stack(out + [np.sqrt(np.mean(sq_err, axis=-1))], axis=-1)


def fold_assignment(n: int, folds: int | None) -> np.ndarray:
    """(n,) fold of each body: i mod folds; None or folds >= n is leave-one-out."""
    if folds is None or folds >= n:
        return np.arange(n)
    if folds < 2:
        raise ParameterError(f"folds={folds}, expected at least 2 (or none for leave-one-out)")
    return np.arange(n) % folds


def _subset(bv: BodyVectors, idx) -> BodyVectors:
    return BodyVectors(bv.translations[idx], bv.scales[idx], bv.displacements[idx])


def cross_validated_average(model, template: Template, points: np.ndarray, bv: BodyVectors, measurements,
                            names, sexes, folds: int | None = None) -> np.ndarray:
    """Squared vertex error (n, n_vertices) of E(x_i) for each body, by a model refitted without its fold.

    model : a fitted BodyShapeModel whose settings (and chosen method) the refits copy.
    points : (n, n_vertices, 3) the bodies; bv : their body vectors; measurements {field: (n,)}.
    """
    from .model import BodyShapeModel

    n = len(points)
    fold = fold_assignment(n, folds)
    settings = model.settings()
    # Refit the chosen method and rank, no nested choice.
    settings.update(method=model.method_, joint_params=model.joint_params_,
                    ranks=(model.person_.k if model.person_ is not None else 0,))
    out = np.empty(points.shape[:2])
    for f in np.unique(fold):
        test, train = np.flatnonzero(fold == f), np.flatnonzero(fold != f)
        m = BodyShapeModel(**settings)
        m.landmarks_ = model.landmarks_
        m.fit_vectors(template, _subset(bv, train), {k: np.asarray(measurements[k])[train] for k in MEASUREMENT_FIELDS},
                      [names[i] for i in train], [sexes[i] for i in train], select=False)
        for i in test:
            x = np.array([measurements[p][i] for p in m.parameter_names])
            out[i] = np.sum((m.synthesize(template, x).points - points[i]) ** 2, axis=1)
    return out


def parameter_errors(modifier, step: np.ndarray) -> dict:
    """Ask the model for +step[p] of each parameter p alone; measure what the body got.

    modifier : a BodyModifier; step : (p,). -> {"one_shot": (p, p), "held": (p, p)} measured change minus the
    requested change, row = the parameter asked for, column = the parameter measured. ``one_shot`` is
    the model's body as decoded, ``held`` after modify's holding of the unnamed parameters.
    """
    names = modifier.model.parameter_names
    one, held = np.empty((len(names), len(names))), np.empty((len(names), len(names)))
    from .modifier import measure_params

    for i, p in enumerate(names):
        target = modifier.source.copy()
        target[i] += step[i]
        shape = modifier.shape_for(target)
        one[i] = measure_params(modifier.model, modifier.template, shape.points, modifier.sex) - target
        held[i] = modifier.variant(p, target, named={p}).measured - target
    return {"one_shot": one, "held": held}


@dataclass(frozen=True, eq=False)
class IdentityRow:
    """One pair: RMS vertex error (m) to the true second state and the modified body's offsets."""

    name: str
    unchanged: float
    modifier: float
    average: float
    ground_offset: float  # modified minus true lowest point (m)
    measured_error: tuple  # modified body's measured values minus the targets (p,)
    sq_error: np.ndarray  # (n_vertices,) squared distance of the modified body to the truth (m²)


def identity_test(model, template: Template, a: np.ndarray, b: np.ndarray, sex: str, name: str = "",
                  exact: bool = False) -> IdentityRow:
    """Modify body a (n_vertices, 3) toward b's measured parameters; compare with b (the same person)."""
    from .bodyvector import rig_body
    from .modifier import BodyModifier, measure_params

    x_b = measure_params(model, template, b, sex)
    rigged = rig_body(template, a, name="pair").replace(info={"sex": sex})
    mod = BodyModifier(model, template, rigged, sex, allow_other_sex=True)
    r = mod.variant("t", x_b, exact=exact)
    pts = r.shape.points
    avg = model.synthesize(template, x_b).points

    def rms(p, q):
        return float(np.sqrt(np.mean(np.sum((p - q) ** 2, axis=1))))

    return IdentityRow(name, rms(a, b), rms(pts, b), rms(avg, b), float(pts[:, 1].min() - b[:, 1].min()),
                       tuple(float(v) for v in r.measured - x_b), np.sum((pts - b) ** 2, axis=1))
