"""Files written by Blender 5.0.1 (tests/fixtures/blender/, made by tools/make_blender_fixtures.py)
read as the same body as the usdbody assets Blender imported: points, joints, measurements, rig,
modify --exact and animate. UsdSkel's own skinning and XformCache are the reference for the frame."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from conftest import REPO, SAMPLE
from usdbody.method.anthropometry import MEASUREMENT_FIELDS
from usdbody.cli import main
from usdbody.method.modifier import TOLERANCES
from usdbody.usdio import skel as skel_io
from usdbody.usdio.animation import usd_skinned_points

FIXTURES = REPO / "tests" / "fixtures" / "blender"
EXPORTS = ("default", "cm", "yup")
TEMPLATE = SAMPLE / "template.usda"
EXAMPLES = SAMPLE / "examples_female.usdc"
BODY = "female_007"  # the body tools/make_blender_fixtures.py put in the variant asset


def _usd_reference(path, time=Usd.TimeCode.Default()) -> np.ndarray:
    """What usdview shows (at rest, or at ``time`` of a bound animation), in metres Y-up, from UsdSkel
    and UsdGeom alone (not usdbody's maths)."""
    stage = Usd.Stage.Open(str(path))
    mesh = next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh) and p.HasAPI(UsdSkel.BindingAPI))
    skel = UsdSkel.BindingAPI(mesh).GetSkeletonRel().GetTargets()[0]
    skel_space = usd_skinned_points(stage, mesh.GetPath(), time)
    world = np.array(UsdGeom.XformCache(time).GetLocalToWorldTransform(stage.GetPrimAtPath(skel)))
    p = (skel_space @ world[:3, :3] + world[3, :3]) * UsdGeom.GetStageMetersPerUnit(stage)
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        p = np.stack([p[:, 0], p[:, 2], -p[:, 1]], axis=1)  # Z-up (x, y, z) is Y-up (x, z, -y)
    return p


def _measure(capsys, path, *extra) -> dict:
    assert main(["measure", str(path), "--sex", "female", "--json", *map(str, extra)]) == 0
    return json.loads(capsys.readouterr().out)["bodies"][0]


@pytest.fixture(scope="module")
def original_rigged(tmp_path_factory):
    """female_007 rigged from the sample set: the 'original' variant Blender imported."""
    out = tmp_path_factory.mktemp("rig") / f"{BODY}.usda"
    assert main(["rig", str(EXAMPLES), "--body", BODY, "--template", str(TEMPLATE), "--out", str(out)]) == 0
    return out


def test_the_fixtures_are_blenders_layout():
    # What makes them a test: Blender's own stage layout, not usdbody's.
    for e in EXPORTS:
        stage = Usd.Stage.Open(str(FIXTURES / f"template_{e}.usdc"))
        assert stage.GetDefaultPrim().GetPath() == "/root"
        assert UsdGeom.GetStageUpAxis(stage) == ("Y" if e == "yup" else "Z")
        assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01 if e == "cm" else 1.0)
        ops = UsdGeom.Xformable(stage.GetPrimAtPath("/root/Template")).GetOrderedXformOps()
        assert "xformOp:rotateXYZ" in [o.GetOpName() for o in ops]


@pytest.mark.parametrize("export", EXPORTS)
def test_template_reads_as_the_original_and_as_usdskel_shows_it(export, sample_template):
    path = FIXTURES / f"template_{export}.usdc"
    back = skel_io.read_template(path)
    np.testing.assert_allclose(back.points, _usd_reference(path), rtol=0, atol=2e-6)
    np.testing.assert_allclose(back.points, sample_template.points, rtol=0, atol=2e-6)
    assert back.rig.joint_paths == sample_template.rig.joint_paths
    # Blender stores the bind and rest matrices as float32 (about 1e-5 m at 1 m).
    np.testing.assert_allclose(back.rig.bind_transforms, sample_template.rig.bind_transforms, rtol=0, atol=5e-5)
    np.testing.assert_allclose(back.rig.rest_transforms, sample_template.rig.rest_transforms, rtol=0, atol=5e-5)
    np.testing.assert_array_equal(back.joint_indices, sample_template.joint_indices)


