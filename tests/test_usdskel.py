"""Template assets: write/read round trip, units and axes on read, validation, UsdSkel skinning parity."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from conftest import random_pose
from usdbody.errors import UsdFormatError
from usdbody.skinning import forward_kinematics, linear_blend_skinning, skinning_transforms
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


def test_centimetre_z_up_stage_reads_as_metres_y_up(tiny_template, tmp_path):
    path = skel_io.write_template(tiny_template, tmp_path / "m.usda")
    stage = Usd.Stage.Open(str(path))
    # Re-express the asset in centimetres, Z-up: p_z = p_y @ inv(K) with K the reader's conversion.
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    k = stage_io.stage_to_metres_yup(stage)
    kinv = np.linalg.inv(k)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Tiny/Body"))
    mesh.GetPointsAttr().Set((tiny_template.points @ kinv[:3, :3]).astype(np.float32))
    sk = stage.GetPrimAtPath("/Tiny/Skeleton")
    from pxr import UsdSkel, Vt
    s = UsdSkel.Skeleton(sk)
    s.GetBindTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(k @ tiny_template.rig.bind_transforms @ kinv))
    s.GetRestTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(k @ tiny_template.rig.rest_transforms @ kinv))
    stage.GetRootLayer().Export(str(tmp_path / "cm.usda"))
    back = skel_io.read_template(tmp_path / "cm.usda")
    assert kinv[0, 0] == pytest.approx(100.0)
    np.testing.assert_allclose(back.points, tiny_template.points, atol=1e-5)
    np.testing.assert_allclose(back.rig.bind_transforms, tiny_template.rig.bind_transforms, atol=1e-9)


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
