"""The project's validation rules: each fires on a broken asset at the right prim, and the samples stay clean."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from conftest import SAMPLE
from usdbody.cli import main
from usdbody.usdio import skel as skel_io
from usdbody.usdio.validate import ERROR, RULES, WARNING, validate_file

PROJECT_RULES = {r.name for r in RULES}
NEW_RULES = {"variant_overridden", "joint_paths", "finite_points", "extent_bounds_points",
             "blend_shape_offsets", "bind_transforms_invertible"}


def _by(findings, rule):
    return [f for f in findings if f.rule == rule]


def _project(findings):
    return [str(f) for f in findings if f.rule in PROJECT_RULES or f.severity == ERROR]


@pytest.fixture(scope="module")
def modify_output(tmp_path_factory):
    """A `usdbody modify` variant asset (variants original and heavy) of the 13380-vertex sample body."""
    d = tmp_path_factory.mktemp("modify")
    assert main(["fit", "--template", str(SAMPLE / "template.usda"),
                 "--examples", str(SAMPLE / "examples_female.usdc"), "--out", str(d / "m.usdc")]) == 0
    assert main(["modify", str(d / "m.usdc"), str(SAMPLE / "examples_female.usdc"), "--body", "female_007",
                 "--variant", "heavy:fat_percent=33", "--out", str(d / "v.usda")]) == 0
    return d / "v.usda"


@pytest.fixture
def tiny(tiny_template, tmp_path):
    """A clean tiny template asset as an editable stage; ``save()`` writes it and returns its findings."""
    path = skel_io.write_template(tiny_template, tmp_path / "t.usda")
    stage = Usd.Stage.Open(str(path))

    class Asset:
        pass

    a = Asset()
    a.stage, a.path = stage, path
    a.skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Tiny/Skeleton"))
    a.mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Tiny/Body"))

    def save():
        stage.GetRootLayer().Save()
        return validate_file(path)

    a.save = save
    return a


def test_new_rules_are_registered():
    assert NEW_RULES <= PROJECT_RULES
    assert [r.name for r in RULES if not r.per_variant] == ["variant_overridden"]


@pytest.mark.parametrize("name", ["template.usda", "examples_female.usdc"])
def test_sample_assets_stay_clean(name):
    assert _project(validate_file(SAMPLE / name)) == []


def test_modify_output_stays_clean(modify_output):
    assert _project(validate_file(modify_output)) == []


def test_tiny_template_is_clean(tiny):
    assert _project(tiny.save()) == []


# variant_overridden

def test_points_authored_outside_the_variants_override_them(modify_output, tmp_path):
    stage = Usd.Stage.Open(str(modify_output))
    layer = stage.GetRootLayer()
    assert layer.GetPropertyAtPath("/female_007{bodyShape=heavy}Body.points")  # authored inside the variant
    assert not layer.GetPropertyAtPath("/female_007/Body.points")
    # The mistake: the composed points written back outside the variants.
    points = UsdGeom.Mesh(stage.GetPrimAtPath("/female_007/Body")).GetPointsAttr()
    points.Set(points.Get())
    out = tmp_path / "overridden.usda"
    layer.Export(str(out))
    found = _by(validate_file(out), "variant_overridden")
    assert sorted((f.path, f.variant, f.severity) for f in found) == [
        ("/female_007/Body.points", "bodyShape=heavy", ERROR),
        ("/female_007/Body.points", "bodyShape=original", ERROR)]
    assert "ignored" in found[0].message


def test_relationship_and_time_samples_outside_a_variant(tiny):
    vs = tiny.stage.GetPrimAtPath("/Tiny").GetVariantSets().AddVariantSet("bodyShape")
    vs.AddVariant("thin")
    vs.SetVariantSelection("thin")
    with vs.GetVariantEditContext():
        UsdSkel.BindingAPI(tiny.mesh).GetSkeletonRel().SetTargets(["/Tiny/Skeleton"])
        tiny.mesh.GetPrim().CreateAttribute("usdbody:onlyInVariant", Sdf.ValueTypeNames.Float).Set(1.0)
        tiny.mesh.GetPrim().CreateAttribute("usdbody:animated", Sdf.ValueTypeNames.Float).Set(2.0)
    # Outside the variant: a time-sampled value (no default) for usdbody:animated.
    tiny.mesh.GetPrim().CreateAttribute("usdbody:animated", Sdf.ValueTypeNames.Float).Set(3.0, Usd.TimeCode(1))
    found = _by(tiny.save(), "variant_overridden")
    assert sorted((f.path, f.variant) for f in found) == [("/Tiny/Body.skel:skeleton", "bodyShape=thin"),
                                                         ("/Tiny/Body.usdbody:animated", "bodyShape=thin")]


# joint_paths

@pytest.mark.parametrize("joints, words", [
    (["root", "root/mid", "root/mid/top", "root/mid/top.L"], "'root/mid/top.L' is not a relative path"),
    (["root", "root/mid", "root/mid/top", "root/mid/side L"], "'root/mid/side L' is not a relative path"),
    (["root", "root/mid/top", "root/mid", "root/mid/side"], "its parent 'root/mid' comes later"),
    (["root", "root/mid", "root/mid/top", "root/arm/side"], "its parent 'root/arm' is not in joints"),
])
def test_bad_joint_paths(tiny, joints, words):
    tiny.skel.GetJointsAttr().Set(joints)
    found = _by(tiny.save(), "joint_paths")
    assert [(f.path, f.severity) for f in found] == [("/Tiny/Skeleton", ERROR)]
    assert words in found[0].message


# finite_points

def test_non_finite_points_and_offsets(tiny):
    pts = np.array(tiny.mesh.GetPointsAttr().Get())
    pts[7, 1] = np.nan
    tiny.mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    bs = UsdSkel.BlendShape.Define(tiny.stage, "/Tiny/Body/Grow")
    bs.CreateOffsetsAttr([(0, 0, 0), (0, float("inf"), 0)])
    bs.CreatePointIndicesAttr([3, 4])
    found = _by(tiny.save(), "finite_points")
    assert sorted((f.path, f.severity) for f in found) == [("/Tiny/Body.points", ERROR),
                                                           ("/Tiny/Body/Grow.offsets", ERROR)]
    assert "index 7" in [f for f in found if f.path.endswith("points")][0].message


def test_non_finite_points_in_one_variant_only(modify_output, tmp_path):
    stage = Usd.Stage.Open(str(modify_output))
    spec = stage.GetRootLayer().GetAttributeAtPath("/female_007{bodyShape=heavy}Body.points")
    pts = np.array(spec.default)
    pts[100] = np.nan
    spec.default = Vt.Vec3fArray.FromNumpy(pts.astype(np.float32))
    out = tmp_path / "nan.usda"
    stage.GetRootLayer().Export(str(out))
    found = _by(validate_file(out), "finite_points")
    assert [(f.path, f.variant) for f in found] == [("/female_007/Body.points", "bodyShape=heavy")]


# extent_bounds_points

def test_extent_that_misses_a_point_warns(tiny):
    pts = np.array(tiny.mesh.GetPointsAttr().Get())
    ext = np.array(tiny.mesh.GetExtentAttr().Get())
    pts[0] = ext[1] + [0.0, 0.01, 0.0]
    tiny.mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    found = _by(tiny.save(), "extent_bounds_points")
    assert [(f.path, f.severity) for f in found] == [("/Tiny/Body", WARNING)]
    assert found[0].message.startswith("1 points outside")


def test_extent_within_tolerance_is_clean(tiny):
    ext = np.array(tiny.mesh.GetExtentAttr().Get())
    shrink = 1e-7 * np.linalg.norm(ext[1] - ext[0])  # far below the 1e-5 relative tolerance
    tiny.mesh.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy((ext + [[shrink] * 3, [-shrink] * 3]).astype(np.float32)))
    assert _by(tiny.save(), "extent_bounds_points") == []


# blend_shape_offsets

def _add_shapes(tiny, shapes):
    names = []
    for name, offsets, indices in shapes:
        bs = UsdSkel.BlendShape.Define(tiny.stage, f"/Tiny/Body/{name}")
        bs.CreateOffsetsAttr([(0.0, 0.01, 0.0)] * offsets)
        if indices is not None:
            bs.CreatePointIndicesAttr(indices)
        names.append(name)
    binding = UsdSkel.BindingAPI(tiny.mesh)
    binding.CreateBlendShapesAttr(names)
    binding.CreateBlendShapeTargetsRel().SetTargets([f"/Tiny/Body/{n}" for n in names])


def test_blend_shape_offset_counts_and_indices(tiny):
    n = len(tiny.mesh.GetPointsAttr().Get())
    _add_shapes(tiny, [("ok_sparse", 2, [0, n - 1]), ("ok_dense", n, None),
                       ("too_few_offsets", 2, [0, 1, 2]), ("out_of_range", 2, [0, n]),
                       ("negative", 1, [-1]), ("dense_short", n - 1, None)])
    found = sorted((f.path, f.message) for f in _by(tiny.save(), "blend_shape_offsets"))
    assert found == [
        ("/Tiny/Body/dense_short", f"{n - 1} offsets for a mesh of {n} points and no pointIndices"),
        ("/Tiny/Body/negative", f"1 pointIndices outside [0, {n - 1}] (first -1)"),
        ("/Tiny/Body/out_of_range", f"1 pointIndices outside [0, {n - 1}] (first {n})"),
        ("/Tiny/Body/too_few_offsets", "2 offsets for 3 pointIndices")]


def test_untargeted_blend_shape_uses_its_mesh(tiny):
    n = len(tiny.mesh.GetPointsAttr().Get())
    UsdSkel.BlendShape.Define(tiny.stage, "/Tiny/Body/Shapes/loose").CreateOffsetsAttr([(0, 0, 0)] * (n + 1))
    found = _by(tiny.save(), "blend_shape_offsets")
    assert [f.path for f in found] == ["/Tiny/Body/Shapes/loose"]


# bind_transforms_invertible

def _set_matrices(attr, m):
    attr.Set(Vt.Matrix4dArray([Gf.Matrix4d(*map(float, x.ravel())) for x in m]))


@pytest.mark.parametrize("bad", ["singular", "nan"])
def test_singular_or_non_finite_bind_transform(tiny, bad):
    bind = np.array(tiny.skel.GetBindTransformsAttr().Get())
    if bad == "singular":
        bind[2, :3, :3] = 0.0  # scale 0: det 0
    else:
        bind[2, 3, 0] = np.nan
    _set_matrices(tiny.skel.GetBindTransformsAttr(), bind)
    found = _by(tiny.save(), "bind_transforms_invertible")
    assert [(f.path, f.severity) for f in found] == [("/Tiny/Skeleton", ERROR)]
    assert "'root/mid/top'" in found[0].message


def test_rest_pose_that_is_not_the_bind_pose_warns(tiny):
    rest = np.array(tiny.skel.GetRestTransformsAttr().Get())
    rest[1, 3, 1] += 0.01  # 1 cm on the mid joint: mid and both its children move
    _set_matrices(tiny.skel.GetRestTransformsAttr(), rest)
    found = _by(tiny.save(), "bind_transforms_invertible")
    assert [(f.path, f.severity) for f in found] == [("/Tiny/Skeleton", WARNING)]
    assert "for 3 joints" in found[0].message


def test_rest_pose_within_tolerance_is_clean(tiny):
    rest = np.array(tiny.skel.GetRestTransformsAttr().Get())
    rest[1, 3, 1] += 1e-6
    _set_matrices(tiny.skel.GetRestTransformsAttr(), rest)
    assert _by(tiny.save(), "bind_transforms_invertible") == []
