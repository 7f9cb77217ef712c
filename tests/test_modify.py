"""`usdbody modify` / `synthesize`: identity, UsdSkel skinning per variant, direction, --exact, errors."""

from __future__ import annotations

import os

import numpy as np
import pytest
from pxr import Usd

from conftest import SAMPLE, make_tiny_template
from usdbody.method.anthropometry import measure
from usdbody.cli import main
from usdbody.usdio import skel as skel_io
from usdbody.usdio.animation import usd_skinned_points
from usdbody.usdio.bodies import load_bodies, read_variant, variant_names

EXAMPLES = str(SAMPLE / "examples_female.usdc")


def _measure(template, points, sex="female"):
    m = measure(points[None], template.face_vertex_counts, template.face_vertex_indices, [sex])
    return {f: float(m.column(f)[0]) for f in ("fat_percent", "hip_waist_ratio", "stature_cm", "waist_cm", "hip_cm")}


@pytest.fixture(scope="module")
def modified(female_model_path, female_set, sample_template, tmp_path_factory):
    body = "female_007"
    x = _measure(sample_template, female_set.points[female_set.index(body)])
    out = tmp_path_factory.mktemp("mod") / "shapes.usda"
    argv = ["modify", str(female_model_path), EXAMPLES, "--body", body,
            "--variant", f"same:fat_percent={x['fat_percent']!r},hip_waist_ratio={x['hip_waist_ratio']!r},"
                         f"stature_cm={x['stature_cm']!r}",
            "--variant", f"heavy:fat_percent={x['fat_percent'] + 6}",
            "--variant", f"slim:fat_percent={x['fat_percent'] - 4}",
            "--variant", f"tall:stature_cm={x['stature_cm'] + 6}",
            "--variant", f"pear:hip_waist_ratio={x['hip_waist_ratio'] + 0.05}",
            "--out", str(out)]
    assert main(argv) == 0
    return out, female_set.points[female_set.index(body)], x


def test_identity(modified):
    out, points, _ = modified
    stage = Usd.Stage.Open(str(out))
    root = stage.GetDefaultPrim()
    assert variant_names(stage, root) == ["original", "same", "heavy", "slim", "tall", "pear"]  # as made
    assert root.GetVariantSets().GetVariantSet("bodyShape").GetVariantSelection() == "original"
    original = read_variant(stage, root, "original")
    assert np.abs(original.points - points).max() < 1e-6
    same = read_variant(stage, root, "same")
    assert np.abs(same.points - original.points).max() < 1e-6
    assert np.abs(same.rig.bind_transforms - original.rig.bind_transforms).max() < 1e-6
    assert root.HasAPI("BodyShapeAPI")


def test_every_variant_skins_to_its_rest_shape_and_validates(modified):
    out, _, _ = modified
    assert main(["validate", str(out)]) == 0
    first = Usd.Stage.Open(str(out))
    names = variant_names(first, first.GetDefaultPrim())
    for v in names:
        stage = Usd.Stage.Open(str(out))  # fresh stage and UsdSkel cache per variant
        root = stage.GetDefaultPrim()
        root.GetVariantSets().GetVariantSet("bodyShape").SetVariantSelection(v)
        rest = skel_io.template_from_prim(stage, root).points
        skinned = usd_skinned_points(stage, root.GetPath().AppendChild("Body"))
        assert np.abs(skinned - rest).max() < 1e-5, v


def test_direction_of_change(modified, sample_template):
    out, _, x = modified
    bodies = {b.variant: b for b in load_bodies(out, all_variants=True)}
    m = {v: _measure(sample_template, b.points) for v, b in bodies.items()}
    assert m["heavy"]["fat_percent"] > x["fat_percent"] + 2
    assert m["heavy"]["waist_cm"] > m["original"]["waist_cm"] and m["heavy"]["hip_cm"] > m["original"]["hip_cm"]
    assert m["slim"]["fat_percent"] < x["fat_percent"] - 1
    assert m["tall"]["stature_cm"] > x["stature_cm"] + 4
    assert m["pear"]["hip_waist_ratio"] > x["hip_waist_ratio"]
    # The variant records what it was asked for and what it measures.
    stage = Usd.Stage.Open(str(out))
    root = stage.GetDefaultPrim()
    root.GetVariantSets().GetVariantSet("bodyShape").SetVariantSelection("heavy")
    measured = list(root.GetAttribute("usdBody:measuredValues").Get())
    assert measured[0] == pytest.approx(m["heavy"]["fat_percent"], abs=1e-6)


def test_exact_meets_tolerances_on_ten_bodies(female_model_path, female_model, tmp_path):
    info = {p.name: p for p in female_model.parameters_}
    rng = np.random.default_rng(4)
    for i in range(10):
        fat = rng.uniform(info["fat_percent"].minimum + 3, info["fat_percent"].maximum - 3)
        hwr = rng.uniform(info["hip_waist_ratio"].minimum + 0.03, info["hip_waist_ratio"].maximum - 0.03)
        stature = rng.uniform(info["stature_cm"].minimum + 3, info["stature_cm"].maximum - 3)
        out = tmp_path / f"e{i}.usdc"
        body = f"female_{5 * i + 2:03d}"
        assert main(["modify", str(female_model_path), EXAMPLES, "--body", body, "--exact", "--variant",
                     f"t:fat_percent={fat},hip_waist_ratio={hwr},stature_cm={stature}", "--out", str(out)]) == 0
        stage = Usd.Stage.Open(str(out))
        root = stage.GetDefaultPrim()
        root.GetVariantSets().GetVariantSet("bodyShape").SetVariantSelection("t")
        got = np.array(root.GetAttribute("usdBody:measuredValues").Get())
        assert abs(got[0] - fat) <= 0.2 and abs(got[1] - hwr) <= 0.002 and abs(got[2] - stature) <= 0.2, (body, got)


