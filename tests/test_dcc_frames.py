"""Stages authored with pxr the way DCCs lay bodies out: transforms on the SkelRoot, its parents, the
Skeleton and the Mesh, geomBindTransform, units and up axis, a rest pose apart from the bind pose.
Each reads as UsdSkel shows it at rest (UsdSkel.Cache skinning + UsdGeom.XformCache as reference);
a transform that cannot be honoured is a one-line exit-2 refusal."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt
from scipy.spatial.transform import Rotation

from conftest import SAMPLE, assert_cli_fails
from usdbody.cli import main
from usdbody.meshfiles import write_obj
from usdbody.method.modifier import TOLERANCES
from usdbody.method.skinning import local_from_world
from usdbody.usdio import skel as skel_io
from usdbody.usdio.animation import usd_skinned_points

TEMPLATE = SAMPLE / "template.usda"
EXAMPLES = SAMPLE / "examples_female.usdc"


def _gf(m) -> Gf.Matrix4d:
    return Gf.Matrix4d(*np.asarray(m, dtype=np.float64).ravel().tolist())


def _similarity(euler_deg, scale, translation) -> np.ndarray:
    """4x4 row-vector matrix: rotate (intrinsic xyz Euler), scale uniformly, then translate."""
    m = np.eye(4)
    m[:3, :3] = scale * Rotation.from_euler("xyz", euler_deg, degrees=True).as_matrix().T
    m[3, :3] = translation
    return m


def _to_yup_m(mpu, up) -> np.ndarray:
    """Stage units and axis -> metres Y-up, written out by hand (not usdbody's helper)."""
    k = np.eye(4) * mpu
    k[3, 3] = 1.0
    if up == "z":
        k = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]]) @ k
    return k


def _reference(path) -> np.ndarray:
    """UsdSkel's skinned points at rest, through the Skeleton's world transform, in metres Y-up."""
    stage = Usd.Stage.Open(str(path))
    mesh = next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh) and p.HasAPI(UsdSkel.BindingAPI))
    skel = stage.GetPrimAtPath(UsdSkel.BindingAPI(mesh).GetSkeletonRel().GetTargets()[0])
    p = usd_skinned_points(stage, mesh.GetPath(), Usd.TimeCode.Default())
    w = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(skel)) @ _to_yup_m(
        UsdGeom.GetStageMetersPerUnit(stage), UsdGeom.GetStageUpAxis(stage).lower())
    return p @ w[:3, :3] + w[3, :3]


def _write_laid_out(template, path, *, root=np.eye(4), parent=np.eye(4), skel=np.eye(4), mesh=np.eye(4),
                    geom_bind=np.eye(4), mpu=1.0, up="y", file_frame=np.eye(4)):
    """The template written with its points and skeleton mapped by ``file_frame`` (an affine the
    transforms above are meant to undo), then the given matrices authored as xformOps."""
    from usdbody.usdio.stage import joint_matrices_to_frame, local_matrices_to_frame

    t = template
    if not np.array_equal(file_frame, np.eye(4)):
        from usdbody.types import Rig

        rig = Rig(t.rig.joint_paths, t.rig.parents, joint_matrices_to_frame(t.rig.bind_transforms, file_frame),
                  local_matrices_to_frame(t.rig.rest_transforms, t.rig.parents, file_frame))
        t = t.replace(points=t.points @ file_frame[:3, :3] + file_frame[3, :3], rig=rig)
    tmp = path.with_name("_plain_" + path.name)
    skel_io.write_template(t, tmp)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up == "z" else UsdGeom.Tokens.y)
    layout = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(layout.GetPrim())
    body = stage.DefinePrim("/World/Anna")
    body.GetReferences().AddReference(str(tmp))
    for prim_path, m in (("/World", parent), ("/World/Anna", root), ("/World/Anna/Skeleton", skel),
                         ("/World/Anna/Body", mesh)):
        if not np.array_equal(m, np.eye(4)):
            UsdGeom.Xformable(stage.GetPrimAtPath(prim_path)).AddTransformOp().Set(_gf(m))
    if not np.array_equal(geom_bind, np.eye(4)):
        UsdSkel.BindingAPI(stage.GetPrimAtPath("/World/Anna/Body")).GetGeomBindTransformAttr().Set(_gf(geom_bind))
    stage.GetRootLayer().Save()
    return path


