"""`usdbody rig`: a sample body becomes an animatable asset that UsdSkel skins as numpy does."""

from __future__ import annotations

import os

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from conftest import SAMPLE, make_tiny_template, random_pose
from usdbody.cli import main
from usdbody.meshfiles import write_obj
from usdbody.method.skinning import forward_kinematics, linear_blend_skinning, skinning_transforms
from usdbody.usdio import skel as skel_io
from usdbody.usdio.animation import author_animation, bind_animation, usd_skinned_points

TEMPLATE = str(SAMPLE / "template.usda")
EXAMPLES = str(SAMPLE / "examples_female.usdc")


@pytest.fixture(scope="module")
def rigged(tmp_path_factory):
    out = tmp_path_factory.mktemp("rig") / "b.usda"
    assert main(["rig", EXAMPLES, "--body", "female_012", "--template", TEMPLATE, "--out", str(out)]) == 0
    return out


def test_rest_shape_and_joints(rigged, female_set):
    assert main(["validate", str(rigged)]) == 0
    r = skel_io.read_template(rigged)
    q = female_set.points[female_set.index("female_012")]
    assert np.abs(r.points - q).max() < 1e-6
    err = np.linalg.norm(r.rig.bind_positions - female_set.reference_joints[female_set.index("female_012")], axis=1)
    print(f"rigged joints vs MakeHuman rig rules: mean {err.mean() * 1000:.2f} mm, worst {err.max() * 1000:.2f} mm")
    assert err.mean() < 0.002 and err.max() < 0.015
    assert dict(r.info)["sex"] == "female"


def test_usdskel_skinning_under_animation(rigged):
    r = skel_io.read_template(rigged)
    rng = np.random.default_rng(3)
    times = [0.0, 4.0, 9.0]
    poses = np.stack([random_pose(r.rig, rng, amount=0.3) for _ in times])
    stage = Usd.Stage.Open(str(rigged))
    stage.SetEditTarget(stage.GetSessionLayer())
    root = stage.GetDefaultPrim().GetPath()
    author_animation(stage, root.AppendPath("Skeleton/Anim"), r.rig.joint_paths, poses, times)
    bind_animation(stage.GetPrimAtPath(root.AppendChild("Skeleton")), root.AppendPath("Skeleton/Anim"))
    for t, pose in zip(times, poses):
        ours = linear_blend_skinning(r.points, r.joint_indices, r.joint_weights,
                                     skinning_transforms(forward_kinematics(pose, r.rig.parents), r.rig.bind_transforms))
        theirs = usd_skinned_points(stage, root.AppendChild("Body"), Usd.TimeCode(t))
        assert np.abs(ours - theirs).max() < 1e-5


def _fails(capsys, argv, out, needle):
    assert main(["rig", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not os.path.exists(out)


def test_bad_inputs(capsys, tmp_path, sample_template):
    out = tmp_path / "o.usda"
    tiny = skel_io.write_template(make_tiny_template(), tmp_path / "tiny.usda")
    _fails(capsys, [str(tiny), "--template", TEMPLATE, "--sex", "female"], out, "vertices")
    # A template whose mesh carries no skin weights.
    import shutil

    # Edit a copy: opening the sample file itself would edit the layer every later read shares.
    shutil.copy(TEMPLATE, tmp_path / "noweights.usda")
    stage = Usd.Stage.Open(str(tmp_path / "noweights.usda"))
    stage.GetPrimAtPath("/Template/Body").RemoveAPI(UsdSkel.BindingAPI)
    for name in ("primvars:skel:jointIndices", "primvars:skel:jointWeights"):
        stage.GetPrimAtPath("/Template/Body").RemoveProperty(name)
    stage.GetRootLayer().Save()
    _fails(capsys, [EXAMPLES, "--body", "female_000", "--template", str(tmp_path / "noweights.usda")], out,
           "skin weights")
    bad = sample_template.points.copy()
    bad[100] = np.nan
    obj = write_obj(tmp_path / "nan.obj", bad, sample_template.face_vertex_counts, sample_template.face_vertex_indices)
    _fails(capsys, [str(obj), "--template", TEMPLATE, "--sex", "female"], out, "non-finite")
    _fails(capsys, [EXAMPLES, "--template", TEMPLATE], out, "--body")


def test_a_plain_mesh_prim_in_other_units_is_rigged(tmp_path, female_set, sample_template):
    from pxr import Gf, Vt

    # A Z-up, centimetre stage with the body under a translated Xform: nothing usdbody wrote.
    q = female_set.points[female_set.index("female_002")]
    stage = Usd.Stage.CreateNew(str(tmp_path / "plain.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.Xform.Define(stage, "/World").AddTranslateOp().Set(Gf.Vec3d(10, 0, 0))
    mesh = UsdGeom.Mesh.Define(stage, "/World/Anna")
    z_up_cm = np.stack([q[:, 0], -q[:, 2], q[:, 1]], axis=1) * 100 - [10, 0, 0]
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(z_up_cm.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(sample_template.face_vertex_counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(sample_template.face_vertex_indices))
    stage.GetRootLayer().Save()
    out = tmp_path / "anna.usda"
    assert main(["rig", str(tmp_path / "plain.usda"), "--prim", "/World/Anna", "--template", TEMPLATE,
                 "--sex", "female", "--out", str(out)]) == 0
    r = skel_io.read_template(out)
    assert np.abs(r.points - q).max() < 1e-5
    assert main(["validate", str(out)]) == 0
