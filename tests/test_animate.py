"""animate / export-variant: per-variant UsdSkel parity with numpy skinning, blend shapes, validation, errors."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from conftest import SAMPLE, make_tiny_template
from test_motion import bvh_text, rig_motion
from usdbody.method.bodyvector import rebind
from usdbody.cli import main
from usdbody.motion import retarget
from usdbody.method.skinning import forward_kinematics, skin_pose
from usdbody.usdio import skel as skel_io
from usdbody.usdio import variants as variants_io
from usdbody.usdio.animation import usd_skinned_points
from usdbody.usdio.bodies import read_variant
from usdbody.usdio.motion_io import bind_motion_stage, read_usd_motion
from usdbody.usdio.stage import save_stage
from usdbody.usdio.validate import validate_file

WALK = SAMPLE / "motions" / "walk_procedural.usda"
TIMES = (0.0, 2.0, 5.0)


def _variant_asset(template, path, scales, blend=True, **kwargs):
    """A variant asset: the template as 'original' plus rebound copies scaled per axis."""
    vs = [variants_io.ShapeVariant("original", template)]
    for name, s in scales.items():
        s = np.asarray(s, dtype=float)
        vs.append(variants_io.ShapeVariant(name, rebind(template, template.points * s, template.rig.bind_positions * s)))
    shapes = {"bulge": np.random.default_rng(1).normal(scale=0.01, size=template.points.shape)} if blend else None
    return variants_io.write_variant_asset(path, template, vs, blend_shapes=shapes, **kwargs)


@pytest.fixture(scope="module")
def tiny_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("anim")
    t = make_tiny_template()
    asset = _variant_asset(t, d / "tiny_variants.usda", {"tall": 1.2, "wide": [1.15, 0.95, 1.1]})
    other_set = _variant_asset(t, d / "tiny_other_set.usda", {"tall": 1.2}, variant_set="shape")
    local = rig_motion(t.rig, 6)
    motion = save_stage(bind_motion_stage(t.rig, local, np.arange(6.0), name="Clip"), d / "clip.usda")
    plain = skel_io.write_template(t, d / "tiny_plain.usda")
    bvh = d / "clip.bvh"
    bvh.write_text(bvh_text(t.rig, local))
    return {"dir": d, "template": t, "asset": asset, "motion": motion, "plain": plain, "bvh": bvh, "local": local,
            "other_set": other_set}


def _stage_with(path, variant=None, variant_set="bodyShape"):
    """A fresh stage (so a fresh UsdSkel cache) with the variant chosen in its session layer."""
    stage = Usd.Stage.Open(str(path))
    if variant:
        root = stage.GetDefaultPrim()
        with Usd.EditContext(stage, stage.GetSessionLayer()):
            root.GetVariantSets().GetVariantSet(variant_set).SetVariantSelection(variant)
    return stage


def _extent(stage, path):
    return np.array(UsdGeom.Boundable(stage.GetPrimAtPath(path)).GetExtentAttr().Get(), dtype=np.float64)


def _check_extents(out, variants, times, root="/Tiny", mesh="/Tiny/Body", variant_set="bodyShape", inside=False):
    """Per variant: the Mesh's extent is its rest points' box; the SkelRoot's has UsdSkel's own extent
    at every time code, recomputed here, and their union as its default. inside: UsdSkel's skinned
    points at ``times`` also lie inside the sample (UsdSkel's bound is approximate, so only for
    human motions). Returns, per variant, how far the points leave the rest extent (> 0: they do)."""
    left_rest = {}
    for v in variants:
        stage = _stage_with(out, v, variant_set)
        mesh_box = _extent(stage, mesh)
        rest = np.array(UsdGeom.Mesh(stage.GetPrimAtPath(mesh)).GetPointsAttr().Get())
        np.testing.assert_array_equal(mesh_box, np.stack([rest.min(0), rest.max(0)]))
        boundable = UsdGeom.Boundable(stage.GetPrimAtPath(root))
        attr = boundable.GetExtentAttr()
        assert set(times) <= set(attr.GetTimeSamples())
        worst = -np.inf
        for t in times:
            box = np.array(attr.Get(Usd.TimeCode(t)), dtype=np.float64)
            np.testing.assert_array_equal(box, np.array(boundable.ComputeExtentFromPlugins(boundable, Usd.TimeCode(t))))
            p = usd_skinned_points(stage, mesh, Usd.TimeCode(t))
            if inside:
                tol = 1e-5 / UsdGeom.GetStageMetersPerUnit(stage)
                assert (p >= box[0] - tol).all() and (p <= box[1] + tol).all(), (v, t, box, p.min(0), p.max(0))
            worst = max(worst, float(max((rest.min(0) - p).max(), (p - rest.max(0)).max())))
        every = np.array([attr.Get(Usd.TimeCode(t)) for t in attr.GetTimeSamples()], dtype=np.float64)
        np.testing.assert_array_equal(_extent(stage, root), np.stack([every[:, 0].min(0), every[:, 1].max(0)]))
        left_rest[v] = worst
    return left_rest


def _anim(stage, root_name):
    skel = UsdSkel.BindingAPI(stage.GetPrimAtPath(f"/{root_name}/Skeleton"))
    return UsdSkel.Animation(stage.GetPrimAtPath(skel.GetAnimationSourceRel().GetForwardedTargets()[0]))


def _check_variant(out, src, variant, motion, times, root="Tiny", mesh="/Tiny/Body"):
    """Max |UsdSkel - numpy| over times for one variant; asserts the authored pose is the retarget's."""
    src_stage = Usd.Stage.Open(str(src))
    body = read_variant(src_stage, src_stage.GetDefaultPrim(), variant) if variant else skel_io.read_template(src)
    expected = retarget(motion, body.rig).local
    stage = _stage_with(out, variant)
    anim = _anim(stage, root)
    worst = 0.0
    for t in times:
        local = np.array(anim.GetTransforms(Usd.TimeCode(t)), dtype=np.float64)
        assert np.abs(local - expected[int(t)]).max() < 1e-6  # float32 channels
        ours = skin_pose(body, local)
        theirs = usd_skinned_points(stage, mesh, Usd.TimeCode(t))
        worst = max(worst, float(np.abs(ours - theirs).max()))
        assert np.abs(theirs - body.points).max() > 1e-2  # the motion really moves the skin
    return worst, body, expected


