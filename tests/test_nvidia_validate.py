"""NVIDIA's asset validator (`nvidia_usd_validate --variants`, default rules) passes every kind of file usdbody writes."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from conftest import SAMPLE
from usdbody.cli import main

pytest.importorskip("usd_validation_nvidia")
CLI = Path(sys.executable).parent / "nvidia_usd_validate"
MH = SAMPLE / "makehuman"
WALK = SAMPLE / "motions" / "walk_procedural.usda"


def nvidia(path) -> tuple:
    """(failures, warnings, output) of the package's own command on ``path``."""
    run = subprocess.run([str(CLI), "--variants", str(path)], capture_output=True, text=True)
    text = run.stdout + run.stderr
    if "No issues found." in text:
        assert run.returncode == 0, text[-2000:]
        return 0, 0, text
    counts = {k: int(v) for k, v in re.findall(r"(Failures|Warnings|Errors): (\d+)", text)}
    assert "Failures" in counts, text[-2000:]
    return counts["Failures"] + counts.get("Errors", 0), counts.get("Warnings", 0), text


@pytest.fixture(scope="module")
def written(tmp_path_factory, sample_template):
    """One file of each kind, written by usdbody's commands in their default (.usdc) format."""
    from usdbody.usdio import skel as skel_io
    from usdbody.usdio.model import read_model
    from usdbody.usdio.motion_io import bind_motion_stage, read_usd_motion
    from usdbody.usdio.stage import save_stage

    d = tmp_path_factory.mktemp("nvidia")
    f = {"template": skel_io.write_template(sample_template, d / "template.usdc")}
    f["correspondence set"] = d / "set.usdc"
    assert main(["population", "--source", str(MH), "--count", "12", "--sex", "female", "--seed", "7",
                 "--template", str(f["template"]), "--out", str(f["correspondence set"])]) == 0
    f["model"] = d / "model.usdc"
    assert main(["fit", "--template", str(f["template"]), "--examples", str(f["correspondence set"]),
                 "--params", "fat_percent", "--out", str(f["model"])]) == 0
    f["rigged body"] = d / "rigged.usdc"
    assert main(["rig", str(f["correspondence set"]), "--body", "female_003", "--template", str(f["template"]),
                 "--out", str(f["rigged body"])]) == 0
    model = read_model(f["model"])[0]
    p = model.parameters_[0]
    f["variant asset"] = d / "shapes.usdc"
    assert main(["modify", str(f["model"]), str(f["rigged body"]),
                 "--variant", f"fuller:fat_percent={p.mean + 0.5 * p.std:.2f}",
                 "--variant", f"leaner:fat_percent={p.mean - 0.5 * p.std:.2f}", "--out", str(f["variant asset"])]) == 0
    f["animated asset"] = d / "walk.usdc"
    assert main(["animate", str(f["variant asset"]), "--animation", str(WALK), "--out", str(f["animated asset"])]) == 0
    f["export-variant output"] = d / "fuller_walk.usdc"
    assert main(["export-variant", str(f["animated asset"]), "--variant", "fuller",
                 "--out", str(f["export-variant output"])]) == 0
    f["synthesized body"] = d / "average.usdc"
    assert main(["synthesize", str(f["model"]), "--set", f"fat_percent={p.mean:.2f}",
                 "--out", str(f["synthesized body"])]) == 0
    motion = read_usd_motion(WALK)
    f["motion"] = save_stage(bind_motion_stage(sample_template.rig, motion.local, motion.times, name="Walk"),
                             d / "motion.usdc")
    return f


KINDS = ("template", "correspondence set", "model", "rigged body", "variant asset", "animated asset",
         "export-variant output", "synthesized body", "motion")


@pytest.mark.parametrize("kind", KINDS)
def test_nvidia_usd_validate_finds_no_failures(written, kind):
    failures, warnings, text = nvidia(written[kind])
    assert failures == 0, text[-3000:]
    assert warnings == 0, text[-3000:]


