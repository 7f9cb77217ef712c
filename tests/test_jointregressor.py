"""Tests of usdbody.method.jointregressor: fitting, affine invariance, errors, accuracy on MakeHuman bodies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usdbody.method import bodyvector as bvm
from usdbody.method import jointregressor as jr
from usdbody.errors import InputError, SkeletonMismatchError, TopologyError
from usdbody.types import BodySet, JointRegressor, Rig, Template

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_assets"
# The sample sets (sample_assets/README.md): population generator, female seed 1, male seed 2.
SAMPLE_SETS = {"female": ("examples_female.usdc", 1), "male": ("examples_male.usdc", 2)}
SAMPLE_COUNT = 60


def _makehuman_root() -> Path | None:
    """A MakeHuman folder with the full targets (the population generator needs them)."""
    for root in (REPO / "sample_assets" / "makehuman", REPO.parent / "shared" / "makehuman"):
        if (root / "targets" / "target.json").is_file() and (root / "targets" / "macrodetails").is_dir():
            return root
    return None


# --------------------------------------------------------------------------- synthetic


def _toy(seed=0, n=400, m=5, b=60):
    """A template-like object and bodies whose joints are a known affine map of the points."""
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(n, 3))
    centres = rng.normal(size=(m, 3))
    bind = np.tile(np.eye(4), (m, 1, 1))
    bind[:, 3, :3] = centres
    rig = Rig([f"j{i}" for i in range(m)], np.r_[-1, np.zeros(m - 1, int)], bind, bind)
    tpl = Template(points, np.zeros(0), np.zeros(0), None, rig, np.zeros((n, 1)), np.ones((n, 1)), name="Toy")
    # Bodies: template + a few random linear "targets" (as MakeHuman bodies are).
    basis = rng.normal(scale=0.1, size=(8, n, 3))
    coef = rng.normal(size=(b, 8))
    bodies_pts = points + np.einsum("bt,tnc->bnc", coef, basis)
    # True regressor: affine weights over each joint's 30 nearest template vertices.
    k = 30
    idx = np.argsort(np.linalg.norm(points[None] - centres[:, None], axis=2), axis=1)[:, :k]
    w = rng.uniform(size=(m, k))
    w /= w.sum(1, keepdims=True)
    true = JointRegressor(idx, w)
    bodies = BodySet([f"b{i}" for i in range(b)], ["female"] * b, bodies_pts, (), true(bodies_pts))
    return tpl, bodies, true


def test_fit_recovers_an_exact_affine_map():
    tpl, bodies, true = _toy()
    reg = jr.fit_joint_regressor(tpl, bodies, n_support=60, ridge=0.0, anchor=0.0)
    assert np.allclose(reg.weights.sum(1), 1.0, atol=1e-12)
    # Held-out bodies from the same linear family: predictions match the true map.
    _, test, _ = _toy(seed=0, b=80)
    fresh = test.points[60:]
    assert np.abs(reg(fresh) - true(fresh)).max() < 1e-8
    # Supports are the 60 nearest template vertices of each bind centre.
    d = np.linalg.norm(tpl.points[None] - tpl.rig.bind_positions[:, None], axis=2)
    assert np.array_equal(np.sort(reg.indices, 1), np.sort(np.argsort(d, 1)[:, :60], 1))


def test_dual_and_primal_forms_agree():
    tpl, bodies, _ = _toy(b=12)  # 3b = 36 rows: n_support 30 is primal, 50 is dual
    few = BodySet(bodies.names, bodies.sexes, bodies.points, (), bodies.reference_joints
                  + np.random.default_rng(1).normal(scale=1e-3, size=bodies.reference_joints.shape))
    for k in (30, 50):
        reg = jr.fit_joint_regressor(tpl, few, n_support=k, ridge=1e-4, anchor=0.0)
        # Check the optimality of the constrained ridge problem directly (KKT system).
        for j in range(tpl.n_joints):
            x = few.points[:, reg.indices[j], :].transpose(0, 2, 1).reshape(-1, k)
            y = few.reference_joints[:, j, :].reshape(-1)
            lam = 3 * len(few) * 1e-4
            kkt = np.block([[x.T @ x + lam * np.eye(k), np.ones((k, 1))], [np.ones((1, k)), np.zeros((1, 1))]])
            w = np.linalg.solve(kkt, np.append(x.T @ y, 1.0))[:k]
            assert np.allclose(reg.weights[j], w, atol=1e-9), (k, j)


def test_anchor_reproduces_the_template_centres():
    tpl, bodies, true = _toy()
    # Toy bind centres are arbitrary points, not true(template): the anchor pulls the
    # map through them while the bodies keep it close to the true map elsewhere.
    free = jr.fit_joint_regressor(tpl, bodies, n_support=60, ridge=1e-6, anchor=0.0)
    anchored = jr.fit_joint_regressor(tpl, bodies, n_support=60, ridge=1e-6)
    c = tpl.rig.bind_positions
    assert np.abs(free(tpl.points) - c).max() > 0.1
    assert np.abs(anchored(tpl.points) - c).max() < 5e-3  # 1e-3 of a 1 m conflict


def test_regressor_is_affine_invariant_and_deterministic():
    tpl, bodies, _ = _toy()
    reg = jr.fit_joint_regressor(tpl, bodies, n_support=40, ridge=1e-3)
    again = jr.fit_joint_regressor(tpl, bodies, n_support=40, ridge=1e-3)
    assert np.array_equal(reg.indices, again.indices) and np.array_equal(reg.weights, again.weights)
    rng = np.random.default_rng(3)
    q = bodies.points[5]
    a = rng.normal(size=(3, 3))
    t = rng.normal(size=3)
    assert np.allclose(reg(q @ a + t), reg(q) @ a + t, atol=1e-10)


def test_errors():
    tpl, bodies, true = _toy()
    no_ref = BodySet(bodies.names, bodies.sexes, bodies.points)
    with pytest.raises(InputError, match="no reference_joints"):
        jr.fit_joint_regressor(tpl, no_ref)
    wrong = BodySet(bodies.names, bodies.sexes, bodies.points[:, :-1], (), bodies.reference_joints)
    with pytest.raises(TopologyError, match="399"):
        jr.fit_joint_regressor(tpl, wrong)
    with pytest.raises(InputError, match="n_support"):
        jr.fit_joint_regressor(tpl, bodies, n_support=0)
    with pytest.raises(SkeletonMismatchError, match="4 joints"):
        jr.attach_regressor(tpl, JointRegressor(true.indices[:4], true.weights[:4]))
    with pytest.raises(InputError, match="sum to 1"):
        jr.attach_regressor(tpl, JointRegressor(true.indices, true.weights * 2))
    assert jr.attach_regressor(tpl, true).joint_regressor is true


# --------------------------------------------------------------------------- MakeHuman


@pytest.fixture(scope="module")
def makehuman():
    """(source, template, regressor trained as the importer does, sample sets by sex)."""
    root = _makehuman_root()
    if root is None:
        pytest.skip("no MakeHuman folder with full targets (sample_assets/makehuman or ../shared/makehuman)")
    from usdbody.makehuman.source import MakeHumanSource, build_template
    from usdbody.makehuman.population import sample_population

    source = MakeHumanSource(root)
    template, _ = build_template(source)
    reg, note = jr.train_for_template(source, template)
    print(f"\n{root}: {note}")
    if all((SAMPLE / f).is_file() for f, _ in SAMPLE_SETS.values()):
        from usdbody.usdio.examples import read_examples

        samples = {sex: read_examples(SAMPLE / f, template) for sex, (f, _) in SAMPLE_SETS.items()}
    else:
        samples = {sex: sample_population(source, SAMPLE_COUNT, sex, seed, template=template)
                   for sex, (_, seed) in SAMPLE_SETS.items()}
    assert all(len(b) == SAMPLE_COUNT and b.reference_joints is not None for b in samples.values())
    return source, template, reg, samples


def _report_joint_accuracy(template, rigged, samples, label):
    """Decompose the sample sets; print and return the accuracy summary of their joints."""
    errors = []
    for sex, bodies in samples.items():
        joints = bvm.joint_positions(rigged, bvm.decompose(rigged, bodies.points))
        errors.append(np.linalg.norm(joints - bodies.reference_joints, axis=-1))
    errors = np.concatenate(errors)  # (120, m)
    acc = jr.accuracy(template, errors)
    print(f"\njoint accuracy ({label}), {len(errors)} sample bodies x {int(bvm.weighted_joints(template).sum())}"
          f" weighted joints: {jr.format_accuracy(acc)}")
    worst = sorted(acc["per_joint"].items(), key=lambda kv: -kv[1][2])[:5]
    print("  worst joints (mean / p95 / worst mm): "
          + "; ".join(f"{n} {1e3 * a:.2f}/{1e3 * b:.2f}/{1e3 * c:.2f}" for n, (a, b, c) in worst))
    assert errors.shape[1] == template.n_joints
    return acc


def test_joints_follow_the_body_on_the_sample_sets(makehuman):
    """Item 2: decomposed joints vs MakeHuman's rig rules over every weighted joint."""
    _, template, reg, samples = makehuman
    assert reg is not None
    acc = _report_joint_accuracy(template, bvm.attach_regressor(template, reg), samples, "trained now")
    assert acc["mean"] <= 2e-3
    assert acc["p95"] <= 6e-3
    assert acc["worst"] <= 15e-3, f"worst joint {acc['worst_joint']}"


