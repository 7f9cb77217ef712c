"""Random adult MakeHuman bodies (macro sliders + local modifiers) as a BodySet with reference joints."""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from scipy.special import ndtr

from ..errors import ComputationError, ParameterError, SourceError
from .source import Macros, MakeHumanSource, evaluate_placements, macro_target_weights
from ..types import SEXES, BodySet, Template

GENERATOR = "usdbody.makehuman_population"  # as recorded in sets' provenance (a name, not a module path)

# Slider ranges per sex. Measured statures (age 0.5, no local modifiers) are 159 cm
# (women) and 173 cm (men) at height 0.5, changing about 74 cm per unit below 0.5 and
# 144 cm per unit above: these ranges give about 142-188 cm and 154-199 cm before the
# local modifiers (each of which moves stature by at most about 4 cm), and bodies
# outside STATURE_CM are redrawn. Gender is exactly 0 or 1: the sexes stay distinct and
# each needs half of the macro targets.
RANGES = {
    "female": {"gender": (0.0, 0.0), "height": (0.28, 0.70)},
    "male": {"gender": (1.0, 1.0), "height": (0.24, 0.68)},
}
STATURE_CM = {"female": (141.0, 194.0), "male": (151.0, 204.0)}
MIN_SEPARATION = 0.006  # metres of mean vertex distance to every earlier body
MAX_ATTEMPTS = 200
AGE = (0.5, 0.8)  # MakeHuman: 0.5 is 25 years, 1.0 is 90; adults only
MUSCLE = (0.15, 0.85)
PROPORTIONS = (0.25, 0.9)
N_LOCAL = 12
LOCAL_RANGE = 0.4
REGIONS = ("arms", "breast", "buttocks", "hip", "legs", "neck", "pelvis", "stomach", "torso")
# Translations only move a region, pregnancy is a state rather than a build, and
# bulge/nipple targets are sex details that barely change the body's shape.
_EXCLUDE = ("-trans-", "pregnant", "bulge", "nipple")


def local_modifier_names(source: MakeHumanSource, sex: str) -> list[str]:
    """Sorted eligible local modifiers (``"<region>/<name>"``, both sides at once) for ``sex``."""
    _check_sex(sex)
    names = []
    for name in source.modifiers():
        region, mod = name.split("/", 1)
        if region not in REGIONS or mod.startswith(("l-", "r-")) or any(x in mod for x in _EXCLUDE):
            continue
        if sex == "male" and region == "breast":
            continue
        names.append(name)
    return sorted(names)


def _check_sex(sex):
    if sex not in SEXES:
        raise ParameterError(f"sex={sex!r}, expected one of {', '.join(SEXES)}")


def copula_rho(skew: float) -> float:
    """Normal-copula correlation giving Pearson correlation ``skew`` between uniform marginals.

    For a Gaussian copula, corr(U1, U2) = (6 / pi) * asin(rho / 2); this inverts it.
    """
    return 2.0 * math.sin(math.pi * skew / 6.0)


def draw_macros(rng: np.random.Generator, count: int, sex: str, skew: float = -0.6) -> list[Macros]:
    """Random adult macro sliders.

    Weight is uniform on [0, 1] and height uniform on the sex's range, coupled by a
    Gaussian copula so that corr(height, weight) = ``skew`` (Pearson, exact in
    expectation). Returns ``count`` Macros.
    """
    _check_sex(sex)
    r = RANGES[sex]
    rho = copula_rho(skew)
    z = rng.standard_normal((count, 2))
    u_w = ndtr(z[:, 0])
    u_h = ndtr(rho * z[:, 0] + math.sqrt(max(0.0, 1.0 - rho * rho)) * z[:, 1])
    lo, hi = r["height"]
    height = lo + (hi - lo) * u_h
    gender = rng.uniform(*r["gender"], count)
    age = rng.uniform(*AGE, count)
    muscle = rng.uniform(*MUSCLE, count)
    props = rng.uniform(*PROPORTIONS, count)
    eth = rng.dirichlet(np.ones(3), count)
    return [
        Macros(
            gender=gender[i], age=age[i], muscle=muscle[i], weight=u_w[i], height=height[i],
            proportions=props[i], african=eth[i, 0], asian=eth[i, 1], caucasian=eth[i, 2],
        )
        for i in range(count)
    ]


def _check_targets(source: MakeHumanSource, macros: Macros, local: Mapping[str, float]):
    """Population bodies must not silently lose targets (e.g. run on the vendored subset)."""
    rels = [r for r, _ in macro_target_weights(macros)]
    mods = source.modifiers()
    for name, v in local.items():
        rels += list(mods[name][0] if v > 0 else mods[name][1])
    missing = [r for r in rels if source.target(r) is None]
    if missing:
        raise SourceError(
            f"{source.root / 'targets'}: missing {len(missing)} target(s) such as {missing[0]}; "
            "the population generator needs the full MakeHuman targets"
        )


