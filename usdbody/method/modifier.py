"""The modifier workflow: parse variant specs, modify (optionally to exact measured targets), rebind."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .anthropometry import measure
from .bodyvector import rebind
from .decoder import ParameterSteps, point_maps
from ..errors import ComputationError, ParameterError
from .model import BodyShapeModel, Shape
from ..types import Template

TOLERANCES = {"fat_percent": 0.2, "hip_waist_ratio": 0.002, "stature_cm": 0.2}
MAX_ITERATIONS = 12
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def parse_assignments(text: str, what: str) -> dict:
    """'a=1,b=2.5' -> {'a': 1.0, 'b': 2.5}; ParameterError naming the bad part."""
    out = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParameterError(f"{what} {text!r}: expected param=value[,param=value...], got {part!r}")
        try:
            v = float(value)
        except ValueError:
            raise ParameterError(f"{what} {text!r}: {key}={value!r} is not a number") from None
        if not np.isfinite(v):
            raise ParameterError(f"{what} {text!r}: {key}={value!r} is not a finite number")
        if key in out:
            raise ParameterError(f"{what} {text!r}: {key} is given twice")
        out[key] = v
    return out


def parse_variant_spec(spec: str) -> tuple:
    """'NAME:param=value,...' -> (name, {param: value})."""
    name, sep, rest = spec.partition(":")
    if not sep or not rest.strip():
        raise ParameterError(f"--variant {spec!r}: expected NAME:param=value[,param=value...]")
    name = name.strip()
    if not _IDENT.match(name):
        raise ParameterError(f"--variant {spec!r}: variant name {name!r} is not a valid USD identifier "
                             f"(letters, digits and _, not starting with a digit)")
    if name == "original":
        raise ParameterError(f"--variant {spec!r}: 'original' is reserved for the input body")
    return name, parse_assignments(rest, f"--variant {name}")


def measure_params(model: BodyShapeModel, template: Template, points: np.ndarray, sex: str) -> np.ndarray:
    """(p,) model parameters measured on one body (only the girths they need are measured)."""
    m = measure(points[None], template.face_vertex_counts, template.face_vertex_indices, [sex], model.landmarks_,
                fields=model.parameter_names)
    return np.array([m.column(p)[0] for p in model.parameter_names], dtype=np.float64)


def check_skin(body: Template, what: str) -> None:
    """UsdFormatError when a body's skin influences are unusable (they would be copied into every shape)."""
    from ..errors import UsdFormatError

    ji, jw = body.joint_indices, body.joint_weights
    if not np.isfinite(jw).all() or (jw < 0).any():
        raise UsdFormatError(f"{what}: skin weights must be finite and non-negative")
    if ji.size and (ji.min() < 0 or ji.max() >= body.n_joints):
        raise UsdFormatError(f"{what}: joint indices must lie in [0, {body.n_joints - 1}], found "
                             f"{int(ji.min())}..{int(ji.max())}")
    sums = jw.sum(axis=1)
    if np.abs(sums - 1.0).max() > 1e-5:
        v = int(np.argmax(np.abs(sums - 1.0)))
        raise UsdFormatError(f"{what}: skin weights of vertex {v} sum to {sums[v]:.6g}, expected 1")


def ground_contact(points: np.ndarray) -> float:
    """Height of the lowest point (metres, Y up) of (n, 3) points: where the body meets the floor."""
    return float(np.min(points[:, 1]))


def hold_ground(shape, ground: float):
    """The Shape moved vertically so that its ground contact is at ``ground``.

    A model of the rest shape has no notion of the floor: its change of the pelvis height (the
    template's origin) moves the soles, which would float or sink the body in a layout.
    """
    dy = ground - ground_contact(shape.points)
    if dy == 0.0:
        return shape
    up = np.array([0.0, dy, 0.0])
    bv = shape.body_vector
    if bv is not None:
        bv = type(bv)(translations=bv.translations + up, scales=bv.scales, displacements=bv.displacements)
    return type(shape)(shape.points + up, shape.joints + up, bv)


@dataclass(frozen=True, eq=False)
class VariantResult:
    name: str
    shape: Template
    target: np.ndarray
    measured: np.ndarray
    requested: np.ndarray  # what the model was asked for (differs from target with --exact)
    iterations: int