def test_animate_variants_match_numpy_skinning(tiny_files, capsys):
    asset, out = tiny_files["asset"], tiny_files["dir"] / "tiny_anim.usda"
    before = asset.read_bytes()
    assert main(["animate", str(asset), "--animation", str(tiny_files["motion"]), "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "/Tiny/Skeleton/clip bound, 6 frames" in printed.out
    # The tiny rig's poses swing skin past UsdSkel's joint-based SkelRoot bound; animate says so.
    assert "leaves UsdSkel's SkelRoot extent by up to" in printed.err
    assert asset.read_bytes() == before
    motion = read_usd_motion(tiny_files["motion"])
    roots = {}
    for v in ("original", "tall", "wide"):
        worst, body, expected = _check_variant(out, asset, v, motion, TIMES)
        assert worst < 1e-5, (v, worst)
        roots[v] = expected[:, 0, 3, :3] - body.rig.rest_transforms[0, 3, :3]
        # At rest (the input's joint-less Sliders animation) UsdSkel gives the variant's rest shape.
        rest = usd_skinned_points(_stage_with(asset, v), "/Tiny/Body")
        assert np.abs(rest - body.points).max() < 1e-5
    # Root motion scales with the variant: 1.2x for the uniformly taller one.
    np.testing.assert_allclose(roots["tall"], 1.2 * roots["original"], atol=1e-9)
    assert np.abs(roots["tall"]).max() > 0.1
    assert validate_file(out) == []
    # Bounds over the whole clip, inside each variant (an opinion outside would override them).
    left_rest = _check_extents(out, ("original", "tall", "wide"), np.arange(6.0))
    assert min(left_rest.values()) > 0.05, left_rest  # the rest-pose extents would not have bounded the motion
    layer = Sdf.Layer.FindOrOpen(str(out))
    assert not layer.GetAttributeAtPath("/Tiny.extent") and not layer.GetAttributeAtPath("/Tiny/Body.extent")
    boxes = {v: _extent(_stage_with(out, v), "/Tiny") for v in ("original", "tall", "wide")}
    assert np.abs(boxes["tall"] - boxes["original"]).max() > 0.05  # each variant has its own
    # The selection the file authors is still the asset's default.
    assert Usd.Stage.Open(str(out)).GetDefaultPrim().GetVariantSets().GetVariantSet("bodyShape") \
        .GetVariantSelection() == "original"


def test_blend_shapes_still_resolve_through_the_new_animation(tiny_files):
    out = tiny_files["dir"] / "tiny_bs.usda"
    assert main(["animate", str(tiny_files["asset"]), "--animation", str(tiny_files["motion"]), "--out", str(out)]) == 0
    stage = _stage_with(out, "tall")
    anim = _anim(stage, "Tiny")
    assert list(anim.GetBlendShapesAttr().Get()) == ["bulge"] and list(anim.GetBlendShapeWeightsAttr().Get()) == [0]
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        anim.GetBlendShapeWeightsAttr().Set([1.0])
    src = Usd.Stage.Open(str(tiny_files["asset"]))
    body = read_variant(src, src.GetDefaultPrim(), "tall")
    offsets = np.array(stage.GetPrimAtPath("/Tiny/Body/BlendShapes/bulge").GetAttribute("offsets").Get())
    local = np.array(anim.GetTransforms(Usd.TimeCode(2.0)))
    ours = skin_pose(body, local, points=body.points + offsets)
    theirs = usd_skinned_points(stage, "/Tiny/Body", Usd.TimeCode(2.0))
    assert np.abs(ours - theirs).max() < 1e-5
    assert np.abs(ours - skin_pose(body, local)).max() > 5e-3


def test_animate_plain_asset_from_bvh(tiny_files):
    out = tiny_files["dir"] / "plain_bvh.usda"
    assert main(["animate", str(tiny_files["plain"]), "--animation", str(tiny_files["bvh"]), "--out", str(out),
                 "--name", "Clip"]) == 0
    t = tiny_files["template"]
    stage = _stage_with(out)
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Tiny/Skeleton/Clip"))
    # 30 fps BVH frames land at 24 fps time codes 0, 0.8, 1.6, ...
    times = sorted(anim.GetRotationsAttr().GetTimeSamples())
    np.testing.assert_allclose(times, 0.8 * np.arange(6), atol=1e-9)
    want = forward_kinematics(tiny_files["local"], t.rig.parents)
    for i, tc in enumerate(times):
        local = np.array(anim.GetTransforms(Usd.TimeCode(tc)))
        got = forward_kinematics(local, t.rig.parents)
        assert np.abs(got[:, :3, :3] - want[i, :, :3, :3]).max() < 1e-6  # the BVH's motion, float32 quaternions
        assert np.abs(skin_pose(t, local) - usd_skinned_points(stage, "/Tiny/Body", Usd.TimeCode(tc))).max() < 1e-5
    assert validate_file(out) == []
    assert _check_extents(out, [None], times)[None] > 0.05


def test_centimetre_z_up_asset_gets_the_motion_in_its_units(tiny_files, tmp_path):
    from pxr import UsdGeom, Vt

    from usdbody.usdio.stage import stage_to_metres_yup

    t = tiny_files["template"]
    cm = tmp_path / "cm.usda"
    cm.write_bytes(tiny_files["plain"].read_bytes())  # edit a copy: the open layer is shared in-process
    stage = Usd.Stage.Open(str(cm))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    k = stage_to_metres_yup(stage)
    kinv = np.linalg.inv(k)
    UsdGeom.Mesh(stage.GetPrimAtPath("/Tiny/Body")).GetPointsAttr().Set((t.points @ kinv[:3, :3]).astype(np.float32))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Tiny/Skeleton"))
    skel.GetBindTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(k @ t.rig.bind_transforms @ kinv))
    skel.GetRestTransformsAttr().Set(Vt.Matrix4dArray.FromNumpy(k @ t.rig.rest_transforms @ kinv))
    stage.GetRootLayer().Save()
    out_cm, out_m = tmp_path / "cm_anim.usda", tmp_path / "m_anim.usda"
    for src, out in ((cm, out_cm), (tiny_files["plain"], out_m)):
        assert main(["animate", str(src), "--animation", str(tiny_files["motion"]), "--out", str(out)]) == 0
    s_cm, s_m = Usd.Stage.Open(str(out_cm)), Usd.Stage.Open(str(out_m))
    a_cm, a_m = _anim(s_cm, "Tiny"), _anim(s_m, "Tiny")
    for tc in TIMES:
        local_cm = np.array(a_cm.GetTransforms(Usd.TimeCode(tc)))
        local_m = np.array(a_m.GetTransforms(Usd.TimeCode(tc)))
        np.testing.assert_allclose(kinv @ local_cm @ k, local_m, atol=1e-5)
        assert np.abs(local_cm[1, 3, :3]).max() > 10  # centimetres in the file (0.4 m bone)
    for out in (out_cm, out_m):
        assert _check_extents(out, [None], np.arange(6.0))[None] > 0.05 / UsdGeom.GetStageMetersPerUnit(
            Usd.Stage.Open(str(out)))
    # The same box: the centimetre Z-up one is the metre Y-up one in its units and axes.
    corners = _extent(s_cm, "/Tiny") @ k[:3, :3]
    np.testing.assert_allclose(np.sort(corners, axis=0), _extent(s_m, "/Tiny"), atol=1e-5)


def test_export_variant_flattens_one_animated_variant(tiny_files, capsys):
    anim_out = tiny_files["dir"] / "tiny_for_export.usda"
    assert main(["animate", str(tiny_files["asset"]), "--animation", str(tiny_files["motion"]), "--out",
                 str(anim_out)]) == 0
    flat = tiny_files["dir"] / "flat_wide.usda"
    assert main(["export-variant", str(anim_out), "--variant", "wide", "--out", str(flat)]) == 0
    assert "variant wide" in capsys.readouterr().out
    stage = Usd.Stage.Open(str(flat))
    assert not any(p.GetVariantSets().GetNames() for p in stage.Traverse())
    assert "variantSet" not in flat.read_text()
    src = Usd.Stage.Open(str(tiny_files["asset"]))
    body = read_variant(src, src.GetDefaultPrim(), "wide")
    back = skel_io.read_template(flat)
    np.testing.assert_allclose(back.points, body.points, atol=1e-6)
    np.testing.assert_allclose(back.rig.bind_transforms, body.rig.bind_transforms, atol=1e-9)
    assert validate_file(flat) == []
    for t in TIMES:  # the animation came along
        a = usd_skinned_points(stage, "/Tiny/Body", Usd.TimeCode(t))
        b = usd_skinned_points(_stage_with(anim_out, "wide"), "/Tiny/Body", Usd.TimeCode(t))
        assert np.abs(a - b).max() < 1e-6


@pytest.fixture(scope="module")
def human_template():
    from usdbody.makehuman.source import MakeHumanSource, build_template

    return build_template(MakeHumanSource(SAMPLE / "makehuman"), rig="game_engine")[0]


def test_walk_on_makehuman_variants(tmp_path, human_template, capsys):
    template = human_template
    asset = _variant_asset(template, tmp_path / "person.usdc", {"tall": 1.1}, blend=False)
    out = tmp_path / "person_walk.usdc"
    assert main(["animate", str(asset), "--animation", str(WALK), "--out", str(out)]) == 0
    assert "SkelRoot extent" not in capsys.readouterr().err  # the walk stays inside UsdSkel's bound
    motion = read_usd_motion(WALK)
    frames = (0.0, 9.0, 20.0)
    names = template.rig.joint_names
    feet = [names.index(n) for n in ("foot_l", "foot_r", "ball_l", "ball_r")]
    for v in ("original", "tall"):
        worst, body, expected = _check_variant(out, asset, v, motion, frames, root="Template", mesh="/Template/Body")
        assert worst < 1e-5, (v, worst)
        world = forward_kinematics(expected, body.rig.parents)
        rest = forward_kinematics(body.rig.rest_transforms, body.rig.parents)
        lift = world[:, feet, 3, 1] - rest[feet, 3, 1]
        assert np.abs(lift.min(axis=1)).max() < 1e-6  # each variant keeps a foot on its own ground (float32 file)
    assert validate_file(out) == []
    left_rest = _check_extents(out, ("original", "tall"), (0.0, 5.0, 9.0, 14.0, 20.0, 27.0), root="/Template",
                               mesh="/Template/Body", inside=True)
    assert min(left_rest.values()) > 0.3, left_rest  # the walk travels well past the rest-pose box


def test_other_variant_set_needs_and_takes_variant_set(tiny_files, capsys):
    asset, motion = tiny_files["other_set"], tiny_files["motion"]
    out = tiny_files["dir"] / "other_set_anim.usda"
    assert main(["animate", str(asset), "--animation", str(motion), "--out", str(out), "--variant-set", "shape"]) == 0
    capsys.readouterr()
    m = read_usd_motion(motion)
    src = Usd.Stage.Open(str(asset))
    for v in ("original", "tall"):
        body = read_variant(src, src.GetDefaultPrim(), v, "shape")
        stage = _stage_with(out, v, "shape")
        local = np.array(_anim(stage, "Tiny").GetTransforms(Usd.TimeCode(2.0)))
        np.testing.assert_allclose(local, retarget(m, body.rig).local[2], atol=1e-6)  # each variant its own
    _check_extents(out, ("original", "tall"), TIMES, variant_set="shape")


def test_reference_pose_option_maps_a_tpose_bvh(tmp_path, human_template):
    import json

    from usdbody.motion import mpfb_pose
    from usdbody.types import Rig

    pose_file = SAMPLE / "makehuman" / "poses" / "game_engine_fk" / "t-pose.json"
    rig = human_template.rig
    tpose = mpfb_pose(rig, json.loads(pose_file.read_text()))
    bvh = tmp_path / "t.bvh"
    bvh.write_text(bvh_text(Rig(rig.joint_paths, rig.parents, forward_kinematics(tpose, rig.parents), tpose),
                            np.stack([tpose])))
    asset = skel_io.write_template(human_template, tmp_path / "human.usda")
    out = tmp_path / "human_t.usda"
    assert main(["animate", str(asset), "--animation", str(bvh), "--reference-pose", str(pose_file),
                 "--out", str(out)]) == 0
    stage = _stage_with(out)
    anim = _anim(stage, "Template")
    np.testing.assert_allclose(np.array(anim.GetTransforms(Usd.TimeCode(0.0))), tpose, atol=1e-6)


# --- bad input: one line, exit 2, nothing written ---------------------------------


def _bad_cases(f):
    d = f["dir"]
    bad_bvh = d / "bad.bvh"
    bad_bvh.write_text(bvh_text(f["template"].rig, f["local"]).replace("MOTION", "MOTON"))
    isdir = d / "isdir.usda"
    isdir.mkdir(exist_ok=True)
    a, m = str(f["asset"]), str(f["motion"])
    return [
        (["animate", str(d / "nope.usda"), "--animation", m, "--out", "{out}"], "no such file"),
        (["animate", a, "--animation", str(d / "nope.usda"), "--out", "{out}"], "no such file"),
        (["animate", a, "--animation", a, "--out", "{out}"], "no SkelAnimation with joints"),
        (["animate", a, "--animation", str(WALK), "--out", "{out}"], "no joint of the motion matches"),
        (["animate", a, "--animation", str(bad_bvh), "--out", "{out}"], "expected 'MOTION'"),
        (["animate", a, "--animation", m, "--out", "{out}", "--name", "Sliders"], "already exists"),
        (["animate", a, "--animation", m, "--out", "{out}", "--name", "1 clip"], "not a valid USD identifier"),
        (["animate", a, "--animation", m, "--out", "{out}", "--anim-prim", "/Tiny"], "not a SkelAnimation"),
        (["animate", a, "--animation", m, "--out", str(isdir)], "cannot be overwritten"),
        (["animate", a, "--animation", m, "--out", str(d / "missing_dir" / "x.usda")], "does not exist"),
        (["animate", a, "--animation", m, "--out", a], "must differ"),
        (["animate", a, "--animation", m, "--out", m], "must differ from --animation"),
        (["animate", str(f["other_set"]), "--animation", m, "--out", "{out}"],
         "has no variant set 'bodyShape' (its variant sets: shape); pass --variant-set"),
        (["animate", str(f["other_set"]), "--animation", m, "--out", "{out}", "--variant-set", "nope"],
         "has no variant set 'nope' (its variant sets: shape)"),
        (["export-variant", a, "--variant", "nope", "--out", "{out}"], "no variant 'nope'"),
        (["export-variant", str(f["plain"]), "--variant", "tall", "--out", "{out}"], "no variant set"),
        (["export-variant", str(d / "nope.usda"), "--variant", "tall", "--out", "{out}"], "no such file"),
        (["export-variant", a, "--variant", "tall", "--out", str(isdir)], "cannot be overwritten"),
    ]


def test_bad_input_exits_2_with_one_line_and_writes_nothing(tiny_files, capsys, tmp_path):
    asset_bytes = tiny_files["asset"].read_bytes()
    motion_bytes = tiny_files["motion"].read_bytes()
    for argv, message in _bad_cases(tiny_files):
        out = tmp_path / "out.usda"
        argv = [x.replace("{out}", str(out)) for x in argv]
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, (argv, err)
        assert not out.exists() and list(tmp_path.iterdir()) == [], argv
    assert tiny_files["asset"].read_bytes() == asset_bytes
    assert tiny_files["motion"].read_bytes() == motion_bytes
    assert not (tiny_files["dir"] / "missing_dir").exists()


def test_out_through_a_link_to_an_input_is_refused(tiny_files, capsys, tmp_path):
    import os

    links = tmp_path / "links"
    links.mkdir()
    for name, target, flag in (("asset.usda", tiny_files["asset"], None),
                               ("motion.usda", tiny_files["motion"], "--animation")):
        before = target.read_bytes()
        link = links / name
        os.symlink(target, link)
        assert main(["animate", str(tiny_files["asset"]), "--animation", str(tiny_files["motion"]),
                     "--out", str(link)]) == 2
        err = capsys.readouterr().err.strip()
        assert "must differ" in err and (flag or "input asset") in err and len(err.splitlines()) == 1, err
        assert target.read_bytes() == before and link.is_symlink()