def test_shipped_template_places_the_joints(makehuman):
    """Item 2 for the regressor users actually get: the one stored in sample_assets/template.usda."""
    path = SAMPLE / "template.usda"
    if not path.is_file():
        pytest.skip(f"{path} not built")
    from usdbody.usdio.skel import read_template

    _, template, _, samples = makehuman
    shipped = read_template(path)
    if shipped.joint_regressor is None:
        pytest.skip(f"{path} has no joint regressor")
    acc = _report_joint_accuracy(template, shipped, samples, "sample_assets/template.usda")
    assert acc["mean"] <= 2e-3
    assert acc["p95"] <= 6e-3
    assert acc["worst"] <= 15e-3, f"worst joint {acc['worst_joint']}"


def test_plain_least_squares_does_not_place_joints(makehuman):
    """Why the regressor exists: the skinning fit alone leaves joints far from the rig rules."""
    _, template, _, samples = makehuman
    bodies = samples["female"]
    joints = bvm.joint_positions(template, bvm.decompose(template, bodies.points))
    acc = jr.accuracy(template, np.linalg.norm(joints - bodies.reference_joints, axis=-1))
    print(f"\nwithout regressor (women): {jr.format_accuracy(acc)}")
    assert acc["worst"] > 15e-3


def test_regressor_reproduces_the_template_joints(makehuman):
    """On the template itself (the default human) the regressor gives the bind centres."""
    _, template, reg, _ = makehuman
    err = np.linalg.norm(reg(template.points) - template.rig.bind_positions, axis=1)
    assert err.max() < 0.1e-3
    # ... so the template decomposes to (nearly) the identity body vector.
    bv = bvm.decompose(bvm.attach_regressor(template, reg), template.points)
    assert np.abs(bv.translations).max() < 1e-4
    assert np.abs(bv.scales - 1).max() < 1e-3
    assert np.abs(bv.displacements).max() < 1e-4