class BodyModifier:
    """One body, encoded once, modified to any number of targets."""

    def __init__(self, model: BodyShapeModel, template: Template, rigged: Template, sex: str,
                 source=None, allow_other_sex: bool = False):
        """source : None (measure the body), (p,) values, or a mapping overriding some measured ones."""
        model.check_template(rigged, rigged.name)
        check_skin(rigged, rigged.name)
        model_sexes = sorted(set(model.sexes_))
        if len(model_sexes) == 1 and sex != model_sexes[0] and not allow_other_sex:
            raise ParameterError(f"{rigged.name}: is {sex} but the model was fitted on {model_sexes[0]} bodies "
                                 f"(their fat % uses the {model_sexes[0]} Hodgdon equation); fit a {sex} model")
        self.model, self.template, self.rigged, self.sex = model, template, rigged, sex
        self.coefficients, self.residual = model.encode(template, rigged.points)
        if source is None or isinstance(source, dict):
            measured = measure_params(model, template, rigged.points, sex)
            self.source = model.parameter_vector(source or {}, base=measured, what="--source")
        else:
            self.source = np.asarray(source, float)
        # Every variant and --exact step decodes this person: a linear function of the parameter
        # change, starting from the body itself (so no change gives it back exactly).
        joints = model.decode(template, self.coefficients, self.residual).joints
        self._steps = ParameterSteps(point_maps(model.pca_, template), self._delta, len(self.source),
                                     rigged.points, joints)

    def _delta(self, dx: np.ndarray) -> np.ndarray:
        """(K,) the model's change of this body's coefficients for the parameter change dx (p,)."""
        return self.model.delta(self.coefficients, self.source, self.source + dx)

    def step_for(self, requested: np.ndarray):
        """The model's own step to the request (p,): the Shape the blend-shape sliders give, before
        the ground contact is held. Equal to ``model.modify_encoded`` to rounding; its
        ``body_vector`` is None (nothing downstream of the modifier needs it)."""
        with np.errstate(over="ignore", invalid="ignore"):
            points, joints = self._steps.at(np.asarray(requested, dtype=np.float64) - self.source)
        if not (np.isfinite(points).all() and np.isfinite(joints).all()):
            raise ParameterError(f"targets {np.asarray(requested).tolist()} give a body with non-finite points")
        return Shape(points, joints, None)

    def shape_for(self, requested: np.ndarray):
        """The modified Shape for the model request (p,), standing where the body stands."""
        return hold_ground(self.step_for(requested), self.ground)

    @property
    def ground(self) -> float:
        """The input body's ground contact (its lowest point's height, metres)."""
        return ground_contact(self.rigged.points)

    def tolerances(self, target) -> np.ndarray:
        """(p,) --exact tolerance per parameter."""
        return np.array([TOLERANCES.get(p, 1e-3 * max(abs(t), 1.0)) for p, t in zip(self.model.parameter_names, target)])

    def variant(self, name: str, target: np.ndarray, exact: bool = False, named=None) -> VariantResult:
        """Modify toward target (p,). With exact, iterate until every measured value meets its target.

        Without exact, the parameters the variant does not name (``named``: names; None = all named)
        are still held at their targets (the source's values) by the same iteration on those alone:
        the linear model's side effects on them are not something a user asked for.
        """
        requested = np.array(target, dtype=np.float64)
        shape = self.shape_for(requested)
        measured = measure_params(self.model, self.template, shape.points, self.sex)
        iterations = 0
        held = np.ones(len(target), bool) if exact else \
            np.array([named is not None and p not in named for p in self.model.parameter_names])
        if held.any():
            tol = self.tolerances(target)

            def miss(m):
                return float(np.max(np.where(held, np.abs(m - target) / tol, 0.0)))

            best = (miss(measured), shape, measured, requested, 0)
            # Fixed-point on the request: measured responds to requested with a slope near 1.
            while np.any(held & (np.abs(measured - target) > tol)):
                if iterations >= MAX_ITERATIONS:
                    if not exact:
                        # Holding is a courtesy, not a request: keep the closest iterate (modify warns
                        # when a value still misses by more than its guard allows).
                        _, shape, measured, requested, iterations = best
                        break
                    reached = ", ".join(f"{p}={m:.4g} (target {t:.4g})"
                                        for p, m, t in zip(self.model.parameter_names, measured, target))
                    raise ComputationError(f"--exact: variant {name} did not converge in {MAX_ITERATIONS} "
                                           f"iterations; reached {reached}")
                requested = requested + np.where(held, target - measured, 0.0)
                shape = self.shape_for(requested)
                measured = measure_params(self.model, self.template, shape.points, self.sex)
                iterations += 1
                if miss(measured) < best[0]:
                    best = (miss(measured), shape, measured, requested, iterations)
        rebound = rebind(self.rigged, shape.points, shape.joints, name=self.rigged.name)
        return VariantResult(name, rebound, np.array(target, float), measured, requested, iterations)