@pytest.mark.parametrize("export", EXPORTS)
def test_variant_asset_reads_as_its_default_variant(export, original_rigged):
    original = skel_io.read_template(original_rigged)
    path = FIXTURES / f"variant_{export}.usdc"
    back = skel_io.read_template(path)
    np.testing.assert_allclose(back.points, _usd_reference(path), rtol=0, atol=2e-6)
    np.testing.assert_allclose(back.points, original.points, rtol=0, atol=2e-6)
    np.testing.assert_allclose(back.rig.bind_positions, original.rig.bind_positions, rtol=0, atol=5e-5)


@pytest.mark.parametrize("name", ["template_default", "template_cm", "variant_default", "variant_cm"])
def test_measure_agrees_with_the_original(name, capsys, original_rigged):
    got = _measure(capsys, FIXTURES / f"{name}.usdc")
    ref = _measure(capsys, TEMPLATE if name.startswith("template") else original_rigged)
    assert got["stature_cm"] == pytest.approx(ref["stature_cm"], rel=0.005)
    assert got["waist_cm"] == pytest.approx(ref["waist_cm"], rel=0.01)
    assert got["hip_cm"] == pytest.approx(ref["hip_cm"], rel=0.01)
    assert got["fat_percent"] == pytest.approx(ref["fat_percent"], rel=0.02)
    # In fact the same to float32 rounding, every field.
    for f in MEASUREMENT_FIELDS:
        assert got[f] == pytest.approx(ref[f], abs=1e-3), f


@pytest.mark.parametrize("export", EXPORTS)
def test_rig_lands_every_joint_within_a_millimetre(export, tmp_path):
    ref_out, out = tmp_path / "ref.usda", tmp_path / "b.usda"
    assert main(["rig", str(TEMPLATE), "--template", str(TEMPLATE), "--sex", "female", "--out", str(ref_out)]) == 0
    assert main(["rig", str(FIXTURES / f"template_{export}.usdc"), "--template", str(TEMPLATE), "--sex", "female",
                 "--out", str(out)]) == 0
    a, b = skel_io.read_template(ref_out), skel_io.read_template(out)
    assert np.linalg.norm(a.rig.bind_positions - b.rig.bind_positions, axis=1).max() < 1e-3
    assert main(["validate", str(out)]) == 0


@pytest.mark.parametrize("name", ["template_default", "template_cm", "variant_default"])
def test_modify_exact_meets_its_tolerances(name, female_model_path, tmp_path, capsys):
    out = tmp_path / "shapes.usdc"
    assert main(["modify", str(female_model_path), str(FIXTURES / f"{name}.usdc"), "--sex", "female", "--exact",
                 "--variant", "t:fat_percent=30,hip_waist_ratio=1.47,stature_cm=160", "--template", str(TEMPLATE),
                 "--out", str(out)]) == 0
    capsys.readouterr()
    got = _measure(capsys, out, "--variant", "t")
    for p, target in (("fat_percent", 30), ("hip_waist_ratio", 1.47), ("stature_cm", 160)):
        assert abs(got[p] - target) <= TOLERANCES[p], (p, got[p])


@pytest.mark.parametrize("export", ["default", "cm"])
def test_animate_a_blender_export_plays_as_the_original(export, tmp_path, capsys):
    # animate checks UsdSkel's skinning of its output against numpy's before writing (exit 1 if not);
    # here UsdSkel poses both results, and the Blender file walks exactly as the original does.
    walk = SAMPLE / "motions" / "walk_procedural.usda"
    a, b = tmp_path / "orig.usda", tmp_path / "blender.usda"
    assert main(["animate", str(TEMPLATE), "--animation", str(walk), "--out", str(a)]) == 0
    assert main(["animate", str(FIXTURES / f"template_{export}.usdc"), "--animation", str(walk), "--out", str(b)]) == 0
    assert "UsdSkel vs numpy skinning" in capsys.readouterr().out
    for t in (0.0, 10.0, 20.0):
        pa, pb = _usd_reference(a, Usd.TimeCode(t)), _usd_reference(b, Usd.TimeCode(t))
        assert np.abs(pa - skel_io.read_template(TEMPLATE).points).max() > 0.02  # it does move
        np.testing.assert_allclose(pb, pa, rtol=0, atol=1e-4)


def test_validate_finds_them_plausible(capsys):
    for e in EXPORTS:
        assert main(["validate", str(FIXTURES / f"template_{e}.usdc")]) == 0
        assert "plausible_body" not in capsys.readouterr().out