# The arbitrary layout of the acceptance test: the SkelRoot rotated, scaled and moved in a
# centimetre Z-up stage, the file's points authored so that the body stands upright, 3 m aside.
ROOT = _similarity([37.0, -115.0, 62.0], 2.5, [120.0, -340.0, 70.0])
OFFSET = np.array([3.0, 0.0, -1.5])


@pytest.fixture(scope="module")
def laid_out(tmp_path_factory, sample_template):
    k = _to_yup_m(0.01, "z")
    shift = np.eye(4)
    shift[3, :3] = OFFSET
    file_frame = shift @ np.linalg.inv(ROOT @ k)  # undone by ROOT, then the stage's units and axis
    t = sample_template.replace(info={**dict(sample_template.info), "sex": "female"})
    return _write_laid_out(t, tmp_path_factory.mktemp("dcc") / "anna.usda", root=ROOT, mpu=0.01, up="z",
                           file_frame=file_frame)


def test_laid_out_stage_reads_as_usdskel_shows_it(laid_out, sample_template):
    back = skel_io.read_template(laid_out)
    np.testing.assert_allclose(back.points, _reference(laid_out), rtol=0, atol=1e-5)
    np.testing.assert_allclose(back.points, sample_template.points + OFFSET, rtol=0, atol=1e-5)
    np.testing.assert_allclose(back.rig.bind_positions, sample_template.rig.bind_positions + OFFSET, atol=1e-5)
    # Joint axes come back as the template's: the frames cancel, rigidly.
    np.testing.assert_allclose(back.rig.bind_transforms[:, :3, :3], sample_template.rig.bind_transforms[:, :3, :3],
                               atol=1e-6)
    np.testing.assert_allclose(back.rig.rest_transforms[1:], sample_template.rig.rest_transforms[1:], atol=1e-5)


def _measure(capsys, path, *extra):
    assert main(["measure", str(path), "--json", *map(str, extra)]) == 0
    return json.loads(capsys.readouterr().out)["bodies"][0]


def test_laid_out_stage_measures_rigs_and_modifies_as_the_original(laid_out, female_model_path, tmp_path, capsys):
    got, ref = _measure(capsys, laid_out), _measure(capsys, TEMPLATE, "--sex", "female")
    assert got["stature_cm"] == pytest.approx(ref["stature_cm"], rel=0.005)
    for f in ("waist_cm", "hip_cm"):
        assert got[f] == pytest.approx(ref[f], rel=0.01)
    assert got["fat_percent"] == pytest.approx(ref["fat_percent"], rel=0.02)

    a, b = tmp_path / "a.usda", tmp_path / "b.usda"
    assert main(["rig", str(TEMPLATE), "--template", str(TEMPLATE), "--sex", "female", "--out", str(a)]) == 0
    assert main(["rig", str(laid_out), "--template", str(TEMPLATE), "--out", str(b)]) == 0
    ja, jb = skel_io.read_template(a).rig.bind_positions, skel_io.read_template(b).rig.bind_positions
    assert np.linalg.norm(ja + OFFSET - jb, axis=1).max() < 1e-3

    out = tmp_path / "shapes.usdc"
    assert main(["modify", str(female_model_path), str(laid_out), "--exact", "--variant",
                 "t:fat_percent=30,hip_waist_ratio=1.47,stature_cm=160", "--template", str(TEMPLATE),
                 "--out", str(out)]) == 0
    capsys.readouterr()
    m = _measure(capsys, out, "--variant", "t")
    for p, target in (("fat_percent", 30), ("hip_waist_ratio", 1.47), ("stature_cm", 160)):
        assert abs(m[p] - target) <= TOLERANCES[p], (p, m[p])


