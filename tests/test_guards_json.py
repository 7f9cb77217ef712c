"""Guards that match the README, --json documents, sex rules, variant order and SD sliders."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import SAMPLE, assert_cli_fails
from usdbody.cli import main
from usdbody.method.guards import MIN_RESIDUAL_DOF, check_identifiable, check_targets
from usdbody.method.model import ParameterInfo

EXAMPLES = str(SAMPLE / "examples_female.usdc")
FAT = ParameterInfo("fat_percent", "percent", 6.7, 33.0, 12.79, 3.25)  # the calibrated male model's numbers


def _json(capsys, schema):
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == schema
    return doc


# --- target guards --------------------------------------------------------------------------------

def test_targets_inside_the_sample_range_are_still_judged_in_weighted_sds():
    with pytest.warns(UserWarning, match="2.48 SD"):
        check_targets(np.array([12.79 + 2.48 * 3.25]), [FAT])
    with pytest.raises(Exception, match="4.68 SD.*--allow-extrapolation"):
        check_targets(np.array([28.0]), [FAT])  # inside [6.7, 33], as in the issue
    with pytest.warns(UserWarning, match="4.68 SD"):
        check_targets(np.array([28.0]), [FAT], allow_extrapolation=True)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_targets(np.array([12.79 + 1.9 * 3.25]), [FAT]) == []


@pytest.fixture(scope="module")
def male_model(tmp_path_factory):
    out = tmp_path_factory.mktemp("male") / "male.usdc"
    assert main(["fit", "--template", "template", "--examples", "examples_male", "--calibrate", "--out", str(out)]) == 0
    return out


def test_modify_refuses_a_target_beyond_3_weighted_sd_inside_the_range(male_model, tmp_path, capsys):
    capsys.readouterr()
    out = tmp_path / "m.usda"
    base = ["modify", male_model, "examples_male", "--body", "male_003", "--variant", "heavy:fat_percent=28"]
    assert_cli_fails(base + ["--out", out], out, capsys, "fat_percent=28", "SD", "--allow-extrapolation")
    assert main([str(a) for a in base + ["--allow-extrapolation", "--json", "--out", out]]) == 0
    captured = capsys.readouterr()
    assert "SD from the weighted sample mean" in captured.err
    doc = json.loads(captured.out)
    assert doc["variants"][0]["target_sd"]["fat_percent"] > 4.5


def test_a_missed_target_warns_with_the_value_reached(female_model_path, tmp_path, capsys):
    out = tmp_path / "far.usda"
    assert main(["modify", str(female_model_path), EXAMPLES, "--body", "female_007", "--allow-extrapolation",
                 "--variant", "huge:fat_percent=60", "--json", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    reached = doc["variants"][0]["measured"]["fat_percent"]
    assert reached < 57  # the linear model cannot get there
    assert f"fat_percent reached {reached:.4g}, not the target 60" in captured.err
    assert doc["variants"][0]["warnings"] and "reached" in doc["variants"][0]["warnings"][0]


# --- fit guards -----------------------------------------------------------------------------------

def _subset_set(path, names, template, copies=None):
    from usdbody.types import BodySet
    from usdbody.usdio import examples as examples_io

    bodies = examples_io.read_examples(SAMPLE / "examples_female.usdc", template, names=names)
    pts = bodies.points if copies is None else np.repeat(bodies.points[:1], copies, axis=0)
    n = len(pts)
    examples_io.write_examples(template, BodySet([f"b{i}" for i in range(n)], ["female"] * n, pts), path)
    return path


def test_fit_warns_with_few_degrees_of_freedom(tmp_path, capsys, sample_template):
    ex = _subset_set(tmp_path / "five.usdc", [f"female_{i:03d}" for i in range(5)], sample_template)
    assert main(["fit", "--template", "template", "--examples", str(ex), "--json", "--out",
                 str(tmp_path / "m.usdc")]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert doc["schema"] == "usdbody.fit/1"
    assert doc["regression"]["residual_dof"] == 1 and doc["regression"]["min_residual_dof"] == MIN_RESIDUAL_DOF
    assert "1 residual degree of freedom" in doc["warnings"][0]
    assert "1 residual degree of freedom" in captured.err


def test_fit_refuses_a_regression_that_is_not_identifiable(tmp_path, capsys, sample_template):
    ex = _subset_set(tmp_path / "same.usdc", ["female_000"], sample_template, copies=8)
    out = tmp_path / "m.usdc"
    assert_cli_fails(["fit", "--template", "template", "--examples", ex, "--out", out], out, capsys,
                     "not identifiable", "the same value on every body")


def test_identifiability_rule():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(30, 2))
    assert check_identifiable(x, np.ones(30), ["a", "b"]) == []
    with pytest.raises(Exception, match="linearly dependent"):
        check_identifiable(np.column_stack([x[:, 0], 2 * x[:, 0] + 1]), np.ones(30), ["a", "b"])
    with pytest.raises(Exception, match="0 residual degrees"):
        check_identifiable(x[:3], np.ones(3), ["a", "b"])


# --- --json on validate, rig, synthesize; plurals and slopes --------------------------------------

def test_validate_json_matches_the_text_report(tmp_path, capsys):
    assert main(["validate", "template", "--json"]) == 0
    doc = _json(capsys, "usdbody.validate/1")
    assert doc["passed"] is True and doc["errors"] == 0 and doc["warnings"] == len(doc["findings"])
    assert main(["validate", "template"]) == 0
    text = capsys.readouterr().out.strip().splitlines()
    assert text[-1].endswith(f"0 errors, {doc['warnings']} warning{'s' if doc['warnings'] != 1 else ''}")
    assert main(["validate", "--rules", "--json"]) == 0
    assert {r["name"] for r in _json(capsys, "usdbody.validate.rules/1")["rules"]} >= {"joint_paths"}


def test_rig_json(tmp_path, capsys):
    out = tmp_path / "r.usda"
    assert main(["rig", "examples_female", "--body", "female_010", "--template", "template", "--json",
                 "--out", str(out)]) == 0
    doc = _json(capsys, "usdbody.rig/1")
    assert doc["out"] == str(out) and doc["sex"] == "female" and doc["joints"] == 53
    assert doc["rest_skinning_error_m"] < 1e-5 and 0 < doc["joint_moved_mean_m"] <= doc["joint_moved_max_m"]


def test_synthesize_json_and_sex(female_model_path, tmp_path, capsys, sample_template):
    from usdbody.method.anthropometry import measure
    from usdbody.usdio import skel as skel_io

    out = tmp_path / "avg.usda"
    assert main(["synthesize", str(female_model_path), "--set", "fat_percent=30", "--json", "--out", str(out)]) == 0
    doc = _json(capsys, "usdbody.synthesize/1")
    body = skel_io.read_template(out)
    m = measure(body.points[None], body.face_vertex_counts, body.face_vertex_indices, ["female"])
    fat = next(p for p in doc["parameters"] if p["name"] == "fat_percent")
    assert fat["asked"] == 30.0 and abs(fat["measured"] - float(m.column("fat_percent")[0])) < 1e-6
    assert_cli_fails(["synthesize", female_model_path, "--set", "fat_percent=30", "--sex", "male", "--out",
                      tmp_path / "x.usda"], tmp_path / "x.usda", capsys, "female bodies only")


def test_import_meshes_asks_for_sex(tmp_path, capsys, sample_template):
    obj = tmp_path / "anna.obj"
    assert main(["export-mesh", "examples_female", "--body", "female_007", "--out", str(obj)]) == 0
    capsys.readouterr()
    out = tmp_path / "s.usdc"
    assert_cli_fails(["import-meshes", "--template", "template", obj, "--out", out], out, capsys, "--sex")
    assert main(["import-meshes", "--template", "template", str(obj), "--sex", "male", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip().endswith("1 body imported")
    assert main(["measure", str(out), "--json"]) == 0
    assert _json(capsys, "usdbody.measure/1")["bodies"][0]["sex"] == "male"


def test_mixed_sex_synthesize_asks_for_sex(tmp_path, capsys, sample_template):
    from usdbody.types import BodySet
    from usdbody.usdio import examples as examples_io

    f = examples_io.read_examples(SAMPLE / "examples_female.usdc", sample_template, [f"female_{i:03d}" for i in range(8)])
    m = examples_io.read_examples(SAMPLE / "examples_male.usdc", sample_template, [f"male_{i:03d}" for i in range(8)])
    ex = examples_io.write_examples(sample_template, BodySet(f.names + m.names, f.sexes + m.sexes,
                                                             np.concatenate([f.points, m.points])), tmp_path / "mix.usdc")
    model = tmp_path / "mix_model.usdc"
    assert main(["fit", "--template", "template", "--examples", str(ex), "--params", "stature_cm",
                 "--out", str(model)]) == 0
    capsys.readouterr()
    out = tmp_path / "a.usda"
    assert_cli_fails(["synthesize", model, "--set", "stature_cm=170", "--out", out], out, capsys, "--sex")
    assert main(["synthesize", str(model), "--set", "stature_cm=170", "--sex", "male", "--out", str(out)]) == 0


def test_plurals_and_slopes():
    from usdbody.render.report import format_slope, plural

    assert [plural(1, "body"), plural(2, "body"), plural(1, "warning"), plural(0, "error")] == \
        ["1 body", "2 bodies", "1 warning", "0 errors"]
    assert format_slope(1.63e-16, "stature_cm", "fat_percent") == "0 cm/%"
    assert format_slope(-0.41234567, "stature_cm", "fat_percent") == "-0.4123 cm/%"


def test_calibrated_fit_prints_its_zero_slope_as_0_with_units(tmp_path, capsys):
    assert main(["fit", "--template", "template", "--examples", "examples_female", "--calibrate",
                 "--out", str(tmp_path / "m.usdc")]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "calibration" in ln)
    assert "-> 0 cm/%" in line and "e-1" not in line


# --- variant order and sliders --------------------------------------------------------------------

@pytest.fixture(scope="module")
def ordered(female_model_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("order") / "o.usda"
    assert main(["modify", str(female_model_path), EXAMPLES, "--body", "female_007",
                 "--variant", "tall:stature_cm=162", "--variant", "fat_low:fat_percent=20",
                 "--variant", "fat_high:fat_percent=28", "--variant", "pear:hip_waist_ratio=1.52",
                 "--json", "--out", str(out)]) == 0
    return out


def test_variants_keep_the_command_line_order(ordered, capsys):
    from types import SimpleNamespace

    from usdbody.commands.preview import load_preview_bodies

    expected = ["original", "tall", "fat_low", "fat_high", "pear"]
    assert main(["measure", str(ordered), "--all-variants", "--json"]) == 0
    assert [b["variant"] for b in _json(capsys, "usdbody.measure/1")["bodies"]] == expected
    args = SimpleNamespace(file=str(ordered), body=None, prim=None, variant=None, all_variants=True,
                           variant_set="bodyShape", frame=None, joints=False)
    bodies, _, _ = load_preview_bodies(args)
    assert [b.label.split("\n")[0] for b in bodies] == expected
    assert "usdBody:variantOrder" in ordered.read_text()


def test_modify_json_agrees_with_measure(ordered, female_model_path, capsys, tmp_path):
    out = tmp_path / "j.usda"
    assert main(["modify", str(female_model_path), EXAMPLES, "--body", "female_007", "--variant",
                 "tall:stature_cm=162", "--json", "--out", str(out)]) == 0
    doc = _json(capsys, "usdbody.modify/1")
    assert doc["default_variant"] == "original" and [v["name"] for v in doc["variants"]] == ["tall"]
    assert main(["measure", str(out), "--variant", "tall", "--json"]) == 0
    measured = _json(capsys, "usdbody.measure/1")["bodies"][0]
    for p, v in doc["variants"][0]["measured"].items():
        assert abs(v - measured[p]) < 1e-3, p
    assert doc["blend_shapes"] == sorted(f"{p}_{d}_1sd" for p in doc["source"] for d in ("plus", "minus"))


def test_sd_sliders_at_weight_1_are_a_one_sd_modification(ordered, female_model, sample_template):
    """Weight 1 of <param>_plus_1sd (as UsdSkel applies it) moves the original as modify does for +1 SD."""
    from pxr import Usd

    from usdbody.usdio.animation import usd_skinned_points

    std = {p.name: p.std for p in female_model.parameters_}
    stage = Usd.Stage.Open(str(ordered))
    root = stage.GetDefaultPrim()
    shapes = [c.GetName() for c in stage.GetPrimAtPath(root.GetPath().AppendPath("Body/BlendShapes")).GetChildren()]
    assert shapes == [f"{p}_{d}_1sd" for p in std for d in ("plus", "minus")]
    anim = stage.GetPrimAtPath(root.GetPath().AppendPath("Skeleton/Sliders"))
    names = list(anim.GetAttribute("blendShapes").Get())
    rest = usd_skinned_points(stage, root.GetPath().AppendChild("Body"))
    weights = np.zeros(len(names), dtype=np.float32)
    weights[names.index("fat_percent_plus_1sd")] = 1.0
    anim.GetAttribute("blendShapeWeights").Set(weights.tolist())
    dialled = usd_skinned_points(stage, root.GetPath().AppendChild("Body"))
    info = stage.GetPrimAtPath(root.GetPath().AppendPath("Body/BlendShapes/fat_percent_plus_1sd")).GetCustomData()
    assert info["usdbody"]["change_per_weight"] == pytest.approx(std["fat_percent"])
    # the model's own +1 SD step (modify's variant before it holds the ground contact and the
    # parameters the variant does not name, issue #16)
    from usdbody.method.modifier import BodyModifier
    from usdbody.usdio.bodies import read_variant

    orig_body = read_variant(stage, root, "original")
    mod = BodyModifier(female_model, sample_template, orig_body, "female")
    target = mod.source.copy()
    target[list(female_model.parameter_names).index("fat_percent")] += std["fat_percent"]
    step = mod.step_for(target).points
    np.testing.assert_allclose(dialled - rest, step - orig_body.points, atol=2e-5)
    assert np.abs(dialled - rest).max() > 5e-3  # one SD of fat moves the surface visibly


def _model_of(asset):
    from pxr import Usd

    stage = Usd.Stage.Open(str(asset))
    rel = stage.GetDefaultPrim().GetAttribute("usdBody:model").Get()
    return (asset.parent / rel).resolve()


def test_table_columns_have_one_precision():
    from usdbody.render.report import format_table

    text = format_table([{"name": "a", "fat_percent": 8.5123, "hip_waist_ratio": 1.2},
                         {"name": "b", "fat_percent": 22.31, "hip_waist_ratio": 1.4567}],
                        ["name", "hip_waist_ratio", "fat_percent"])
    rows = [ln.split() for ln in text.splitlines()[2:]]
    assert rows == [["a", "1.200", "8.5"], ["b", "1.457", "22.3"]]


def test_progress_goes_to_stderr_only(tmp_path, capsys):
    """fit --progress draws its steps on stderr (tqdm); stdout is the same as without it."""
    base = ["fit", "--template", "template", "--examples", "examples_female", "--json"]
    assert main(base + ["--out", str(tmp_path / "a.usdc")]) == 0
    quiet = capsys.readouterr()
    assert main(base + ["--progress", "--out", str(tmp_path / "b.usdc")]) == 0
    loud = capsys.readouterr()
    assert "fit: regressing" in loud.err and "fit: regressing" not in quiet.err
    strip = lambda doc: {k: v for k, v in json.loads(doc).items() if k not in ("out", "seconds")}  # noqa: E731
    assert strip(loud.out) == strip(quiet.out)
    assert (tmp_path / "a.usdc").read_bytes() == (tmp_path / "b.usdc").read_bytes()


def test_import_makehuman_shows_progress_on_stderr(tmp_path, capsys):
    a, b = tmp_path / "a.usda", tmp_path / "b.usda"
    assert main(["import-makehuman", "--no-regressor", "--out", str(a)]) == 0
    quiet = capsys.readouterr()
    assert main(["import-makehuman", "--no-regressor", "--progress", "--out", str(b)]) == 0
    loud = capsys.readouterr()
    for step in ("reading the MakeHuman assets", "building the template (rig game_engine)", "writing b.usda"):
        assert f"import-makehuman: {step}" in loud.err and step not in quiet.err
    assert a.read_bytes() == b.read_bytes()
