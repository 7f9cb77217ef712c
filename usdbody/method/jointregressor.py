"""Sparse affine joint regressors: surface vertices to joint centres, learned from MakeHuman bodies.

A joint regressor predicts each joint centre as a weighted sum of template vertices,
``joint_j = sum_k w_jk * q[S_jk]`` with ``sum_k w_jk = 1`` (affine, so it commutes with
any rigid or affine motion of the body). :func:`usdbody.method.bodyvector.decompose` uses it
to place the joints of a body where the rig's placement rules would put them.

Why it works on MakeHuman: the rig rules place joints at centroids of helper
``joint-*`` cubes, and both the cubes and the skin move linearly with the same shape
targets, so a linear map from enough nearby vertices is close to exact. Fit
(:func:`fit_joint_regressor`), per joint ``j`` with support ``S`` of its ``K`` nearest
template vertices (to the bind centre)::

    minimise_w  sum_b |X_b^T w - y_b|^2 + 3 b * ridge * |w|^2   subject to  1^T w = 1

with ``X_b`` (K, 3) the support points of body b and ``y_b`` (3,) its reference joint.
``ridge`` (m^2) is the variance of independent vertex noise the map should tolerate:
the expected squared error that such noise adds is ``3 * ridge * |w|^2`` per body, so
the penalty trades exactness on clean MakeHuman meshes for robustness on noisy ones
(default: 0.5 mm noise). The template itself joins the training set with a large
weight (``anchor``), so the regressor gives the bind centres on the template. Writing ``w = 1/K + v`` with ``1^T v = 0`` makes the
constraint implicit once every ``X_b`` is centred on its own mean, and the problem is
solved in whichever of its primal (K unknowns) or dual (3b unknowns) forms is smaller.

:func:`train_for_template` is what the MakeHuman importer calls: it generates the
training bodies (population bodies of both sexes plus wide-range bodies, seeds >= 9000,
disjoint from the sample sets), fits, and reports accuracy on held-out bodies.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InputError, SkeletonMismatchError, SourceError, TopologyError
from ..types import BodySet, JointRegressor, Template
from .skinning import weighted_joints

DEFAULT_SUPPORT = 1000
DEFAULT_RIDGE = 0.5e-3**2  # (0.5 mm)^2 of vertex noise
DEFAULT_ANCHOR = 1e4  # weight of the template itself as a training body

# Training set of train_for_template (seeds >= 9000: the sample sets use lower seeds).
TRAIN_SEED = 9000
N_POPULATION_PER_SEX = 38
N_WIDE_PER_SEX = 37
N_HELDOUT_PER_SEX = 20
WIDE_LOCAL = 16  # local modifiers per wide-range body
WIDE_LOCAL_RANGE = 0.8
WIDE_EXTRA_REGIONS = ("hands", "feet")

__all__ = [
    "fit_joint_regressor",
    "attach_regressor",
    "joint_errors",
    "accuracy",
    "format_accuracy",
    "wide_bodies",
    "training_bodies",
    "train_for_template",
    "DEFAULT_SUPPORT",
    "DEFAULT_RIDGE",
    "DEFAULT_ANCHOR",
]


def _check_bodies(template: Template, bodies: BodySet) -> None:
    n, m = template.n_vertices, template.n_joints
    if bodies.points.ndim != 3 or bodies.points.shape[1:] != (n, 3):
        raise TopologyError(
            f"bodies have points of shape {bodies.points.shape}, template {template.name!r} has {n} vertices"
        )
    if bodies.reference_joints is None:
        raise InputError("bodies carry no reference_joints; a joint regressor is learned from known joint centres")
    if bodies.reference_joints.shape != (len(bodies), m, 3):
        raise SkeletonMismatchError(
            f"bodies have reference joints of shape {bodies.reference_joints.shape}, template has {m} joints"
        )
    if not (np.isfinite(bodies.points).all() and np.isfinite(bodies.reference_joints).all()):
        raise InputError("bodies contain NaN/inf points or reference joints")


def _spd_solve(gram: np.ndarray, lam: float, rhs: np.ndarray) -> np.ndarray:
    """Solve (gram + lam I) x = rhs: Cholesky when lam > 0, minimum-norm least squares otherwise."""
    import scipy.linalg  # on first use: fitting needs it, modify does not
    if lam > 0:
        return scipy.linalg.cho_solve(scipy.linalg.cho_factor(gram + lam * np.eye(len(gram))), rhs)
    return np.linalg.lstsq(gram, rhs, rcond=None)[0]


def fit_joint_regressor(
    template: Template, bodies: BodySet, n_support: int = DEFAULT_SUPPORT, ridge: float = DEFAULT_RIDGE,
    anchor: float = DEFAULT_ANCHOR,
) -> JointRegressor:
    """Learn a sparse affine regressor from bodies with known joint centres.

    template : Template (its rest points and bind centres choose the supports)
    bodies : BodySet with points (b, n, 3) and reference_joints (b, m, 3), skeleton space
        (the template's geomBindTransform is ignored: MakeHuman templates have identity).
    n_support : int, K, vertices per joint (the K nearest to the joint's bind centre).
    ridge : float, m^2, vertex-noise variance the map should tolerate (module docstring).
    anchor : float >= 0, weight of the template itself (rest points -> bind centres) as one
        more training body; the default makes the regressor reproduce the bind centres on
        the template to well under a millimetre, so that the template decomposes to the
        identity body vector (T = 0, s = 1, D = 0). 0 disables.

    Returns JointRegressor with indices (m, K) int32 and weights (m, K) float64, rows
    summing to 1. Deterministic.
    """
    _check_bodies(template, bodies)
    n, m, b = template.n_vertices, template.n_joints, len(bodies)
    k = int(n_support)
    if not 1 <= k <= n:
        raise InputError(f"n_support={n_support!r}, expected 1..{n}")
    if not (np.isfinite(ridge) and ridge >= 0):
        raise InputError(f"ridge={ridge!r}, expected a non-negative number")
    if not (np.isfinite(anchor) and anchor >= 0):
        raise InputError(f"anchor={anchor!r}, expected a non-negative number")
    lam = 3.0 * b * float(ridge)
    centres = template.rig.bind_positions
    # Training rows: the bodies, then (if anchored) the template with weight sqrt(anchor)
    # on its rows, i.e. `anchor` on its squared residual.
    pts, ref = bodies.points, bodies.reference_joints
    row_w = np.ones(b)
    if anchor > 0:
        pts = np.concatenate([pts, template.points[None]])
        ref = np.concatenate([ref, centres[None]])
        row_w = np.append(row_w, np.sqrt(float(anchor)))
    b_rows = len(row_w)
    indices = np.empty((m, k), dtype=np.int64)
    weights = np.empty((m, k))
    for j in range(m):  # a loop over joints (tens); each fit is one small dense solve
        dist = np.linalg.norm(template.points - centres[j], axis=1)
        sup = np.argsort(dist, kind="stable")[:k]
        x = pts[:, sup, :]  # (b, K, 3)
        mean = x.mean(axis=1)  # (b, 3)
        # xc[(b, c), k] = r_b (x[b, k, c] - mean[b, c]): rows are one coordinate of one body,
        # weighted by the body's row weight r_b.
        xc = ((x - mean[:, None, :]) * row_w[:, None, None]).transpose(0, 2, 1).reshape(3 * b_rows, k)
        y = ((ref[:, j, :] - mean) * row_w[:, None]).reshape(3 * b_rows)
        if k <= 3 * b_rows:
            # Primal: (xc^T xc + lam I) v = xc^T y; v is orthogonal to 1 because the
            # rows of xc are centred (xc 1 = 0), or projected below when lam = 0.
            v = _spd_solve(xc.T @ xc, lam, xc.T @ y)
        else:
            # Dual: v = xc^T (xc xc^T + lam I)^-1 y lies in the span of the centred rows.
            v = xc.T @ _spd_solve(xc @ xc.T, lam, y)
        v -= v.mean()  # exact affine constraint even when lam = 0 leaves a null direction
        indices[j] = sup
        weights[j] = 1.0 / k + v
    return JointRegressor(indices, weights)


def attach_regressor(template: Template, regressor: JointRegressor) -> Template:
    """A copy of the template that carries ``regressor`` (validated against it)."""
    m, n = template.n_joints, template.n_vertices
    if regressor.indices.shape != regressor.weights.shape or regressor.indices.ndim != 2:
        raise InputError(f"regressor indices {regressor.indices.shape} and weights {regressor.weights.shape} differ")
    if regressor.indices.shape[0] != m:
        raise SkeletonMismatchError(f"regressor has {regressor.indices.shape[0]} joints, template {template.name!r} has {m}")
    if regressor.indices.size and (regressor.indices.min() < 0 or regressor.indices.max() >= n):
        raise TopologyError(f"regressor refers to vertices outside 0..{n - 1} of template {template.name!r}")
    sums = regressor.weights.sum(axis=1)
    if not np.allclose(sums, 1.0, atol=1e-6):
        raise InputError(f"regressor rows must sum to 1 (affine); joint {int(np.argmax(np.abs(sums - 1)))} sums to "
                         f"{sums[np.argmax(np.abs(sums - 1))]:.6g}")
    return template.replace(joint_regressor=regressor)


def joint_errors(regressor: JointRegressor, bodies: BodySet) -> np.ndarray:
    """Distances (metres) between regressed and reference joints: (b, m) float64."""
    if bodies.reference_joints is None:
        raise InputError("bodies carry no reference_joints")
    out = np.empty(bodies.reference_joints.shape[:2])
    for i in range(len(bodies)):  # one body at a time keeps the (m, K, 3) gather small
        out[i] = np.linalg.norm(regressor(bodies.points[i]) - bodies.reference_joints[i], axis=-1)
    return out


def accuracy(template: Template, errors: np.ndarray, joints: np.ndarray | None = None) -> dict:
    """Summary of joint errors over the weighted joints (or the given joint mask).

    errors : (b, m) metres. joints : (m,) bool or None (default: joints with skin weight).
    Returns dict with mean, p95, worst (metres), worst_joint (name), worst_body (index),
    per_joint: name -> (mean, p95, worst).
    """

    mask = weighted_joints(template) if joints is None else np.asarray(joints, bool)
    e = errors[:, mask]
    names = np.asarray(template.rig.joint_names)[mask]
    b, jw = np.unravel_index(int(np.argmax(e)), e.shape)
    return {
        "mean": float(e.mean()),
        "p95": float(np.percentile(e, 95)),
        "worst": float(e.max()),
        "worst_joint": str(names[jw]),
        "worst_body": int(b),
        "per_joint": {
            str(nm): (float(e[:, i].mean()), float(np.percentile(e[:, i], 95)), float(e[:, i].max()))
            for i, nm in enumerate(names)
        },
    }


def format_accuracy(acc: dict) -> str:
    """One line: mean / p95 / worst in mm and the worst joint."""
    return (f"mean {1e3 * acc['mean']:.2f} mm, p95 {1e3 * acc['p95']:.2f} mm, "
            f"worst {1e3 * acc['worst']:.2f} mm ({acc['worst_joint']})")


# --------------------------------------------------------------------------- MakeHuman training


def wide_bodies(source, template: Template, count: int, seed: int) -> BodySet:
    """MakeHuman bodies over wider slider ranges than the population generator's.

    Macros uniform over the adult range (gender 0..1, age 0.5..1, muscle, weight, height,
    proportions 0..1, ethnicity Dirichlet(1,1,1)); ``WIDE_LOCAL`` local modifiers per body,
    uniform in +-``WIDE_LOCAL_RANGE``, from the population's eligible modifiers of both
    sexes plus the hand and foot regions (those whose targets the source has). They keep the regressor accurate for bodies that
    shape modification pushes outside the population. Returns a BodySet (sex by gender
    slider) with reference_joints in the template's joint order.
    """
    from ..makehuman.source import Macros, evaluate_placements
    from ..makehuman.population import local_modifier_names

    rig = str(template.info.get("rig", "game_engine"))
    spec = source.rig_spec(rig)
    bones = [p.rsplit("/", 1)[-1] for p in spec.joint_paths]  # bone names as joint identifiers
    order = np.array([bones.index(nm) for nm in template.rig.joint_names])
    mods = source.modifiers()
    candidates = set(local_modifier_names(source, "female")) | set(local_modifier_names(source, "male")) | {
        nm for nm in mods
        if nm.split("/", 1)[0] in WIDE_EXTRA_REGIONS and not nm.split("/", 1)[1].startswith(("l-", "r-"))
    }
    # Only modifiers whose targets the source has (a vendored subset may lack hands/feet),
    # so that the provenance lists what really shaped each body.
    eligible = sorted(nm for nm in candidates if all(source.target(r) is not None for r in mods[nm][0] + mods[nm][1]))
    if not eligible:
        raise SourceError(f"{source.root}: no local modifier targets found for wide-range training bodies")
    rng = np.random.default_rng(int(seed))
    groups = source.vertex_groups()
    n_body = template.n_vertices
    points = np.empty((count, n_body, 3))
    joints = np.empty((count, template.n_joints, 3))
    sexes, prov = [], []
    for i in range(count):
        u = rng.uniform(size=6)
        eth = rng.dirichlet(np.ones(3))
        macros = Macros(gender=u[0], age=0.5 + 0.5 * u[1], muscle=u[2], weight=u[3], height=u[4],
                        proportions=u[5], african=eth[0], asian=eth[1], caucasian=eth[2])
        pick = rng.choice(len(eligible), size=min(WIDE_LOCAL, len(eligible)), replace=False)
        vals = rng.uniform(-WIDE_LOCAL_RANGE, WIDE_LOCAL_RANGE, pick.size)
        local = {eligible[p]: float(v) for p, v in sorted(zip(pick.tolist(), vals.tolist()))}
        full = source.body_points(macros, local)
        if full.shape[0] <= n_body:
            raise SourceError(f"{source.root}: base mesh has no helper geometry; joint placement rules need it")
        points[i] = full[:n_body]
        joints[i] = evaluate_placements(spec, full, groups)[0][order]
        sexes.append("male" if macros.gender >= 0.5 else "female")
        prov.append({"generator": __name__ + ".wide_bodies", "seed": int(seed), "index": i,
                     "macros": macros.as_dict(), "local": local})
    names = tuple(f"wide_{seed}_{i:03d}" for i in range(count))
    return BodySet(names, tuple(sexes), points, tuple(prov), joints)


def _concat(sets) -> BodySet:
    return BodySet(
        tuple(n for s in sets for n in s.names),
        tuple(x for s in sets for x in s.sexes),
        np.concatenate([s.points for s in sets]),
        tuple(p for s in sets for p in s.provenance),
        np.concatenate([s.reference_joints for s in sets]),
    )


TRAINING_STEPS = 6  # the progress callback's calls in train_for_template


def training_bodies(source, template: Template, seed: int = TRAIN_SEED,
                    n_population: int = N_POPULATION_PER_SEX, n_wide: int = N_WIDE_PER_SEX,
                    progress=None) -> BodySet:
    """Training set: ``n_population`` population bodies per sex (seeds ``seed``,
    ``seed + 1``) plus ``2 * n_wide`` wide-range bodies (seed ``seed + 2``)."""
    from ..makehuman.population import sample_population

    say = progress or (lambda step: None)
    sets = []
    for i, sex in enumerate(("female", "male")):
        say(f"generating {n_population} {sex} training bodies")
        sets.append(sample_population(source, n_population, sex, seed + i, template=template))
    say(f"generating {2 * n_wide} wide-range training bodies")
    sets.append(wide_bodies(source, template, 2 * n_wide, seed + 2))
    return _concat(sets)


def train_for_template(source, template: Template, n_support: int = DEFAULT_SUPPORT,
                       ridge: float = DEFAULT_RIDGE, seed: int = TRAIN_SEED,
                       progress=None) -> tuple[JointRegressor | None, str]:
    """Learn the template's joint regressor from generated MakeHuman bodies.

    source : usdbody.makehuman.source.MakeHumanSource (needs the full targets folder)
    template : the MakeHuman template (from build_template)

    Returns (regressor, note): the note gives the training size, the accuracy on
    held-out population bodies (seeds ``seed + 100``, ``seed + 101``) and the time.
    Returns (None, reason) when the source lacks the targets to generate bodies.
    Deterministic. About 6 s on an idle 2-core machine (generating 190 bodies ~4 s, the
    fit ~1 s); when other processes compete for the cores, OpenBLAS's threaded Cholesky
    slows down a hundredfold and the whole can take 15-30 s (OPENBLAS_NUM_THREADS=1 helps).
    """
    from ..makehuman.population import sample_population

    say = progress or (lambda step: None)
    t0 = time.perf_counter()
    try:
        train = training_bodies(source, template, seed, progress=progress)
        say(f"generating {2 * N_HELDOUT_PER_SEX} held-out bodies")
        held = _concat([sample_population(source, N_HELDOUT_PER_SEX, sex, seed + 100 + i, template=template)
                        for i, sex in enumerate(("female", "male"))])
    except SourceError as e:
        return None, f"cannot generate training bodies: {e}"
    say("fitting the joint regressor")
    reg = fit_joint_regressor(template, train, n_support=n_support, ridge=ridge)
    say("checking it on the held-out bodies")
    acc = accuracy(template, joint_errors(reg, held))
    note = (f"joint regressor: {reg.indices.shape[1]} vertices per joint, learned from {len(train)} MakeHuman "
            f"bodies (seed {seed}); held-out {len(held)} bodies: {format_accuracy(acc)}; "
            f"{time.perf_counter() - t0:.1f} s")
    return reg, note
