"""Tests of usdbody.method.bodyvector: decomposition, reconstruction, joint placement, rebinding."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usdbody.method import bodyvector as bvm
from usdbody.errors import InputError, TopologyError, UsdFormatError
from usdbody.method.skinning import forward_kinematics, skin_pose
from usdbody.types import JointRegressor, Rig, Template

REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- synthetic rig


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def synthetic_template(seed: int = 0, n: int = 1500, regressor: bool = False) -> Template:
    """A small skinned 'body': bone-shaped clouds of vertices around a 7-joint tree.

    Joint 0 (root) and joint 6 (an end joint) carry no skin weight, to exercise the
    donor rule. Bind orientations are random rotations.
    """
    rng = np.random.default_rng(seed)
    names = ["Root", "Root/hip", "Root/hip/spine", "Root/hip/spine/head", "Root/hip/spine/arm",
             "Root/hip/thigh", "Root/hip/spine/arm/arm_end"]
    parents = np.array([-1, 0, 1, 2, 2, 1, 4])
    centres = np.array([[0, 0, 0], [0, 1.0, 0], [0, 1.3, 0], [0, 1.6, 0], [0.2, 1.5, 0], [0.1, 0.9, 0],
                        [0.6, 1.5, 0]], float)
    m = len(names)
    bind = np.tile(np.eye(4), (m, 1, 1))
    for j in range(m):
        bind[j, :3, :3] = _rotation(rng)
        bind[j, 3, :3] = centres[j]
    # Each weighted joint owns a "bone" segment toward its child (or a stub).
    tips = {1: centres[2], 2: centres[3], 3: centres[3] + [0, 0.25, 0], 4: centres[6], 5: [0.1, 0.1, 0]}
    weighted = sorted(tips)
    pts = []
    for j in weighted:
        a, b = centres[j], np.asarray(tips[j], float)
        t = rng.uniform(0, 1, size=n // len(weighted))
        radial = rng.normal(size=(t.size, 3)) * 0.06
        pts.append(a + t[:, None] * (b - a) + radial)
    points = np.concatenate(pts)
    # Weights: softmax of negative distance to each weighted bone segment, top 4 kept.
    dist = []
    for j in weighted:
        a, b = centres[j], np.asarray(tips[j], float)
        t = np.clip(((points - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
        dist.append(np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1))
    dist = np.stack(dist, 1)
    logits = np.exp(-dist / 0.05)
    order = np.argsort(-logits, axis=1)[:, :4]
    w = np.take_along_axis(logits, order, 1)
    w /= w.sum(1, keepdims=True)
    idx = np.asarray(weighted)[order]
    from usdbody.method.skinning import local_from_world

    rig = Rig(names, parents, bind, local_from_world(bind, parents))
    nv = points.shape[0]
    faces = np.arange(nv - nv % 3).reshape(-1, 3)
    tpl = Template(points=points, face_vertex_counts=np.full(len(faces), 3), face_vertex_indices=faces.ravel(),
                   uvs=None, rig=rig, joint_indices=idx, joint_weights=w, name="Synthetic")
    if regressor:
        # Each joint: weights over its 20 nearest vertices, closest to uniform such that they
        # sum to 1 and reproduce the bind centre on the template (least-norm correction).
        # Not a learned map, but affine, which is all decompose relies on.
        d = np.linalg.norm(points[None] - centres[:, None], axis=2)
        sup = np.argsort(d, axis=1)[:, :20]
        wts = np.empty(sup.shape)
        for j in range(m):
            c = np.vstack([points[sup[j]].T, np.ones(20)])  # (4, 20)
            w0 = np.full(20, 1 / 20)
            wts[j] = w0 + np.linalg.lstsq(c, np.append(centres[j], 1.0) - c @ w0, rcond=None)[0]
        reg = JointRegressor(sup, wts)
        tpl = tpl.replace(joint_regressor=reg)
    return tpl


def random_j(template, rng, spread=0.05):
    m = template.n_joints
    t = rng.normal(scale=spread, size=(m, 3))
    s = rng.uniform(0.8, 1.25, size=(m, 3))
    return t, s


# --------------------------------------------------------------------------- synthetic tests


def test_reconstruct_is_exact_on_synthetic():
    rng = np.random.default_rng(1)
    for reg in (False, True):
        tpl = synthetic_template(regressor=reg)
        q = tpl.points[None] + rng.normal(scale=0.02, size=(5, tpl.n_vertices, 3))
        bv = bvm.decompose(tpl, q)
        assert bv.translations.shape == (5, tpl.n_joints, 3)
        assert bv.displacements.shape == q.shape
        assert np.abs(bvm.reconstruct(tpl, bv) - q).max() < 1e-9
        one = bvm.decompose(tpl, q[2])
        assert np.allclose(one.scales, bv.scales[2]) and np.allclose(one.displacements, bv.displacements[2])


def test_template_decomposes_to_identity():
    for reg in (False, True):
        tpl = synthetic_template(regressor=reg)
        bv = bvm.decompose(tpl, tpl.points)
        assert np.abs(bv.scales - 1).max() < 1e-9
        assert np.abs(bv.displacements).max() < 1e-9
        assert np.abs(bv.translations).max() < 1e-9


def test_full_fit_recovers_known_skeleton_component():
    """Without a regressor, a body that IS the template skinned with J gives J back, D = 0."""
    tpl = synthetic_template()
    rng = np.random.default_rng(2)
    t, s = random_j(tpl, rng)
    q = bvm.skeleton_points(tpl, t, s)
    bv = bvm.decompose(tpl, q, ridge=1e-12)
    sup = bvm.weighted_joints(tpl)
    assert np.abs(bv.displacements).max() < 1e-6
    assert np.abs(bv.translations[sup] - t[sup]).max() < 1e-6
    assert np.abs(bv.scales[sup] - s[sup]).max() < 1e-5
    # Default ridge: still close (bias of order ridge / sum(w^2 u^2)).
    bv = bvm.decompose(tpl, q)
    assert np.abs(bv.scales[sup] - s[sup]).max() < 1e-2
    assert np.abs(bv.displacements).max() < 1e-3


def test_scale_fit_recovers_known_scales_given_translations():
    tpl = synthetic_template(regressor=True)
    rng = np.random.default_rng(3)
    t, s = random_j(tpl, rng)
    q = bvm.skeleton_points(tpl, t, s)
    got = bvm.fit_scales(tpl, q, t, ridge=1e-12)
    sup = bvm.weighted_joints(tpl)
    assert np.abs(got[sup] - s[sup]).max() < 1e-5
    assert np.allclose(got[~sup], 1.0)


def test_regressor_places_the_joints():
    tpl = synthetic_template(regressor=True)
    rng = np.random.default_rng(4)
    t, s = random_j(tpl, rng)
    q = bvm.skeleton_points(tpl, t, s) + rng.normal(scale=0.003, size=tpl.points.shape)
    bv = bvm.decompose(tpl, q)
    assert np.allclose(bvm.joint_positions(tpl, bv), tpl.joint_regressor(q), atol=1e-12)


def test_donor_rule_for_unweighted_joints():
    tpl = synthetic_template()
    sup = bvm.weighted_joints(tpl)
    assert list(np.flatnonzero(~sup)) == [0, 6]
    rng = np.random.default_rng(5)
    q = tpl.points + rng.normal(scale=0.01, size=tpl.points.shape)
    bv = bvm.decompose(tpl, q)
    # Root (no weighted ancestor) -> first weighted joint of its subtree (hip, 1);
    # arm_end -> its weighted parent (arm, 4).
    assert np.array_equal(bv.scales[0], bv.scales[1]) and np.array_equal(bv.translations[0], bv.translations[1])
    assert np.array_equal(bv.scales[6], bv.scales[4]) and np.array_equal(bv.translations[6], bv.translations[4])
    # With a regressor, T of unweighted joints comes from the regressor, s from the donor.
    tpl_r = synthetic_template(regressor=True)
    bv = bvm.decompose(tpl_r, q)
    assert np.array_equal(bv.scales[6], bv.scales[4])
    assert np.allclose(bvm.joint_positions(tpl_r, bv)[6], tpl_r.joint_regressor(q)[6])


@pytest.mark.parametrize("reg", [False, True])
def test_translation_equivariance(reg):
    tpl = synthetic_template(regressor=reg)
    rng = np.random.default_rng(6)
    q = tpl.points + rng.normal(scale=0.01, size=tpl.points.shape)
    shift = np.array([0.7, -0.3, 1.9])
    a, b = bvm.decompose(tpl, q), bvm.decompose(tpl, q + shift)
    assert np.abs(b.translations - a.translations - shift).max() < 1e-9
    assert np.abs(b.scales - a.scales).max() < 1e-9
    assert np.abs(b.displacements - a.displacements).max() < 1e-9


def test_geom_bind_transform_round_trip():
    tpl = synthetic_template(regressor=True)
    g = np.eye(4)
    g[:3, :3] = _rotation(np.random.default_rng(7)) * 1.5
    g[3, :3] = [0.1, 0.2, -0.3]
    tpl = tpl.replace(geom_bind_transform=g)
    rng = np.random.default_rng(8)
    q = tpl.points + rng.normal(scale=0.01, size=tpl.points.shape)
    bv = bvm.decompose(tpl, q)
    assert np.abs(bvm.reconstruct(tpl, bv) - q).max() < 1e-9


@pytest.mark.parametrize("reg", [False, True])
def test_rig_body_skins_to_its_own_points(reg):
    tpl = synthetic_template(regressor=reg)
    rng = np.random.default_rng(9)
    t, s = random_j(tpl, rng)
    q = bvm.skeleton_points(tpl, t, s) + rng.normal(scale=0.005, size=tpl.points.shape)
    rigged = bvm.rig_body(tpl, q, name="Body")
    assert rigged.name == "Body"
    assert np.abs(skin_pose(rigged, rigged.rig.rest_transforms) - q).max() < 1e-9
    fitted = bvm.joint_positions(tpl, bvm.decompose(tpl, q))
    bind = rigged.rig.bind_transforms
    assert np.allclose(bind[:, 3, :3], fitted)
    assert np.allclose(bind[:, :3, :3], bvm.bind_axes(tpl.rig))  # template orientations
    assert np.allclose(np.linalg.svd(bind[:, :3, :3])[1], 1.0)  # no scale
    assert np.allclose(forward_kinematics(rigged.rig.rest_transforms, rigged.rig.parents), bind)
    assert np.array_equal(rigged.joint_weights, tpl.joint_weights)
    # Animate: rotate one joint in the rigged body; vertices it does not move stay put.
    pose = rigged.rig.rest_transforms.copy()
    pose[4, :3, :3] = _rotation(rng) @ pose[4, :3, :3]
    moved = skin_pose(rigged, pose)
    untouched = ~np.isin(tpl.joint_indices, [4, 6]).any(1) | (
        np.where(np.isin(tpl.joint_indices, [4, 6]), tpl.joint_weights, 0).sum(1) == 0)
    assert np.abs(moved[untouched] - q[untouched]).max() < 1e-9
    assert np.abs(moved[~untouched] - q[~untouched]).max() > 1e-3


def test_errors_name_the_problem():
    tpl = synthetic_template()
    with pytest.raises(TopologyError, match="1499 vertices but template 'Synthetic' has 1500"):
        bvm.decompose(tpl, tpl.points[:-1])
    with pytest.raises(TopologyError, match="shape"):
        bvm.decompose(tpl, tpl.points[:, :2])
    q = tpl.points.copy()
    q[17, 1] = np.nan
    with pytest.raises(InputError, match="NaN.*vertex 17"):
        bvm.decompose(tpl, q)
    qb = np.stack([tpl.points, q])
    with pytest.raises(InputError, match="vertex 17 of body 1"):
        bvm.decompose(tpl, qb)
    bare = tpl.replace(joint_indices=np.zeros((tpl.n_vertices, 0)), joint_weights=np.zeros((tpl.n_vertices, 0)))
    with pytest.raises(UsdFormatError, match="no skin weights"):
        bvm.decompose(bare, tpl.points)
    zero = tpl.replace(joint_weights=np.zeros_like(tpl.joint_weights))
    with pytest.raises(UsdFormatError, match="no skin weights"):
        bvm.decompose(zero, tpl.points)
    with pytest.raises(InputError, match="joints must have shape"):
        bvm.rebind(tpl, tpl.points, np.zeros((3, 3)))


# --------------------------------------------------------------------------- MakeHuman bodies

SAMPLE = REPO / "sample_assets"
# The sample sets (sample_assets/README.md): population generator, female seed 1, male seed 2.
SAMPLE_SETS = {"female": ("examples_female.usdc", 1), "male": ("examples_male.usdc", 2)}


def _makehuman_root():
    for root in (SAMPLE / "makehuman", REPO.parent / "shared" / "makehuman"):
        if (root / "targets" / "target.json").is_file() and (root / "targets" / "macrodetails").is_dir():
            return root
    return None


@pytest.fixture(scope="module")
def mh():
    """(template without regressor, template with regressor, (120, n, 3) sample-set points).

    Prefers the shipped files (sample_assets/template.usda and the two example sets);
    otherwise builds the template, fits a regressor on 40 wide-range bodies (seed 9500)
    and regenerates the sample sets from their seeds.
    """
    files = [SAMPLE / "template.usda"] + [SAMPLE / f for f, _ in SAMPLE_SETS.values()]
    if all(f.is_file() for f in files):
        from usdbody.usdio.examples import read_examples
        from usdbody.usdio.skel import read_template

        rigged = read_template(files[0])
        if rigged.joint_regressor is not None:
            points = np.concatenate([read_examples(f, rigged).points for f in files[1:]])
            return rigged.replace(joint_regressor=None), rigged, points
    root = _makehuman_root()
    if root is None:
        pytest.skip("no sample assets and no MakeHuman folder with full targets")
    from usdbody.method import jointregressor as jr
    from usdbody.makehuman.source import MakeHumanSource, build_template
    from usdbody.makehuman.population import sample_population

    source = MakeHumanSource(root)
    template, _ = build_template(source)
    train = jr.wide_bodies(source, template, 40, seed=9500)
    rigged = jr.attach_regressor(template, jr.fit_joint_regressor(template, train))
    points = np.concatenate([sample_population(source, 60, sex, seed, template=template).points
                             for sex, (_, seed) in SAMPLE_SETS.items()])
    return template, rigged, points


@pytest.mark.parametrize("with_regressor", [True, False])
def test_reconstruction_exact_on_sample_sets(mh, with_regressor):
    template, rigged, points = mh
    tpl = rigged if with_regressor else template
    bv = bvm.decompose(tpl, points)
    assert bv.translations.shape == (120, 53, 3) and bv.displacements.shape == (120, 13380, 3)
    err = np.abs(bvm.reconstruct(tpl, bv) - points).max()
    print(f"\nreconstruction, 120 bodies, regressor={with_regressor}: max |error| {err:.2e} m")
    assert err < 1e-6
    # J is a real approximation, not everything pushed into D: the skeleton component
    # explains most of the bodies' deviation from the template.
    dev = np.linalg.norm(points - template.points, axis=-1).mean()
    rest = np.linalg.norm(bv.displacements, axis=-1).mean()
    print(f"  mean |q - template| {1e3 * dev:.1f} mm, mean |D| {1e3 * rest:.1f} mm")
    assert rest < 0.5 * dev


def test_rig_body_on_a_makehuman_body(mh):
    _, rigged, points = mh
    q = points[7]
    body = bvm.rig_body(rigged, q, name="Body07")
    # 1e-6, not 1e-9: weights read from USD are float32, so rows sum to 1 only within ~1e-7.
    assert np.abs(skin_pose(body, body.rig.rest_transforms) - q).max() < 1e-6
    assert np.allclose(body.rig.bind_positions, rigged.joint_regressor(q))
    assert body.joint_regressor is rigged.joint_regressor
    # Bending the left elbow moves the left hand and leaves the right foot alone.
    names = list(body.rig.joint_names)
    pose = body.rig.rest_transforms.copy()
    c, s = np.cos(0.8), np.sin(0.8)
    r = np.eye(4)
    r[:3, :3] = [[c, s, 0], [-s, c, 0], [0, 0, 1]]
    j = names.index("lowerarm_l")
    pose[j] = r @ pose[j]
    moved = np.linalg.norm(skin_pose(body, pose) - q, axis=1)
    hand = (body.joint_indices == names.index("hand_l")) & (body.joint_weights > 0.9)
    foot = (body.joint_indices == names.index("foot_r")) & (body.joint_weights > 0.9)
    assert moved[hand.any(1)].min() > 0.05 and moved[foot.any(1)].max() < 1e-6


def test_makehuman_errors(mh):
    template, rigged, points = mh
    with pytest.raises(TopologyError, match="13379 vertices but template 'Template' has 13380"):
        bvm.decompose(rigged, points[0, :-1])
    bad = points[:3].copy()
    bad[2, 100] = np.nan
    with pytest.raises(InputError, match="vertex 100 of body 2"):
        bvm.decompose(rigged, bad)