def body_from_provenance(
    source: MakeHumanSource, provenance: Mapping, *, full: bool = False, local: Mapping[str, float] | None = None, **macros
) -> np.ndarray:
    """Rebuild a population body from its provenance, optionally with sliders changed.

    provenance : a BodySet provenance entry (keys ``macros`` and ``local``).
    local : modifier values to set (merged over the stored ones).
    macros : macro sliders to override, e.g. ``weight=0.8`` for the same person heavier.
    Returns (13380, 3) float64 body points in metres (``full=True``: all vertices).
    """
    try:
        m = dict(provenance["macros"])
        loc = dict(provenance["local"])
    except (KeyError, TypeError):
        raise ParameterError("provenance must have 'macros' and 'local' entries (from sample_population)") from None
    unknown = sorted(set(macros) - set(Macros().as_dict()))
    if unknown:
        raise ParameterError(f"unknown macro slider {unknown[0]!r}; expected one of {', '.join(Macros().as_dict())}")
    m.update(macros)
    loc.update(local or {})
    pts = source.body_points(Macros(**m), loc)
    return pts if full else pts[: source.base_mesh().n_body]


class _Separation:
    """Tells whether a body lies within MIN_SEPARATION (mean vertex distance) of an earlier one.

    The exact test against every earlier body made the population quadratic in its size. Part
    centroids give a lower bound on the mean distance (the mean of norms is at least the norm of
    the mean, part by part), so only bodies the bound cannot rule out get the exact test, and
    the decisions, hence the output, stay those of the exact test alone.
    """

    CELL = 0.08  # metres: the parts are the cells of a grid over the first body

    def __init__(self, count: int, n_body: int):
        self._count = 0
        self._labels = None
        self._centroids = None
        self._n_body = n_body
        self._capacity = count

    def _part_centroids(self, body: np.ndarray) -> np.ndarray:
        # bincount sums each part in vertex order, as np.add.at does, at a tenth of its cost.
        sums = np.stack([np.bincount(self._labels, body[:, c], self._n_parts) for c in range(3)], axis=1)
        return sums / self._sizes[:, None]

    def too_close(self, points: np.ndarray, body: np.ndarray) -> bool:
        """points : (count, n_body, 3), of which the first ``self._count`` are accepted; body : (n_body, 3)."""
        if self._count == 0:
            return False
        c = self._part_centroids(body)
        bound = np.linalg.norm(self._centroids[: self._count] - c, axis=2) @ self._share
        # The bound is exact maths but rounded sums: keep a margin so no close body is skipped.
        cand = np.flatnonzero(bound < MIN_SEPARATION * (1.0 + 1e-6) + 1e-12)
        if not len(cand):
            return False
        return bool(np.linalg.norm(points[cand] - body, axis=2).mean(axis=1).min() < MIN_SEPARATION)

    def accept(self, body: np.ndarray) -> None:
        if self._labels is None:
            cells = np.floor(body / self.CELL).astype(np.int64)
            _, self._labels = np.unique(cells, axis=0, return_inverse=True)
            self._labels = self._labels.ravel()
            self._n_parts = int(self._labels.max()) + 1
            self._sizes = np.bincount(self._labels, minlength=self._n_parts).astype(np.float64)
            self._share = self._sizes / self._n_body
            self._centroids = np.empty((self._capacity, self._n_parts, 3))
        self._centroids[self._count] = self._part_centroids(body)
        self._count += 1


def _rig_order(source: MakeHumanSource, template: Template | None) -> tuple:
    """(rig name, its spec, (n_joints,) spec joint of each template joint)."""
    rig = str(template.info.get("rig", "game_engine")) if template is not None else "game_engine"
    spec = source.rig_spec(rig)
    order = np.arange(len(spec.bone_names))
    if template is not None:
        names = template.rig.joint_names
        bones = [p.rsplit("/", 1)[-1] for p in spec.joint_paths]  # bone names as joint identifiers
        missing = sorted(set(names) - set(bones))
        if missing or len(names) != len(bones):
            raise ParameterError(f"template joints do not match rig {rig!r} (e.g. {missing[:1] or names[:1]})")
        order = np.array([bones.index(n) for n in names])
    return rig, spec, order


