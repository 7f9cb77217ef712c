"""export-mesh: any body to OBJ/PLY in template order; posed frames skinned by UsdSkel, checked with numpy LBS."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SAMPLE, assert_cli_fails
from usdbody.cli import main


@pytest.fixture(scope="module")
def walked(tmp_path_factory):
    d = tmp_path_factory.mktemp("walk")
    out = d / "template_walk.usda"
    assert main(["animate", str(SAMPLE / "template.usda"), "--animation", "walk", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_set_entry_round_trips_through_import_meshes(tmp_path, capsys, suffix, sample_template):
    from usdbody.meshfiles import read_mesh_points
    from usdbody.usdio import examples as examples_io

    out = tmp_path / f"anna{suffix}"
    assert main(["export-mesh", "examples_female", "--body", "female_007", "--out", str(out)]) == 0
    assert "13380 vertices" in capsys.readouterr().out
    expected = examples_io.read_examples(SAMPLE / "examples_female.usdc", sample_template, ["female_007"]).points[0]
    np.testing.assert_allclose(read_mesh_points(out, sample_template), expected, atol=1e-8 if suffix == ".obj" else 0)
    assert main(["import-meshes", "--template", "template", str(out), "--sex", "female",
                 "--out", str(tmp_path / "s.usdc")]) == 0


def test_posed_frame_matches_numpy_skinning(tmp_path, walked, sample_template):
    from pxr import Usd, UsdSkel

    from usdbody.meshfiles import read_mesh_points
    from usdbody.method.skinning import skin_pose

    out = tmp_path / "posed.obj"
    assert main(["export-mesh", str(walked), "--posed", "6", "--out", str(out)]) == 0
    posed = read_mesh_points(out, sample_template)
    stage = Usd.Stage.Open(str(walked))
    anim = next(UsdSkel.Animation(p) for p in stage.Traverse() if p.IsA(UsdSkel.Animation)
                and len(UsdSkel.Animation(p).GetJointsAttr().Get() or []))
    order = [str(j) for j in anim.GetJointsAttr().Get()]
    local = np.array(anim.GetTransforms(Usd.TimeCode(6)), dtype=np.float64).reshape(-1, 4, 4)
    skel_order = list(sample_template.rig.joint_paths)
    local = local[[order.index(j) for j in skel_order]]
    expected = skin_pose(sample_template, local)
    assert np.abs(posed - expected).max() < 2e-5  # float32 points in USD
    assert np.abs(posed - sample_template.points).max() > 0.05  # a walk frame, not the rest pose


def test_variant_and_errors(tmp_path, capsys, walked):
    assert_cli_fails(["export-mesh", "examples_female", "--body", "female_007", "--posed", "3",
                      "--out", tmp_path / "x.obj"], tmp_path / "x.obj", capsys, "no skeleton animation")
    assert_cli_fails(["export-mesh", SAMPLE / "template.usda", "--posed", "3", "--out", tmp_path / "x.obj"],
                     tmp_path / "x.obj", capsys, "has no joint animation")
    assert_cli_fails(["export-mesh", walked, "--variant", "nope", "--out", tmp_path / "x.obj"],
                     tmp_path / "x.obj", capsys, "no variant set")
    assert_cli_fails(["export-mesh", "examples_female", "--body", "female_007", "--out", tmp_path / "x.stl"],
                     None, capsys, ".obj or .ply")
    assert_cli_fails(["export-mesh", "examples_female", "--out", tmp_path / "x.obj"], tmp_path / "x.obj", capsys,
                     "pick one with --body")


def test_a_variant_rest_and_posed(tmp_path, female_model_path, sample_template):
    """--variant picks the variant's own rest shape; with --posed, its own skeleton drives the skin."""
    from pxr import Usd, UsdSkel

    from usdbody.meshfiles import read_mesh_points
    from usdbody.method.skinning import skin_pose
    from usdbody.usdio.bodies import read_variant

    shapes, walk = tmp_path / "s.usda", tmp_path / "w.usda"
    assert main(["modify", str(female_model_path), "examples_female", "--body", "female_007",
                 "--variant", "tall:stature_cm=164", "--out", str(shapes)]) == 0
    assert main(["animate", str(shapes), "--animation", "walk", "--out", str(walk)]) == 0
    stage = Usd.Stage.Open(str(shapes))
    tall = read_variant(stage, stage.GetDefaultPrim(), "tall")
    rest = tmp_path / "tall.ply"
    assert main(["export-mesh", str(shapes), "--variant", "tall", "--out", str(rest)]) == 0
    np.testing.assert_allclose(read_mesh_points(rest, sample_template), tall.points, atol=1e-6)
    posed = tmp_path / "tall_6.obj"
    assert main(["export-mesh", str(walk), "--variant", "tall", "--posed", "6", "--out", str(posed)]) == 0
    wstage = Usd.Stage.Open(str(walk))
    root = wstage.GetDefaultPrim()
    with Usd.EditContext(wstage, wstage.GetSessionLayer()):
        root.GetVariantSets().GetVariantSet("bodyShape").SetVariantSelection("tall")
    skel = UsdSkel.Skeleton(wstage.GetPrimAtPath(root.GetPath().AppendChild("Skeleton")))
    anim = UsdSkel.Animation(wstage.GetPrimAtPath(UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel()
                                                  .GetTargets()[0]))
    order = [str(j) for j in anim.GetJointsAttr().Get()]
    local = np.array(anim.GetTransforms(Usd.TimeCode(6)), dtype=np.float64).reshape(-1, 4, 4)
    local = local[[order.index(j) for j in tall.rig.joint_paths]]
    expected = skin_pose(tall, local)
    assert np.abs(read_mesh_points(posed, sample_template) - expected).max() < 2e-5
