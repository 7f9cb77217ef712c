"""Template assets: write/read round trip, units and axes on read, validation, UsdSkel skinning parity."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from conftest import random_pose
from usdbody.errors import UsdFormatError
from usdbody.method.skinning import forward_kinematics, linear_blend_skinning, skinning_transforms
from usdbody.usdio import skel as skel_io
from usdbody.usdio import stage as stage_io
from usdbody.usdio.animation import author_animation, bind_animation, usd_skinned_points
from usdbody.usdio.validate import validate_file


def _same(a, b):
    assert a.rig.joint_paths == b.rig.joint_paths
    np.testing.assert_array_equal(a.rig.parents, b.rig.parents)
    np.testing.assert_allclose(a.rig.bind_transforms, b.rig.bind_transforms, atol=1e-12)
    np.testing.assert_allclose(a.rig.rest_transforms, b.rig.rest_transforms, atol=1e-12)
    np.testing.assert_allclose(a.points, b.points, atol=1e-6)
    np.testing.assert_array_equal(a.face_vertex_counts, b.face_vertex_counts)
    np.testing.assert_array_equal(a.face_vertex_indices, b.face_vertex_indices)
    np.testing.assert_array_equal(a.joint_indices, b.joint_indices)
    np.testing.assert_allclose(a.joint_weights, b.joint_weights, atol=1e-7)
    np.testing.assert_allclose(a.uvs, b.uvs, atol=1e-7)


def test_round_trip_and_rewrite_is_identical(tiny_template, tmp_path):
    p1 = skel_io.write_template(tiny_template, tmp_path / "a.usda")
    back = skel_io.read_template(p1)
    _same(tiny_template, back)
    p2 = skel_io.write_template(back, tmp_path / "b.usda")
    assert p1.read_bytes() == p2.read_bytes()
    assert dict(back.info)["rig"] == "tiny"


def test_written_template_validates(tiny_template, tmp_path):
    path = skel_io.write_template(tiny_template, tmp_path / "t.usdc")
    findings = validate_file(path)
    assert not [f for f in findings if f.severity == "error"], [str(f) for f in findings]


def test_centimetre_z_up_stage_reads_as_metres_y_up(tmp_path):
    """A hand-written cm, Z-up asset; expectations from first principles, not from the reader's matrix.

    Z-up (x, y, z) is Y-up (x, z, -y): up stays up, and +y (towards the back in Z-up) becomes -z.
    """
    from pxr import Gf, UsdSkel, Vt

    from conftest import translate

    stage = Usd.Stage.CreateNew(str(tmp_path / "cm.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    root = UsdSkel.Root.Define(stage, "/Body")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Body/Skeleton")
    skel.CreateJointsAttr(["hips", "hips/head"])
    hips = Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 0, 100))  # 1 m up
    # The head: 50 cm further up, 10 cm along +x, 20 cm along +y, and turned +90 degrees about Z-up's up
    # axis (row vectors: x -> y, y -> -x).
    head_local = Gf.Matrix4d((0, 1, 0, 0), (-1, 0, 0, 0), (0, 0, 1, 0), (10, 20, 50, 1))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([hips, head_local * hips]))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([hips, head_local]))
    mesh = UsdGeom.Mesh.Define(stage, "/Body/Mesh")
    mesh.CreatePointsAttr([(0, 0, 100), (0, -50, 0), (20, 0, 0), (0, 30, 40)])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(False, 1).Set([0, 0, 1, 1])
    binding.CreateJointWeightsPrimvar(False, 1).Set([1.0] * 4)
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, -4, 2)))
    stage.GetRootLayer().Save()

    back = skel_io.read_template(tmp_path / "cm.usda")
    # The geomBindTransform's (0, -4, 2) cm Z-up is (0, 0.02, 0.04) m Y-up, baked into the points.
    np.testing.assert_allclose(back.points - [0, 0.02, 0.04],
                               [(0, 1, 0),         # 100 cm up -> 1 m up (+y)
                                (0, 0, 0.5),       # 50 cm towards -y (front) -> +z 0.5 m
                                (0.2, 0, 0),       # x is unchanged
                                (0, 0.4, -0.3)], atol=1e-7)
    assert list(back.rig.joint_paths) == ["hips", "hips/head"]
    np.testing.assert_array_equal(back.rig.parents, [-1, 0])
    bind, rest = back.rig.bind_transforms, back.rig.rest_transforms
    np.testing.assert_allclose(bind[0], translate([0, 1, 0]), atol=1e-12)
    # Head in skeleton space: (10, 20, 150) cm Z-up -> (0.1, 1.5, -0.2) m Y-up.
    np.testing.assert_allclose(bind[1, 3], [0.1, 1.5, -0.2, 1], atol=1e-12)
    np.testing.assert_allclose(rest[1, 3], [0.1, 0.5, -0.2, 1], atol=1e-12)
    # A turn about the up axis stays a turn about the up axis: Y-up x -> Z-up x -> Z-up y -> Y-up -z;
    # Y-up y (up) stays; Y-up z = Z-up -y -> Z-up x -> Y-up x.
    turn = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]
    np.testing.assert_allclose(bind[1, :3, :3], turn, atol=1e-12)
    np.testing.assert_allclose(rest[1, :3, :3], turn, atol=1e-12)
    np.testing.assert_array_equal(back.geom_bind_transform, np.eye(4))

    # Any point moved by the head's transform in the file, then converted, lands where the converted
    # point moved by the converted transform does.
    def to_m_yup(p):
        p = np.asarray(p, dtype=np.float64) / 100.0
        return np.stack([p[..., 0], p[..., 2], -p[..., 1]], -1)

    cm = np.array([(3.0, -7.0, 11.0, 1.0), (-20.0, 5.0, 130.0, 1.0)])
    in_file = (cm @ np.array(head_local * hips))[:, :3]
    converted = np.c_[to_m_yup(cm[:, :3]), np.ones(2)] @ bind[1]
    np.testing.assert_allclose(to_m_yup(in_file), converted[:, :3], atol=1e-12)


def test_usdskel_skinning_matches_numpy(tiny_template, tmp_path):
    rng = np.random.default_rng(7)
    poses = np.stack([random_pose(tiny_template.rig, rng) for _ in range(4)])
    stage = stage_io.new_stage()
    skel_io.author_template(stage, tiny_template)
    author_animation(stage, "/Tiny/Skeleton/Anim", tiny_template.rig.joint_paths, poses, times=[0, 3, 7, 11])
    bind_animation(stage.GetPrimAtPath("/Tiny/Skeleton"), "/Tiny/Skeleton/Anim")
    for t, pose in zip([0, 3, 7, 11], poses):
        ours = linear_blend_skinning(tiny_template.points, tiny_template.joint_indices, tiny_template.joint_weights,
                                     skinning_transforms(forward_kinematics(pose, tiny_template.rig.parents),
                                                         tiny_template.rig.bind_transforms))
        theirs = usd_skinned_points(stage, "/Tiny/Body", Usd.TimeCode(t))
        assert np.abs(ours - theirs).max() < 1e-5
        assert np.abs(ours - tiny_template.points).max() > 1e-3  # the pose really moves the skin


def test_missing_file_and_missing_skel_root(tmp_path):
    with pytest.raises(UsdFormatError, match="no such file"):
        skel_io.read_template(tmp_path / "nope.usda")
    stage = stage_io.new_stage("X")
    UsdGeom.Xform.Define(stage, "/X")
    stage_io.save_stage(stage, tmp_path / "x.usda")
    with pytest.raises(UsdFormatError, match="no SkelRoot"):
        skel_io.read_template(tmp_path / "x.usda")


def test_sample_template_rewrites_byte_for_byte(tmp_path):
    from conftest import SAMPLE

    src = SAMPLE / "template.usda"
    out = skel_io.write_template(skel_io.read_template(src), tmp_path / "t.usda")
    assert out.read_bytes() == src.read_bytes()


def test_unique_rows_is_numpys_unique_by_rows(sample_template):
    from usdbody.usdio.skel import unique_rows

    rng = np.random.default_rng(3)
    cases = [np.ascontiguousarray(sample_template.uvs, dtype=np.float32)]
    cases += [rng.integers(-3, 3, (int(rng.integers(1, 400)), 2)).astype(np.float32) / 2 for _ in range(30)]
    cases += [rng.integers(0, 4, (200, 3)).astype(np.float64)]
    for a in cases:
        values, inverse = np.unique(a, axis=0, return_inverse=True)
        got_values, got_inverse = unique_rows(a)
        np.testing.assert_array_equal(got_values, values)
        np.testing.assert_array_equal(got_inverse, inverse.reshape(-1))
        np.testing.assert_array_equal(got_values[got_inverse], a)


def test_zero_weight_influences_skin_as_usdskels_do():
    """A zero weight contributes nothing, even on a joint whose transform is not finite: the blend
    leaves padding influences out, as UsdSkel.SkinPointsLBS does (checked on its own result)."""
    from pxr import Gf, UsdSkel, Vt

    rng = np.random.default_rng(3)
    n, m, k = 200, 5, 4
    points = rng.normal(size=(n, 3))
    idx = rng.integers(0, m, size=(n, k))
    w = rng.random((n, k))
    w[rng.random((n, k)) < 0.5] = 0.0
    w[:, 0] += 0.1
    idx = np.where(w == 0.0, m - 1, idx % (m - 1))  # the last joint only under zero weights
    xf = np.tile(np.eye(4), (m, 1, 1))
    xf[:, 3, :3] = rng.normal(size=(m, 3))
    xf[:, :3, :3] += 0.1 * rng.normal(size=(m, 3, 3))
    xf[m - 1] = np.nan
    ours = linear_blend_skinning(points, idx, w, xf)
    assert np.isfinite(ours).all()
    q = Vt.Vec3fArray.FromNumpy(points.astype(np.float32))
    xf_usd = xf.copy()
    xf_usd[m - 1] = np.eye(4)  # any finite stand-in: a zero weight must not let it matter
    assert UsdSkel.SkinPointsLBS(Gf.Matrix4d(1), Vt.Matrix4dArray.FromNumpy(xf_usd),
                                 Vt.IntArray.FromNumpy(idx.reshape(-1).astype(np.int32)),
                                 Vt.FloatArray.FromNumpy(w.reshape(-1).astype(np.float32)), k, q)
    np.testing.assert_allclose(ours, np.array(q, dtype=np.float64), atol=2e-5)
