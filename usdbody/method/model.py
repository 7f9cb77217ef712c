"""BodyShapeModel: fit (measure, decompose, PCA, calibrate, regress), modify and synthesize; pure numpy."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

from .anthropometry import MEASUREMENT_FIELDS, measure
from .landmarks import Landmarks, template_landmarks
from .bodyvector import decompose, joint_positions, reconstruct
from .calibration import CalibrationResult, calibrate, parse_constraints
from ..errors import ParameterError, SkeletonMismatchError, TopologyError
from .guards import REFUSE_SDS, check_identifiable, check_targets
from .pca import DEFAULT_GROUPS, GroupedPCA, PCAGroup
from .personal import (DEFAULT_FOLDS, DEFAULT_RANKS, CVResult, PersonTerms, _linear, cross_validate,
                       fit_person_terms, identity_directions)
from .pairs import (DEFAULT_PAIR_RANKS, MIN_SPREAD, PairCV, PairTerms, cross_validate_pairs, fit_pair_terms,
                    pair_basis)
from .regression import DEFAULT_PARAMETERS, fit_from_arrays, fit_to_arrays, fit_wls, prune
from ..types import BodySet, BodyVectors, Template, template_checksum, topology_checksum

UNITS = {"fat_percent": "percent", "hip_waist_ratio": "ratio"}
EXTRAPOLATION_SDS = REFUSE_SDS
METHODS = ("person", "linear")
LENGTH_PARAMETERS = ("stature_cm",)  # the parameters that may move the joints in the person model


def unit_of(name: str) -> str:
    return "cm" if name.endswith("_cm") else UNITS.get(name, "")


@dataclass(frozen=True)
class ParameterInfo:
    """A model parameter: its unit and its sample range (mean/std weighted by the calibration)."""

    name: str
    unit: str
    minimum: float
    maximum: float
    mean: float
    std: float


@dataclass(frozen=True, eq=False)
class Shape:
    """A body produced by the model.

    points : (n_vertices, 3) float64 rest shape in the dress pose
    joints : (n_joints, 3) float64 joint centres (c_j + T'_j)
    body_vector : BodyVectors, or None where it was not computed (the modifier's fast decode)
    """

    points: np.ndarray
    joints: np.ndarray
    body_vector: BodyVectors


def _weighted_std(x, w):
    m = np.sum(w * x) / np.sum(w)
    return float(np.sqrt(np.sum(w * (x - m) ** 2) / np.sum(w) * len(x) / max(len(x) - 1, 1))), float(m)


class BodyShapeModel:
    """The paper's modifier synthesizer.

    Parameters
    ----------
    parameters : names of measured fields (see anthropometry.MEASUREMENT_FIELDS) used as regressors.
    variance, max_components : PCA component choice per group.
    calibration : constraint spec(s) like ``"stature_cm~fat_percent=0"``, or None for no calibration.
    calibration_bounds : (lo, hi) to keep the weights in a range, or None.
    prune_alpha : set slopes with p above this to 0, or None.
    groups : PCA groups (default: the paper's nine).
    method : "person" (the default) or "linear" (the paper's model: every PCA coefficient linear in
        every parameter). The person model (:mod:`usdbody.method.personal`) differs in two ways. The
        joints' translations follow ``joint_params`` alone: fat % and hip/waist change soft tissue,
        and in a sample of different people they correlate with joint placement only through
        other traits (a belly from a local shape moves the regressor's spine joints), which one
        person gaining weight does not have. And the slopes depend on the person through
        parameter x identity interactions whose rank is chosen by k-fold cross-validation (0 when
        they do not pay).
    joint_params : parameters that drive the joint translations in the person model (default: the
        length parameters among ``parameters``, i.e. stature; all when there is none).
    ranks, folds : identity ranks tried and folds of the cross-validation.

    Learned attributes: ``template_checksum_``, ``topology_checksum_``, ``body_names_``, ``sexes_``,
    ``measurements_`` {field: (n,)}, ``pca_``, ``coefficients_`` (n, K), ``calibration_``,
    ``weights_`` (n,), ``regression_``, ``parameters_`` (ParameterInfo per parameter), ``landmarks_``,
    ``selection_`` (CVResult), ``method_`` ("person" or "linear"), ``person_`` (PersonTerms of the
    chosen rank, None for linear), ``joint_params_`` (tuple). ``regression_`` is always the paper's
    full linear fit (the report's tables); ``person_.fit`` holds the person model's terms.
    After :meth:`fit_pairs`: ``pairs_`` (PairTerms), ``pair_selection_`` (PairCV) and ``change_``
    ("pairs" when modify uses the pairs' change, else "cross-sectional").
    """

    def __init__(self, parameters: Sequence[str] = DEFAULT_PARAMETERS, variance: float = 0.99,
                 max_components: int | None = 25, calibration=None,
                 calibration_bounds=None, prune_alpha: float | None = None, groups=DEFAULT_GROUPS,
                 method: str = "person", joint_params=None, ranks=DEFAULT_RANKS, folds: int = DEFAULT_FOLDS):
        self.parameters = tuple(parameters) if not isinstance(parameters, str) else (parameters,)
        self.variance = variance
        self.max_components = max_components
        self.calibration = calibration
        self.calibration_bounds = calibration_bounds
        self.prune_alpha = prune_alpha
        self.groups = groups
        self.method = method
        self.joint_params = None if joint_params is None else tuple(joint_params)
        self.ranks = tuple(ranks)
        self.folds = folds

    # --- fitting ---------------------------------------------------------------------------

    def _check_parameters(self):
        unknown = [p for p in self.parameters if p not in MEASUREMENT_FIELDS]
        if unknown:
            raise ParameterError(f"unknown parameter {unknown[0]!r}; measured fields: {', '.join(MEASUREMENT_FIELDS)}")
        if not self.parameters or len(set(self.parameters)) != len(self.parameters):
            raise ParameterError(f"parameters {self.parameters} must be distinct and at least one")
        if self.method not in METHODS:
            raise ParameterError(f"method={self.method!r}, expected one of {', '.join(METHODS)}")
        bad = [q for q in self.joint_params or () if q not in self.parameters]
        if bad:
            raise ParameterError(f"joint parameter {bad[0]!r} is not one of the model's parameters "
                                 f"{', '.join(self.parameters)}")
        if not self.ranks or any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0
                                 for k in self.ranks):
            raise ParameterError(f"ranks={self.ranks!r}, expected one or more integers >= 0")
        if isinstance(self.folds, bool) or not isinstance(self.folds, (int, np.integer)) or self.folds < 2:
            raise ParameterError(f"folds={self.folds!r}, expected an integer >= 2")

    def fit(self, template: Template, bodies: BodySet, measurements=None, landmarks: Landmarks | None = None,
            progress: Callable[[str], None] | None = None) -> "BodyShapeModel":
        """Measure, decompose, fit the PCA, calibrate and regress; returns self."""
        say = progress or (lambda step: None)
        self._check_parameters()
        n = len(bodies)
        if n < len(self.parameters) + 2:
            raise ParameterError(f"{n} examples for {len(self.parameters)} parameters; need at least "
                                 f"{len(self.parameters) + 2}")
        if bodies.points.shape[1] != template.n_vertices:
            raise TopologyError(f"examples have {bodies.points.shape[1]} vertices, the template has {template.n_vertices}")
        self.landmarks_ = landmarks if landmarks is not None else template_landmarks(template)
        say("measuring")
        if measurements is None:
            measurements = measure(bodies.points, template.face_vertex_counts, template.face_vertex_indices,
                                   bodies.sexes, self.landmarks_, names=bodies.names)
        values = {f: np.array(measurements.column(f), dtype=np.float64) for f in MEASUREMENT_FIELDS}
        say("decomposing")
        bv = decompose(template, bodies.points)
        return self.fit_vectors(template, bv, values, bodies.names, bodies.sexes, progress)

    def fit_vectors(self, template: Template, bv: BodyVectors, measurements: Mapping, names, sexes,
                    progress: Callable[[str], None] | None = None, select: bool = True) -> "BodyShapeModel":
        """fit() from decomposed bodies: bv (n, ...) body vectors, measurements {field: (n,)}; returns self.

        Cross-validation folds reuse one decomposition through this (``usdbody evaluate``);
        ``select=False`` skips the cross-validation and keeps the first of ``ranks``.
        """
        say = progress or (lambda step: None)
        self._check_parameters()
        say("PCA")
        pca = GroupedPCA(self.groups, self.variance, self.max_components).fit(bv)
        coeffs, _ = pca.transform(bv, residual=False)  # fitting needs no residual
        return self.fit_coefficients(template, pca, pca.stack_coefficients(coeffs), measurements, names, sexes,
                                     progress, select)

    def fit_coefficients(self, template: Template, pca: GroupedPCA, coefficients: np.ndarray, measurements: Mapping,
                         names, sexes, progress: Callable[[str], None] | None = None,
                         select: bool = True) -> "BodyShapeModel":
        """fit_vectors() after its PCA: a fitted GroupedPCA, the bodies' (n, K) coefficients and
        measurements {field: (n,)}; returns self. The chunked fit (usdbody.bulk.largefit) comes in here."""
        say = progress or (lambda step: None)
        self._check_parameters()
        if not hasattr(self, "landmarks_"):
            self.landmarks_ = template_landmarks(template)
        n = len(names)
        self.measurements_ = {f: np.asarray(measurements[f], dtype=np.float64) for f in MEASUREMENT_FIELDS}
        self.pca_ = pca
        self.coefficients_ = np.asarray(coefficients, dtype=np.float64)
        say("calibrating")
        if self.calibration:
            self.calibration_ = calibrate(self.measurements_, parse_constraints(self.calibration), self.calibration_bounds)
            self.weights_ = np.array(self.calibration_.weights, dtype=np.float64)
        else:
            self.calibration_ = None
            self.weights_ = np.ones(n)
        say("regressing")
        x = np.stack([self.measurements_[p] for p in self.parameters], axis=1)
        self.fit_notes_ = check_identifiable(x, self.weights_, self.parameters)
        fit = fit_wls(x, self.coefficients_, self.weights_, self.parameters, self.pca_.coefficient_names_)
        self.regression_ = prune(fit, self.prune_alpha) if self.prune_alpha is not None else fit
        self.parameters_ = tuple(self._info(p, x[:, i]) for i, p in enumerate(self.parameters))
        self._select(template, x, say, select)
        self.template_checksum_ = template_checksum(template)
        self.topology_checksum_ = topology_checksum(template)
        self.body_names_ = tuple(names)
        self.sexes_ = tuple(sexes)
        return self

    def settings(self) -> dict:
        """Constructor arguments that fit a model configured like this one (for refits on folds)."""
        groups = getattr(getattr(self, "pca_", None), "groups_", self.groups)
        return dict(parameters=self.parameters, variance=self.variance, max_components=self.max_components,
                    calibration=self.calibration, calibration_bounds=self.calibration_bounds,
                    prune_alpha=self.prune_alpha, groups=groups, method=self.method,
                    joint_params=self.joint_params, ranks=self.ranks,
                    folds=self.folds)

    def _joint_params(self) -> tuple:
        if self.joint_params is not None:
            return self.joint_params
        lengths = tuple(q for q in self.parameters if q in LENGTH_PARAMETERS)
        return lengths or self.parameters

    def fixed_slopes(self) -> np.ndarray:
        """(K, p) bool: the slopes the person model holds at 0 (joint translations on non-joint parameters)."""
        groups = {g.name: g.component for g in self.pca_.groups_}
        rows = np.array([groups[name.split(":")[0]] == "translations" for name in self.pca_.coefficient_names_])
        cols = np.array([q not in self.joint_params_ for q in self.parameters])
        return rows[:, None] & cols[None, :]

    def _select(self, template, x, say, select: bool = True) -> None:
        """Cross-validate the identity ranks; keep the person model of the best rank, or the linear one."""
        self.person_, self.selection_ = None, None
        self.pairs_, self.pair_selection_, self.change_ = None, None, "cross-sectional"
        self.joint_params_ = self._joint_params() if self.method == "person" else self.parameters
        self.method_ = self.method
        fixed = self.fixed_slopes()
        k = int(self.ranks[0])
        metric = None
        if select:
            say("cross-validating")
            metric = vertex_metric(self, template)
            self.selection_ = cross_validate(x, self.coefficients_, self.weights_, metric, self.ranks, self.folds,
                                             fixed if fixed.any() else None)
            k = self.selection_.best
        if self.method == "person":
            if metric is None:
                metric = vertex_metric(self, template) if k > 0 else np.eye(self.coefficients_.shape[1])
            self.person_ = fit_person_terms(x, self.coefficients_, self.weights_, metric, k,
                                            self.parameters, self.pca_.coefficient_names_,
                                            fixed if fixed.any() else None)

    def fit_pairs(self, template: Template, a_points, b_points, x_a, x_b, ranks=DEFAULT_PAIR_RANKS,
                  folds: int | None = None, progress: Callable[[str], None] | None = None,
                  min_spread: float = MIN_SPREAD) -> "BodyShapeModel":
        """Learn the change of shape from the same people in two states (see :mod:`usdbody.method.pairs`).

        a_points, b_points : (n, n_vertices, 3) person i in state a and b; x_a, x_b : (n, p) their
        measured parameters in model order. Cross-validation over folds of people (``folds``, default
        the model's) keeps the pairs' change or the cross-sectional one (``change_``); E(x) stays the
        examples'. min_spread: see :func:`usdbody.method.pairs.pair_basis`. Returns self.
        """
        say = progress or (lambda step: None)
        if self.method_ != "person":
            raise ParameterError("pairs: the linear model is the paper's (its change is learned across people); "
                                 "use --method person")
        x_a, x_b = np.asarray(x_a, float), np.asarray(x_b, float)
        say("encoding the pairs")
        c_a, c_b = (self.pca_.stack_coefficients(self.pca_.transform(decompose(template, np.asarray(p)),
                                                                     residual=False)[0]) for p in (a_points, b_points))
        c_a, c_b = np.atleast_2d(c_a), np.atleast_2d(c_b)
        dx, dc = x_b - x_a, c_b - c_a
        x_ex = np.stack([self.measurements_[p] for p in self.parameters], axis=1)
        basis, back, spread = pair_basis(dx, x_ex, self.parameters, min_spread)
        base = self.person_.slopes_for(np.zeros(self.person_.k))
        metric = vertex_metric(self, template)
        linear = _linear(x_ex, self.coefficients_, self.weights_)
        residual = self.coefficients_ - linear[0] - x_ex @ linear[1:]
        kmax = max(ranks)
        directions, _ = identity_directions(residual, metric, self.weights_, kmax)
        z = (c_a - linear[0] - x_a @ linear[1:]) @ directions.T
        self.change_ = "cross-sectional"
        cross = np.array([self.delta(c, s, t) for c, s, t in zip(c_a, x_a, x_b)])
        say("cross-validating the pairs")
        cv = cross_validate_pairs(dx, dc, z, cross, basis, back, base, metric, ranks, folds or self.folds, spread)
        k = cv.best if cv.best is not None else cv.ranks[int(np.argmin(cv.rms_m))]
        self.pairs_ = fit_pair_terms(dx, dc, z[:, :k], basis, back, base, linear, directions[:k], self.parameters,
                                     self.pca_.coefficient_names_)
        self.pair_selection_ = cv
        self.change_ = "pairs" if cv.best is not None else "cross-sectional"
        return self

    def _info(self, name, values):
        std, mean = _weighted_std(values, self.weights_)
        return ParameterInfo(name, unit_of(name), float(values.min()), float(values.max()), mean, std)

    # --- using ------------------------------------------------------------------------------

    @property
    def parameter_names(self) -> tuple:
        return tuple(p.name for p in self.parameters_)

    def check_template(self, template: Template, what: str = "body") -> None:
        """TopologyError / SkeletonMismatchError when a body's template differs from the model's."""
        if template.n_vertices != self.pca_.counts_["displacements"]:
            raise TopologyError(f"{what}: has {template.n_vertices} vertices, the model's template has "
                                f"{self.pca_.counts_['displacements']}")
        if template.n_joints != self.pca_.counts_["translations"]:
            raise SkeletonMismatchError(f"{what}: has {template.n_joints} joints, the model's template has "
                                        f"{self.pca_.counts_['translations']}")
        if topology_checksum(template) != self.topology_checksum_:
            raise TopologyError(f"{what}: faces or joint names differ from the model's template")

    def parameter_vector(self, values: Mapping[str, float], base=None, what: str = "target") -> np.ndarray:
        """(p,) values in model order; names not given keep ``base`` (p,)."""
        unknown = [k for k in values if k not in self.parameter_names]
        if unknown:
            raise ParameterError(f"{what}: unknown parameter {unknown[0]!r}; the model's parameters are "
                                 f"{', '.join(self.parameter_names)}")
        out = np.array(base, dtype=np.float64) if base is not None else np.full(len(self.parameters_), np.nan)
        for i, p in enumerate(self.parameter_names):
            if p in values:
                v = float(values[p])
                if not np.isfinite(v):
                    raise ParameterError(f"{what}: {p}={values[p]!r} is not a finite number")
                out[i] = v
        missing = [p for p, v in zip(self.parameter_names, out) if not np.isfinite(v)]
        if missing:
            raise ParameterError(f"{what}: no value for {', '.join(missing)}")
        return out

    def check_range(self, x: np.ndarray, allow_extrapolation: bool = False, what: str = "target") -> list:
        """Warn beyond 2 weighted SDs or outside the sample range; refuse beyond 3 SDs unless allowed."""
        return check_targets(x, self.parameters_, allow_extrapolation, what)

    def encode(self, template: Template, points) -> tuple:
        """Body -> (coefficients (K,), residual {group: (f,)}); the identity the modifier keeps."""
        bv = decompose(template, points)
        coeffs, residual = self.pca_.transform(bv)
        return self.pca_.stack_coefficients(coeffs), residual

    def decode(self, template: Template, coefficients: np.ndarray, residual=None) -> Shape:
        """(K,) coefficients (+ residual) -> Shape."""
        bv = self.pca_.inverse_transform(self.pca_.unstack_coefficients(coefficients), residual)
        return Shape(reconstruct(template, bv), joint_positions(template, bv), bv)

    def modify_encoded(self, template, coefficients, residual, x_src, x_trg) -> Shape:
        """b' = E(x_trg) + (b - E(x_src)) in coefficient space, residual kept."""
        return self.decode(template, coefficients + self.delta(coefficients, x_src, x_trg), residual)

    def delta(self, coefficients, x_src, x_trg) -> np.ndarray:
        """(K,) change of coefficients for the body ``coefficients`` (K,) moved from x_src (p,) to x_trg (p,)."""
        x_src, x_trg = np.asarray(x_src, dtype=np.float64), np.asarray(x_trg, dtype=np.float64)
        if getattr(self, "change_", "cross-sectional") == "pairs":
            return self.pairs_.delta(coefficients, x_src, x_trg)
        if getattr(self, "person_", None) is not None:
            return self.person_.delta(coefficients, x_src, x_trg)
        return self.regression_.delta(x_src, x_trg)

    def predict(self, x) -> np.ndarray:
        """E(x) (..., K): the average person's coefficients for parameters x (..., p)."""
        if getattr(self, "person_", None) is not None:
            return self.person_.predict_average(x)
        return self.regression_.predict(np.asarray(x, dtype=np.float64))

    def modify(self, template: Template, points, x_src, x_trg) -> Shape:
        """The body ``points`` moved from parameters x_src (p,) to x_trg (p,), identity kept."""
        c, r = self.encode(template, points)
        return self.modify_encoded(template, c, r, x_src, x_trg)

    def synthesize(self, template: Template, x) -> Shape:
        """The average body E(x) for parameters x (p,): no residual."""
        return self.decode(template, self.predict(np.asarray(x, dtype=np.float64)), None)

    def shape_per_unit(self, template: Template) -> dict:
        """{parameter: (n_vertices, 3)} rest-shape change per +1 unit of each parameter.

        Exact for any body, because the rest shape is linear in the body vector (skeleton_points is
        linear in (T, s)) and the body vector is linear in the coefficients.
        """
        from .decoder import point_maps

        maps = point_maps(self.pca_, template)  # the change per unit coefficient, built once
        # The average person's slopes; the person-dependent part needs a person (see delta).
        if getattr(self, "change_", "cross-sectional") == "pairs":
            slopes = self.pairs_.slopes_for(np.zeros(self.pairs_.k))
        elif getattr(self, "person_", None) is not None:
            slopes = self.person_.slopes_for(np.zeros(self.person_.k))
        else:
            slopes = self.regression_.slopes  # (K, p)
        return dict(zip(self.parameter_names, maps.per_unit(slopes)))

    # --- serialisation ----------------------------------------------------------------------

    def to_arrays(self) -> dict:
        """Every learned quantity as {key: numpy array or str}: the model asset's content."""
        d = {"parameters": np.array(self.parameter_names), "body_names": np.array(self.body_names_),
             "sexes": np.array(self.sexes_), "weights": self.weights_, "coefficients": self.coefficients_,
             "template_checksum": self.template_checksum_, "topology_checksum": self.topology_checksum_,
             "landmarks": self.landmarks_.to_json(), "settings": np.array([
                 self.variance, np.nan if self.max_components is None else self.max_components,
                 np.nan if self.prune_alpha is None else self.prune_alpha])}
        for f in MEASUREMENT_FIELDS:
            d[f"measurements/{f}"] = self.measurements_[f]
        d["parameter_info"] = np.array([[p.minimum, p.maximum, p.mean, p.std] for p in self.parameters_])
        pca = self.pca_
        d["pca/groups"] = np.array([f"{g.name}:{g.component}:{'' if g.axis is None else g.axis}" for g in pca.groups_])
        d["pca/counts"] = np.array([pca.counts_[c] for c in ("translations", "scales", "displacements")])
        d["pca/n_samples"] = np.array([pca.n_samples_])
        for g in pca.groups_:
            k = g.name
            d[f"pca/{k}/mean"] = pca.means_[k]
            d[f"pca/{k}/components"] = pca.components_[k]
            d[f"pca/{k}/explained_variance"] = pca.explained_variance_[k]
            d[f"pca/{k}/explained_variance_ratio"] = pca.explained_variance_ratio_[k]
            d[f"pca/{k}/total_variance"] = np.array([pca.total_variance_[k]])
        d.update(fit_to_arrays(self.regression_, "regression"))
        d["method"] = np.array([self.method, self.method_])
        d["joint_params"] = np.array(self.joint_params_)
        if self.selection_ is not None:
            sel = self.selection_
            d["selection/ranks"] = np.array(sel.ranks, dtype=np.int64)
            d["selection/rms_m"] = sel.rms_m
            d["selection/per_body"] = sel.per_body
            d["selection/folds"] = np.array([sel.folds], dtype=np.int64)
            d["selection/paper_rms_m"] = np.array([sel.paper_rms_m])
        if self.person_ is not None:
            d.update(self.person_.to_arrays("person"))
            d.update(fit_to_arrays(self.person_.fit, "person/fit"))
        if getattr(self, "pairs_", None) is not None:
            cv = self.pair_selection_
            d.update(self.pairs_.to_arrays("pairs"))
            d["pairs/change"] = np.array([self.change_])
            d["pairs/cv/ranks"] = np.array(cv.ranks, dtype=np.int64)
            d["pairs/cv/rms_m"] = cv.rms_m
            d["pairs/cv/per_pair"] = cv.per_pair
            d["pairs/cv/settings"] = np.array([cv.cross_sectional_rms_m, cv.folds, cv.n_pairs], dtype=np.float64)
            d["pairs/cv/spread"] = cv.spread
        c = self.calibration_
        if c is not None:
            d["calibration/constraints"] = np.array([str(x) for x in c.constraints])
            d["calibration/intercepts"] = np.array(c.intercepts, dtype=np.float64)
            for i, (b, a) in enumerate(zip(c.coefficients_before, c.coefficients_after)):
                d[f"calibration/constraint{i}/before"] = np.asarray(b, dtype=np.float64)
                d[f"calibration/constraint{i}/after"] = np.asarray(a, dtype=np.float64)
            d["calibration/n_negative"] = np.array([c.n_negative])
            d["calibration/bounds"] = np.array(c.bounds if c.bounds is not None else [np.nan, np.nan], dtype=np.float64)
        return d

    @classmethod
    def from_arrays(cls, d: Mapping) -> "BodyShapeModel":
        """Inverse of :meth:`to_arrays`."""
        s = d["settings"]
        m = cls(parameters=tuple(str(x) for x in d["parameters"]), variance=float(s[0]),
                max_components=None if np.isnan(s[1]) else int(s[1]),
                prune_alpha=None if np.isnan(s[2]) else float(s[2]))
        m.body_names_ = tuple(str(x) for x in d["body_names"])
        m.sexes_ = tuple(str(x) for x in d["sexes"])
        m.weights_ = np.asarray(d["weights"], dtype=np.float64)
        m.coefficients_ = np.asarray(d["coefficients"], dtype=np.float64)
        m.template_checksum_ = str(d["template_checksum"])
        m.topology_checksum_ = str(d["topology_checksum"])
        m.landmarks_ = Landmarks.from_json(str(d["landmarks"]))
        m.measurements_ = {f: np.asarray(d[f"measurements/{f}"], dtype=np.float64) for f in MEASUREMENT_FIELDS}
        info = np.asarray(d["parameter_info"], dtype=np.float64).reshape(-1, 4)
        m.parameters_ = tuple(ParameterInfo(p, unit_of(p), *map(float, row)) for p, row in zip(m.parameters, info))
        pca = GroupedPCA.__new__(GroupedPCA)
        groups = []
        for spec in d["pca/groups"]:
            name, comp, axis = str(spec).split(":")
            groups.append(PCAGroup(name, comp, None if axis == "" else int(axis)))
        pca.groups, pca.groups_ = tuple(groups), tuple(groups)
        pca.variance, pca.max_components = m.variance, m.max_components
        pca.counts_ = dict(zip(("translations", "scales", "displacements"), (int(x) for x in d["pca/counts"])))
        pca.n_samples_ = int(np.asarray(d["pca/n_samples"])[0])
        pca.means_, pca.components_, pca.explained_variance_, pca.explained_variance_ratio_ = {}, {}, {}, {}
        pca.n_components_, pca.total_variance_, pca.n_features_ = {}, {}, {}
        for g in groups:
            k = g.name
            pca.means_[k] = np.asarray(d[f"pca/{k}/mean"], dtype=np.float64)
            comps = np.asarray(d[f"pca/{k}/components"], dtype=np.float64)
            pca.components_[k] = comps.reshape(-1, pca.means_[k].size) if comps.size else comps.reshape(0, pca.means_[k].size)
            pca.explained_variance_[k] = np.asarray(d[f"pca/{k}/explained_variance"], dtype=np.float64)
            pca.explained_variance_ratio_[k] = np.asarray(d[f"pca/{k}/explained_variance_ratio"], dtype=np.float64)
            pca.total_variance_[k] = float(np.asarray(d[f"pca/{k}/total_variance"])[0])
            pca.n_components_[k] = int(pca.components_[k].shape[0])
            pca.n_features_[k] = int(pca.means_[k].size)
        pca.coefficient_names_ = tuple(f"{g.name}:{i}" for g in groups for i in range(pca.n_components_[g.name]))
        m.pca_ = pca
        m.regression_ = fit_from_arrays(d, "regression")
        m.selection_, m.person_, m.method_ = None, None, "linear"
        m.method, m.joint_params_ = "linear", m.parameters
        if "method" in d:  # older assets hold the linear model only
            m.method, m.method_ = (str(v) for v in d["method"])
            m.joint_params_ = tuple(str(v) for v in d["joint_params"])
            m.joint_params = m.joint_params_
        if "selection/ranks" in d:
            m.selection_ = CVResult(tuple(int(k) for k in d["selection/ranks"]), np.asarray(d["selection/rms_m"], float),
                                    np.asarray(d["selection/per_body"], float).reshape(len(d["selection/ranks"]), -1),
                                    int(np.asarray(d["selection/folds"])[0]),
                                    float(np.asarray(d["selection/paper_rms_m"])[0]))
            m.ranks, m.folds = m.selection_.ranks, m.selection_.folds
        if m.method_ == "person":
            k = int(np.asarray(d["person/k"])[0])
            K = m.coefficients_.shape[1]
            m.person_ = PersonTerms(k, np.asarray(d["person/x_mean"], float),
                                    np.asarray(d["person/linear"], float).reshape(-1, K),
                                    np.asarray(d["person/directions"], float).reshape(k, K),
                                    fit_from_arrays(d, "person/fit"))
        elif m.method_ != "linear":
            raise ValueError(f"unknown model method {m.method_!r}")
        m.pairs_, m.pair_selection_, m.change_ = None, None, "cross-sectional"
        if "pairs/change" in d:
            m.pairs_ = PairTerms.from_arrays(d, "pairs")
            m.change_ = str(np.asarray(d["pairs/change"]).ravel()[0])
            cs, folds, n_pairs = (float(v) for v in np.asarray(d["pairs/cv/settings"], float))
            ranks = tuple(int(k) for k in np.asarray(d["pairs/cv/ranks"]).ravel())
            m.pair_selection_ = PairCV(ranks, np.asarray(d["pairs/cv/rms_m"], float).ravel(), cs,
                                       np.asarray(d["pairs/cv/per_pair"], float).reshape(len(ranks) + 1, -1),
                                       int(folds), int(n_pairs), np.asarray(d["pairs/cv/spread"], float).ravel())
        if "calibration/constraints" in d:
            cons = parse_constraints([str(x) for x in d["calibration/constraints"]])
            b = np.asarray(d["calibration/bounds"], dtype=np.float64)
            m.calibration = tuple(str(x) for x in d["calibration/constraints"])
            m.calibration_ = CalibrationResult(
                weights=m.weights_, constraints=cons,
                intercepts=tuple(float(x) for x in d["calibration/intercepts"]),
                coefficients_before=tuple(np.asarray(d[f"calibration/constraint{i}/before"]) for i in range(len(cons))),
                coefficients_after=tuple(np.asarray(d[f"calibration/constraint{i}/after"]) for i in range(len(cons))),
                n_negative=int(np.asarray(d["calibration/n_negative"])[0]),
                bounds=None if np.isnan(b).all() else (float(b[0]), float(b[1])))
            m.calibration_bounds = m.calibration_.bounds
        else:
            m.calibration, m.calibration_ = None, None
        return m


def vertex_metric(model: "BodyShapeModel", template: Template) -> np.ndarray:
    """(K, K) R with ‖R Δc‖² the mean squared vertex move of a coefficient change Δc (K,).

    The rest shape is linear in the coefficients, so decoding each unit coefficient gives the
    columns of that linear map U (3n, K); R is the symmetric root of UᵀU / n.
    """
    k = model.coefficients_.shape[1]
    base = model.decode(template, np.zeros(k)).points.ravel()
    u = np.stack([model.decode(template, np.eye(k)[i]).points.ravel() - base for i in range(k)], axis=1)
    evals, evecs = np.linalg.eigh(u.T @ u / template.n_vertices)
    return (evecs * np.sqrt(np.clip(evals, 0.0, None))) @ evecs.T