def test_every_transform_usdskel_composes_and_the_mesh_transform_it_ignores(tmp_path, sample_template):
    # A skinned mesh's own transform does not move it (UsdSkel skins in skeleton space); the
    # parents', the SkelRoot's, the Skeleton's and geomBindTransform do.
    path = _write_laid_out(sample_template, tmp_path / "all.usda",
                           parent=_similarity([0, 30, 0], 1.0, [0.2, 0, 0]),
                           root=_similarity([0, -25, 0], 1.1, [0, 0.1, 0]),
                           skel=_similarity([0, 0, 0], 0.9, [0, 0.05, 0.3]),
                           mesh=_similarity([40, 10, 5], 3.0, [9, 9, 9]),
                           geom_bind=np.diag([1.0, 1.2, 0.8, 1.0]))
    back = skel_io.read_template(path)
    np.testing.assert_allclose(back.points, _reference(path), rtol=0, atol=1e-6)
    w = (np.diag([1.0, 1.2, 0.8, 1.0]) @ _similarity([0, 0, 0], 0.9, [0, 0.05, 0.3])
         @ _similarity([0, -25, 0], 1.1, [0, 0.1, 0]) @ _similarity([0, 30, 0], 1.0, [0.2, 0, 0]))
    np.testing.assert_allclose(back.points, sample_template.points @ w[:3, :3] + w[3, :3], atol=1e-6)
    # UsdSkel.BakeSkinning writes the skinned points into the Mesh's own space (undoing its transform):
    # through the Mesh's world transform they land where usdbody reads them.
    stage = Usd.Stage.Open(str(path))
    stage.SetEditTarget(stage.GetSessionLayer())
    assert UsdSkel.BakeSkinning(UsdSkel.Root(stage.GetPrimAtPath("/World/Anna")), Gf.Interval(0, 0))
    mesh = stage.GetPrimAtPath("/World/Anna/Body")
    baked = np.array(UsdGeom.Mesh(mesh).GetPointsAttr().Get(0))
    mw = np.array(UsdGeom.XformCache(0).GetLocalToWorldTransform(mesh))
    np.testing.assert_allclose(back.points, baked @ mw[:3, :3] + mw[3, :3], rtol=0, atol=2e-6)


def test_a_rest_pose_apart_from_the_bind_pose_reads_as_posed(tmp_path, sample_template):
    t = sample_template
    j = t.rig.joint_paths.index(next(p for p in t.rig.joint_paths if p.endswith("lowerarm_l")))
    rest = t.rig.rest_transforms.copy()
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("z", 40, degrees=True).as_matrix().T
    rest[j] = turn @ rest[j]
    posed = t.replace(rig=type(t.rig)(t.rig.joint_paths, t.rig.parents, t.rig.bind_transforms, rest))
    path = _write_laid_out(posed, tmp_path / "posed.usda", root=_similarity([0, 15, 0], 1.0, [0, 0, 0]))
    back = skel_io.read_template(path)
    ref = _reference(path)
    assert np.abs(ref - skel_io.read_template(TEMPLATE).points).max() > 0.05  # the arm did move
    np.testing.assert_allclose(back.points, ref, rtol=0, atol=1e-6)
    # The rest pose is now the bind pose: reading it again poses nothing more.
    np.testing.assert_allclose(local_from_world(back.rig.bind_transforms, back.rig.parents), back.rig.rest_transforms,
                               atol=1e-9)