def test_synthesize_writes_the_average_body(female_model_path, sample_template, tmp_path):
    out = tmp_path / "avg.usda"
    assert main(["synthesize", str(female_model_path), "--set", "fat_percent=30", "hip_waist_ratio=1.45",
                 "stature_cm=165", "--out", str(out)]) == 0
    assert main(["validate", str(out)]) == 0
    avg = skel_io.read_template(out)
    m = _measure(sample_template, avg.points)
    assert abs(m["stature_cm"] - 165) < 3 and abs(m["fat_percent"] - 30) < 3


def _fails(argv, out, capsys, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not os.path.exists(out)


def test_bad_modifications(female_model_path, tmp_path, capsys):
    out = str(tmp_path / "o.usda")
    base = ["modify", str(female_model_path), EXAMPLES, "--body", "female_001"]
    _fails(base + ["--variant", "huge:fat_percent=95", "--out", out], out, capsys, "SD")
    _fails(base + ["--variant", "x:shoe_size=44", "--out", out], out, capsys, "shoe_size")
    _fails(base + ["--variant", "nocolon", "--out", out], out, capsys, "NAME:param=value")
    _fails(base + ["--variant", "x:fat_percent=abc", "--out", out], out, capsys, "not a number")
    _fails(base + ["--variant", "2fat:fat_percent=30", "--out", out], out, capsys, "identifier")
    tiny = skel_io.write_template(make_tiny_template(), tmp_path / "tiny.usda")
    _fails(["modify", str(female_model_path), str(tiny), "--sex", "female", "--variant", "a:fat_percent=30",
            "--out", out], out, capsys, "vertices")


def test_sex_skin_and_partial_source(female_model_path, tmp_path, capsys, sample_template):
    male = str(SAMPLE / "examples_male.usdc")
    _fails(["modify", str(female_model_path), male, "--body", "male_000", "--variant", "a:fat_percent=20",
            "--out", str(tmp_path / "m.usda")], str(tmp_path / "m.usda"), capsys, "female bodies")
    bad = sample_template.replace(joint_weights=sample_template.joint_weights * 1.5, info={"sex": "female"})
    path = skel_io.write_template(bad, tmp_path / "bad.usda")
    _fails(["modify", str(female_model_path), str(path), "--variant", "a:fat_percent=20",
            "--out", str(tmp_path / "b.usda")], str(tmp_path / "b.usda"), capsys, "sum to 1.5")
    out = tmp_path / "p.usda"
    assert main(["modify", str(female_model_path), EXAMPLES, "--body", "female_005", "--source", "fat_percent=25",
                 "--variant", "a:fat_percent=30", "--out", str(out)]) == 0
    stage = Usd.Stage.Open(str(out))
    src = list(stage.GetDefaultPrim().GetAttribute("usdBody:sourceValues").Get())
    assert src[0] == 25 and 1.0 < src[1] < 2.0 and 130 < src[2] < 200  # the others measured


def test_input_is_never_changed_and_skeleton_must_match(female_model_path, tmp_path, capsys):
    rigged = tmp_path / "b.usda"
    assert main(["rig", EXAMPLES, "--body", "female_003", "--template", str(SAMPLE / "template.usda"),
                 "--out", str(rigged)]) == 0
    before = rigged.read_bytes()
    assert main(["modify", str(female_model_path), str(rigged), "--variant", "a:fat_percent=30",
                 "--out", str(tmp_path / "o.usda")]) == 0
    assert rigged.read_bytes() == before
    other = tmp_path / "default_rig.usda"
    assert main(["import-makehuman", "--source", str(SAMPLE / "makehuman"), "--rig", "default", "--no-regressor",
                 "--out", str(other)]) == 0
    capsys.readouterr()
    _fails(["modify", str(female_model_path), str(other), "--sex", "female", "--variant", "a:fat_percent=30",
            "--out", str(tmp_path / "x.usda")], str(tmp_path / "x.usda"), capsys, "joints")


def test_out_of_range_target_warns_and_extrapolation_can_be_forced(female_model_path, female_model, tmp_path, capsys):
    info = {p.name: p for p in female_model.parameters_}
    beyond = info["stature_cm"].maximum + 0.5
    assert (beyond - info["stature_cm"].mean) / info["stature_cm"].std < 3
    out = tmp_path / "w.usdc"
    assert main(["modify", str(female_model_path), EXAMPLES, "--body", "female_001", "--variant",
                 f"a:stature_cm={beyond}", "--out", str(out)]) == 0
    assert "outside the sample range" in capsys.readouterr().err
    far = info["fat_percent"].mean + 4 * info["fat_percent"].std
    out2 = tmp_path / "x.usdc"
    assert main(["modify", str(female_model_path), EXAMPLES, "--body", "female_001", "--allow-extrapolation",
                 "--variant", f"a:fat_percent={far}", "--out", str(out2)]) == 0


def test_modify_imports_no_scipy(female_model_path, tmp_path):
    """A modify process loads no scipy module: importing any costs more than the modification
    (benchmarks/bench_modify.py)."""
    import subprocess
    import sys

    code = ("import sys\nfrom usdbody.cli import main\n"
            f"rc = main(['modify', {str(female_model_path)!r}, {str(SAMPLE / 'examples_female.usdc')!r}, "
            f"'--body', 'female_007', '--variant', 'heavy:fat_percent=35', '--exact', "
            f"'--out', {str(tmp_path / 'out.usdc')!r}])\n"
            "print(rc, [m for m in sys.modules if m.split('.')[0] == 'scipy'])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines()[-1] == "0 []", out.stdout