def test_validate_profile_nvidia_reports_both_rule_sets(written, tmp_path, capsys):
    assert main(["validate", str(written["animated asset"]), "--profile", "nvidia"]) == 0
    assert capsys.readouterr().out.strip().endswith("0 errors, 0 warnings")
    # A stale extent inside one variant: both rule sets see it, NVIDIA's names the variant.
    bad = tmp_path / "bad.usda"
    layer = Sdf.Layer.FindOrOpen(str(written["variant asset"]))
    copy = Sdf.Layer.CreateNew(str(bad))
    copy.TransferContent(layer)
    stage = Usd.Stage.Open(copy)
    root = stage.GetDefaultPrim()
    vset = root.GetVariantSets().GetVariantSet("bodyShape")
    vset.SetVariantSelection("fuller")
    with vset.GetVariantEditContext():
        UsdGeom.Boundable(stage.GetPrimAtPath(root.GetPath().AppendChild("Body"))).GetExtentAttr().Set([(0, 0, 0), (0.1, 0.1, 0.1)])
    vset.SetVariantSelection("original")
    copy.Save()
    assert main(["validate", str(bad), "--profile", "nvidia"]) == 1
    out = capsys.readouterr().out
    ours = [line for line in out.splitlines() if "(extent_bounds_points)" in line]
    theirs = [line for line in out.splitlines() if "(nvidia:ExtentsChecker)" in line]
    assert ours and theirs, out
    assert any("bodyShape=fuller" in line and "/Body" in line for line in theirs), theirs
    assert "UsdAsciiPerformanceChecker" in out  # a .usda with large arrays: the package wants crate files
    failures, _, _ = nvidia(bad)
    assert failures >= 2
    # --json reports both rule sets in one findings list.
    import json

    assert main(["validate", str(bad), "--profile", "nvidia", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "usdbody.validate/1" and doc["profile"] == "nvidia" and not doc["passed"]
    rules = {f["rule"] for f in doc["findings"]}
    assert "extent_bounds_points" in rules and "nvidia:ExtentsChecker" in rules, rules
    assert any(f["variant"] == "bodyShape=fuller" for f in doc["findings"] if f["rule"] == "nvidia:ExtentsChecker")
    assert doc["errors"] == sum(f["severity"] == "error" for f in doc["findings"])


def test_profile_without_the_package_is_a_usage_error(written, capsys, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_package(name, *args, **kwargs):
        if name.startswith("usd_validation_nvidia"):
            raise ImportError("No module named 'usd_validation_nvidia'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_package)
    from conftest import assert_cli_fails

    err = assert_cli_fails(["validate", str(written["template"]), "--profile", "nvidia"], None, capsys,
                           "usdbody[validate]")
    assert "usd-validation-nvidia" in err


def test_old_layouts_fail_the_rules_the_new_ones_pass(tmp_path, sample_template):
    """The checks can fail: the authoring this replaced (no subdivision scheme, mesh-box SkelRoot extent,
    untyped BlendShapes) is flagged by the same command."""
    from usdbody.usdio import skel as skel_io

    path = skel_io.write_template(sample_template, tmp_path / "old.usdc")
    layer = Sdf.Layer.FindOrOpen(str(path))
    stage = Usd.Stage.Open(layer)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Template/Body"))
    mesh.GetSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    UsdGeom.Boundable(stage.GetPrimAtPath("/Template")).GetExtentAttr().Set(mesh.GetExtentAttr().Get())
    stage.DefinePrim("/Template/Body/BlendShapes")
    layer.Save()
    failures, _, text = nvidia(path)
    for rule in ("NormalsExistChecker", "ExtentsChecker", "TypeChecker"):
        assert f"[{rule}]" in text, rule
    assert failures == 3


def test_model_reader_reads_the_old_layout_too(written, tmp_path):
    """Models written before the Xform root had the BodyShapeModel as defaultPrim, /Preview beside it."""
    from usdbody.usdio.model import read_model

    new = Sdf.Layer.FindOrOpen(str(written["model"]))
    assert new.defaultPrim == "BodyModel"
    old = Sdf.Layer.CreateNew(str(tmp_path / "old_model.usdc"))
    old.TransferContent(new)
    Sdf.CopySpec(new, "/BodyModel/Model", old, "/Model")
    Sdf.CopySpec(new, "/BodyModel/Preview", old, "/Preview")
    old.defaultPrim = "Model"
    del old.rootPrims["BodyModel"]
    old.Save()
    (tmp_path / "template.usdc").symlink_to(written["template"])  # the relative template path resolves
    a, tpath_a, sum_a = read_model(written["model"])
    b, tpath_b, sum_b = read_model(old.realPath)
    assert sum_a == sum_b and tpath_b.name == tpath_a.name
    for key, value in a.to_arrays().items():
        np.testing.assert_array_equal(np.asarray(b.to_arrays()[key]), np.asarray(value), err_msg=key)
    # Something else as defaultPrim is refused in one line.
    other = Sdf.Layer.CreateNew(str(tmp_path / "not_a_model.usda"))
    Sdf.CreatePrimInLayer(other, "/Thing").specifier = Sdf.SpecifierDef
    other.defaultPrim = "Thing"
    other.Save()
    from usdbody.errors import UsdFormatError

    with pytest.raises(UsdFormatError, match="no BodyShapeModel"):
        read_model(other.realPath)