@pytest.mark.parametrize("where, matrix, needle", [
    ("root", np.array([[1.0, 0.4, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), "shear or non-uniform scale"),
    ("skel", np.diag([1.0, 1.0, 2.0, 1.0]), "shear or non-uniform scale"),
    ("parent", np.diag([-1.0, 1.0, 1.0, 1.0]), "mirrors the body"),
    ("geom_bind", np.diag([1.0, 0.0, 1.0, 1.0]), "geomBindTransform is singular"),
])
def test_transforms_that_cannot_be_honoured_are_refused(where, matrix, needle, tmp_path, sample_template, capsys):
    path = _write_laid_out(sample_template, tmp_path / "bad.usda", **{where: matrix})
    for argv in (["measure", path, "--sex", "female"],
                 ["rig", path, "--template", TEMPLATE, "--sex", "female", "--out", tmp_path / "o.usda"]):
        assert_cli_fails(argv, tmp_path / "o.usda", capsys, "bad.usda", needle)


def test_an_animated_skelroot_is_refused(tmp_path, sample_template, capsys):
    path = _write_laid_out(sample_template, tmp_path / "anim.usda")
    stage = Usd.Stage.Open(str(path))
    op = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Anna")).AddTranslateOp()
    op.Set(Gf.Vec3d(0, 0, 0), 0.0)
    op.Set(Gf.Vec3d(0, 0, 1), 24.0)
    stage.GetRootLayer().Save()
    assert_cli_fails(["measure", path, "--sex", "female"], None, capsys,
                     "/World/Anna.xformOp:translate is animated (2 time samples", "default value")
    # One sample, or samples that agree, is a transform at rest.
    op.GetAttr().Set(Gf.Vec3d(0, 0, 0), 24.0)
    stage.GetRootLayer().Save()
    assert main(["measure", str(path), "--sex", "female"]) == 0


def test_turned_upside_down_and_tilted_bodies_are_refused(tmp_path, sample_template, capsys):
    out = tmp_path / "o.usda"
    for name, m, needle in (("turned", _similarity([0, 60, 0], 1, [0, 0, 0]), "turned 60 degrees (mostly about Y)"),
                            ("flipped", _similarity([180, 0, 0], 1, [0, 0, 0]), "upside down"),
                            ("lying", _similarity([90, 0, 0], 1, [0, 0, 0]), "lies along Z")):
        path = _write_laid_out(sample_template, tmp_path / f"{name}.usda", root=m)
        assert_cli_fails(["rig", path, "--template", TEMPLATE, "--sex", "female", "--out", out], out, capsys,
                         f"{name}.usda:/World/Anna", needle)


def test_what_happened_before_now_ends_in_a_refusal(tmp_path, sample_template, capsys):
    """The issue's list: a centimetre OBJ measured, imported and rigged; a Z-up one; a USD body in cm
    read as metres (no metersPerUnit)."""
    p = sample_template.points
    cm = write_obj(tmp_path / "anna.obj", p * 100, sample_template.face_vertex_counts,
                   sample_template.face_vertex_indices)
    z_up = write_obj(tmp_path / "bob.obj", np.stack([p[:, 0], -p[:, 2], p[:, 1]], 1),
                     sample_template.face_vertex_counts, sample_template.face_vertex_indices)
    out = tmp_path / "o.usdc"
    assert_cli_fails(["measure", cm, "--template", TEMPLATE, "--sex", "female"], None, capsys,
                     "anna.obj: is 165.9 m tall", "looks like centimetres: pass --mesh-scale 0.01")
    assert_cli_fails(["import-meshes", "--template", TEMPLATE, cm, "--sex", "female", "--out", out], out, capsys,
                     "looks like centimetres: pass --scale 0.01")
    assert_cli_fails(["rig", cm, "--template", TEMPLATE, "--sex", "female", "--out", tmp_path / "r.usda"],
                     tmp_path / "r.usda", capsys, "looks like centimetres: pass --mesh-scale 0.01")
    assert_cli_fails(["measure", z_up, "--template", TEMPLATE, "--sex", "female"], None, capsys,
                     "the body lies along Z: pass --mesh-up z")
    assert_cli_fails(["import-meshes", "--template", TEMPLATE, z_up, "--sex", "female", "--out", out], out, capsys,
                     "the body lies along Z: pass --up z")
    assert main(["import-meshes", "--template", str(TEMPLATE), str(cm), "--scale", "0.01", "--sex", "female",
                 "--out", str(out)]) == 0

    big = skel_io.write_template(sample_template.replace(points=p * 100, info={"sex": "female"}), tmp_path / "cm.usda")
    assert_cli_fails(["measure", big], None, capsys, "cm.usda:/Template: is 165.9 m tall",
                     "looks like centimetres: the file's metersPerUnit")
    capsys.readouterr()
    assert main(["validate", str(big)]) == 0  # a warning, not an error
    report = capsys.readouterr().out
    assert "WARNING: /Template: as usdbody reads it, the body is 165.9 m tall" in report
    assert "(plausible_body)" in report


def test_fit_refuses_an_implausible_example(tmp_path, sample_template, capsys):
    from usdbody.usdio import examples as examples_io

    bodies = examples_io.read_examples(EXAMPLES, sample_template)
    pts = bodies.points[:8].copy()
    pts[3] = pts[3][:, [0, 2, 1]]  # one body with its axes swapped
    small = type(bodies)(names=bodies.names[:8], sexes=bodies.sexes[:8], points=pts, provenance=bodies.provenance[:8])
    path = examples_io.write_examples(sample_template, small, tmp_path / "set.usdc")
    out = tmp_path / "m.usdc"
    assert_cli_fails(["fit", "--template", TEMPLATE, "--examples", path, "--out", out], out, capsys,
                     f"set.usdc:{bodies.names[3]}", "along Z")


def test_correspondence_set_bodies_and_plain_meshes_honour_their_transforms(tmp_path, sample_template, female_set):
    from usdbody.usdio.bodies import load_bodies

    src = tmp_path / "set.usdc"
    from usdbody.usdio import examples as examples_io

    sub = type(female_set)(names=female_set.names[:2], sexes=female_set.sexes[:2], points=female_set.points[:2],
                           provenance=female_set.provenance[:2])
    examples_io.write_examples(sample_template, sub, src)
    stage = Usd.Stage.Open(str(src))
    prim = stage.GetPrimAtPath(f"/Examples/{female_set.names[1]}")
    m = _similarity([0, 10, 0], 1.0, [2.0, 0.0, 0.5])
    UsdGeom.Xformable(prim).AddTransformOp().Set(_gf(m))
    moved = tmp_path / "moved.usda"
    stage.GetRootLayer().Export(str(moved))
    got = load_bodies(moved, template=sample_template)
    np.testing.assert_array_equal(got[0].points, female_set.points[0])
    np.testing.assert_allclose(got[1].points, female_set.points[1] @ m[:3, :3] + m[3, :3], atol=1e-6)
    again = Usd.Stage.Open(str(moved))
    world = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(again.GetPrimAtPath(prim.GetPath())))
    np.testing.assert_allclose(world, m, atol=1e-12)  # the reference for the expected points


def test_a_plain_mesh_prim_is_where_its_transforms_put_it(tmp_path, sample_template):
    from usdbody.usdio.bodies import load_bodies

    stage = Usd.Stage.CreateNew(str(tmp_path / "mesh.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    xf = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(xf.GetPrim())
    m = _similarity([90, 0, 0], 100.0, [50.0, 20.0, 0.0])  # a Y-up metre mesh stood up in a cm Z-up world
    xf.AddTransformOp().Set(_gf(m))
    mesh = UsdGeom.Mesh.Define(stage, "/World/Anna")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(sample_template.points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(sample_template.face_vertex_counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(sample_template.face_vertex_indices))
    stage.GetRootLayer().Save()
    got = load_bodies(tmp_path / "mesh.usda", template=sample_template, sex="female")[0]
    np.testing.assert_allclose(got.points, sample_template.points + [0.5, 0.0, -0.2], atol=1e-6)


def _random_affine(rng, similarity: bool) -> np.ndarray:
    m = _similarity(rng.uniform(-180, 180, 3), rng.uniform(0.3, 3.0), rng.normal(scale=2.0, size=3))
    if not similarity:
        m[:3, :3] = m[:3, :3] @ (np.eye(3) + rng.uniform(-0.3, 0.3, (3, 3)))  # shear and uneven scale
    return m


@pytest.mark.parametrize("seed", range(16))
def test_random_layouts_read_as_usdskel_shows_them(seed, tiny_template, tmp_path):
    """Random similarities on the SkelRoot's parent, the SkelRoot and the Skeleton, a random affine
    geomBindTransform and Mesh transform, random units and up axis, and (every other case) a rest
    pose apart from the bind pose: points and joints agree with UsdSkel + XformCache."""
    from conftest import random_pose

    rng = np.random.default_rng(seed)
    t = tiny_template
    if seed % 2:
        t = t.replace(rig=type(t.rig)(t.rig.joint_paths, t.rig.parents, t.rig.bind_transforms,
                                      random_pose(t.rig, rng, 0.5)))
    mpu, up = float(rng.choice([0.01, 0.0254, 1.0, 3.7])), str(rng.choice(["y", "z"]))
    path = _write_laid_out(t, tmp_path / "r.usda", parent=_random_affine(rng, True), root=_random_affine(rng, True),
                           skel=_random_affine(rng, True), mesh=_random_affine(rng, False),
                           geom_bind=_random_affine(rng, False), mpu=mpu, up=up)
    stage = Usd.Stage.Open(str(path))
    anna = stage.GetPrimAtPath("/World/Anna")
    back = skel_io.template_from_prim(stage, anna)
    np.testing.assert_allclose(back.points, _reference(path), rtol=0, atol=1e-5)
    # Joints: UsdSkel's rest-pose skeleton-space transforms, through the Skeleton's world and units.
    skel = UsdSkel.Skeleton(anna.GetChild("Skeleton"))
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root(anna), Usd.TraverseInstanceProxies())
    joints = np.array(cache.GetSkelQuery(skel).ComputeJointSkelTransforms(Usd.TimeCode.Default()))
    w = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(skel.GetPrim())) @ _to_yup_m(mpu, up)
    np.testing.assert_allclose(back.rig.bind_positions, joints[:, 3, :3] @ w[:3, :3] + w[3, :3], rtol=0, atol=1e-6)
    # Joint axes: UsdSkel's, turned by the frame's rotation, and still rigid.
    s = np.cbrt(np.linalg.det(w[:3, :3]))
    np.testing.assert_allclose(back.rig.bind_transforms[:, :3, :3],
                               np.linalg.inv(w[:3, :3] / s) @ joints[:, :3, :3] @ (w[:3, :3] / s), atol=1e-6)


def test_a_maya_like_layout_measures_as_the_original(tmp_path, sample_template, capsys):
    """mayaUSD's habit: centimetres, Y up, the mesh's points in its own space under a transformed
    group, and geomBindTransform = the mesh's world matrix at bind (the Skeleton itself untransformed)."""
    k = _to_yup_m(0.01, "y")
    mesh_world = _similarity([0, 0, 0], 1.0, [0.0, 95.0, 0.0])  # the group lifts the mesh 95 cm
    t = sample_template.replace(info={**dict(sample_template.info), "sex": "female"})
    path = _write_laid_out(t, tmp_path / "maya.usda", mesh=mesh_world, geom_bind=mesh_world, mpu=0.01, up="y",
                           file_frame=np.linalg.inv(k))  # points and skeleton in cm
    # Mesh-space points: the group's lift taken out (geomBindTransform puts it back).
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Anna/Body"))
    pts = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64) - mesh_world[3, :3]
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    stage.GetRootLayer().Save()
    back = skel_io.read_template(path)
    np.testing.assert_allclose(back.points, _reference(path), rtol=0, atol=1e-6)
    np.testing.assert_allclose(back.points, sample_template.points, rtol=0, atol=1e-6)
    got, ref = _measure(capsys, path), _measure(capsys, TEMPLATE, "--sex", "female")
    assert got["fat_percent"] == pytest.approx(ref["fat_percent"], abs=1e-3)