def sample_population(
    source: MakeHumanSource,
    count: int,
    sex: str,
    seed: int,
    skew: float = -0.6,
    template: Template | None = None,
) -> BodySet:
    """``count`` random adult bodies of one sex, in correspondence with the template.

    Returns a BodySet: names ``<sex>_000``..., points (count, 13380, 3) metres Y-up,
    provenance (generator, seed, index, skew, macros, local), and reference_joints
    (count, n_joints, 3): the rig's placement rules on each full mesh, in the order of
    the template's joints (rig ``template.info["rig"]``, else game_engine).
    """
    _check_sex(sex)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ParameterError(f"count={count!r}, expected an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed={seed!r}, expected an integer >= 0")
    skew = float(skew)
    if not (np.isfinite(skew) and -1.0 <= skew <= 1.0):
        raise ParameterError(f"skew={skew!r}, expected a correlation in [-1, 1]")
    rig, spec, order = _rig_order(source, template)
    n_body = source.base_mesh().n_body

    rng = np.random.default_rng(int(seed))
    eligible = local_modifier_names(source, sex)
    k = min(N_LOCAL, len(eligible))
    groups = source.vertex_groups()
    lo_cm, hi_cm = STATURE_CM[sex]
    points = np.empty((count, n_body, 3))
    joints = np.empty((count, len(order), 3))
    provenance, names = [], []
    width = max(3, len(str(count - 1)))
    separation = _Separation(count, n_body)
    for i in range(count):
        for _attempt in range(MAX_ATTEMPTS):
            # Each attempt draws afresh, so the sample stays a function of the seed alone.
            macros = draw_macros(rng, 1, sex, skew)[0]
            pick = rng.choice(len(eligible), size=k, replace=False)
            values = rng.uniform(-LOCAL_RANGE, LOCAL_RANGE, k)
            local = {eligible[j]: float(v) for j, v in sorted(zip(pick.tolist(), values.tolist()))}
            _check_targets(source, macros, local)
            full = source.body_points(macros, local)
            body = full[:n_body]
            stature = 100.0 * float(np.ptp(body[:, 1]))
            if not lo_cm <= stature <= hi_cm:
                continue
            if separation.too_close(points, body):
                continue
            break
        else:
            raise ComputationError(
                f"sample_population: no acceptable body {i} after {MAX_ATTEMPTS} draws "
                f"(stature {lo_cm}-{hi_cm} cm, {MIN_SEPARATION * 1000:.0f} mm from the others)"
            )
        points[i] = body
        separation.accept(body)
        joints[i] = evaluate_placements(spec, full, groups)[0][order]
        names.append(f"{sex}_{i:0{width}d}")
        provenance.append(
            {
                "generator": GENERATOR,
                "seed": int(seed),
                "index": i,
                "skew": skew,
                "rig": rig,
                "stature_cm": stature,
                "macros": macros.as_dict(),
                "local": dict(sorted(local.items())),
            }
        )
    return BodySet(tuple(names), (sex,) * count, points, tuple(provenance), joints)


def twin_population(
    source: MakeHumanSource,
    count: int,
    sex: str,
    seed: int,
    weights=((0.1, 0.3), (0.7, 0.9)),
    skew: float = 0.0,
    template: Template | None = None,
) -> tuple:
    """The same ``count`` people at two weight sliders: (BodySet a, BodySet b), names alike.

    The people are :func:`sample_population`'s (seed, skew); person i's weights are drawn, in
    order, uniform on weights[0] then on weights[1] by a generator seeded with ``seed`` (as
    tools/heldback_check.py draws its twins), and each body is :func:`body_from_provenance`'s.
    Provenance entries gain ``twin`` ("a"/"b") and carry the weight used.
    """
    (lo_a, hi_a), (lo_b, hi_b) = (tuple(float(v) for v in w) for w in weights)
    if not (0.0 <= lo_a <= hi_a <= 1.0 and 0.0 <= lo_b <= hi_b <= 1.0):
        raise ParameterError(f"twin weights {weights!r}: expected two ranges LO<=HI within [0, 1]")
    people = sample_population(source, count, sex, seed, skew=skew, template=template)
    _, spec, order = _rig_order(source, template)
    groups = source.vertex_groups()
    n_body = source.base_mesh().n_body
    rng = np.random.default_rng(int(seed))
    states = {"a": ([], [], []), "b": ([], [], [])}
    for prov in people.provenance:
        for twin, w in zip("ab", (rng.uniform(lo_a, hi_a), rng.uniform(lo_b, hi_b))):
            full = body_from_provenance(source, prov, full=True, weight=w)
            pts, jts, provs = states[twin]
            pts.append(full[:n_body])
            jts.append(evaluate_placements(spec, full, groups)[0][order])
            provs.append({**prov, "twin": twin, "stature_cm": 100.0 * float(np.ptp(full[:n_body, 1])),
                          "macros": {**prov["macros"], "weight": float(w)}})
    return tuple(BodySet(people.names, people.sexes, np.array(pts), tuple(provs), np.array(jts))
                 for pts, jts, provs in states.values())
