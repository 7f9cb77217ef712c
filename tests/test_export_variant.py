"""export-variant: outputs independent of where the files live, inputs never overwritten, one-line errors."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
from pxr import Sdf, Usd

from conftest import make_tiny_template
from test_animate import _variant_asset
from test_motion import rig_motion
from usdbody.cli import main
from usdbody.usdio import skel as skel_io
from usdbody.usdio.bodies import read_variant
from usdbody.usdio.motion_io import bind_motion_stage
from usdbody.usdio.stage import save_stage
from usdbody.usdio.variants import export_variant


# Asset-valued attributes the test adds to the variant asset, and the files they name (relative to it).
ASSETS = {"userProperties:scan": "scan.usda", "userProperties:textures": ["./tex/a.png", "tex/b.png"]}
IN_VARIANT = {"userProperties:tallSheet": "./sheets/tall.txt"}  # authored inside variant tall


def _add_assets(path, values, variant=None):
    layer = Sdf.Layer.FindOrOpen(str(path))
    spec = layer.GetPrimAtPath(layer.defaultPrim)
    if variant:
        spec = spec.variantSets["bodyShape"].variants[variant].primSpec
    for name, value in values.items():
        many = isinstance(value, list)
        attr = Sdf.AttributeSpec(spec, name, Sdf.ValueTypeNames.AssetArray if many else Sdf.ValueTypeNames.Asset)
        attr.default = Sdf.AssetPathArray(value) if many else Sdf.AssetPath(value)
    assert layer.Save()


def _asset_values(path, names):
    stage = Usd.Stage.Open(str(path))
    prim = stage.GetDefaultPrim()
    out = []
    for name in names:
        v = prim.GetAttribute(name).Get()
        out += [v] if isinstance(v, Sdf.AssetPath) else list(v)
    return out


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A folder as `modify` and `animate` leave it, with files beside the variant asset that it names."""
    d = tmp_path_factory.mktemp("export") / "person"
    d.mkdir()
    t = make_tiny_template()
    skel_io.write_template(t, d / "model.usda")  # stands in for the fitted model the asset points at
    for rel in ("scan.usda", "tex/a.png", "tex/b.png", "sheets/tall.txt"):
        (d / rel).parent.mkdir(exist_ok=True)
        (d / rel).write_text("#usda 1.0\n" if rel.endswith(".usda") else rel)
    _variant_asset(t, d / "shapes.usda", {"tall": 1.2, "wide": [1.15, 0.95, 1.1]}, model_asset="model.usda")
    _add_assets(d / "shapes.usda", ASSETS)
    _add_assets(d / "shapes.usda", IN_VARIANT, variant="tall")
    save_stage(bind_motion_stage(t.rig, rig_motion(t.rig, 6), np.arange(6.0), name="Clip"), d / "clip.usda")
    assert main(["animate", str(d / "shapes.usda"), "--animation", str(d / "clip.usda"),
                 "--out", str(d / "walk.usda")]) == 0
    return d


@pytest.mark.parametrize("source", ["shapes.usda", "walk.usda"])
def test_same_export_from_two_copies_is_byte_identical(folder, tmp_path, source, capsys):
    outs = []
    for copy in ("a", "b"):
        d = tmp_path / copy / "person"
        shutil.copytree(folder, d)
        (d / "flat").mkdir()
        out = d / "flat" / "tall.usda"
        assert main(["export-variant", str(d / source), "--variant", "tall", "--out", str(out)]) == 0
        values = _asset_values(out, list(ASSETS) + list(IN_VARIANT))
        assert [v.authoredPath for v in values] == ["../scan.usda", "../tex/a.png", "../tex/b.png",
                                                    "../sheets/tall.txt"]  # relative to the output's folder
        for v, rel in zip(values, ("scan.usda", "tex/a.png", "tex/b.png", "sheets/tall.txt")):
            assert v.resolvedPath and os.path.samefile(v.resolvedPath, d / rel)  # this copy's files
        outs.append(out)
    capsys.readouterr()
    text = outs[0].read_text()
    assert str(tmp_path) not in text and "@/" not in text
    assert outs[0].read_bytes() == outs[1].read_bytes()


def test_output_beside_the_source_and_absolute_source_paths(folder, tmp_path):
    d = tmp_path / "person"
    shutil.copytree(folder, d)
    out = export_variant(d / "walk.usda", "wide", d / "wide.usda")
    values = _asset_values(out, ASSETS)
    assert [v.authoredPath for v in values] == ["./scan.usda", "./tex/a.png", "./tex/b.png"]
    assert all(os.path.samefile(v.resolvedPath, d / v.authoredPath) for v in values)
    # A path the source authors as absolute is the user's choice: it stays absolute.
    absolute = str((d / "tex" / "a.png").resolve())
    _variant_asset(make_tiny_template(), d / "abs.usda", {"tall": 1.2})
    _add_assets(d / "abs.usda", {"userProperties:scan": absolute, "userProperties:rel": "scan.usda"})
    values = _asset_values(export_variant(d / "abs.usda", "tall", tmp_path / "abs_flat.usda"),
                           ["userProperties:scan", "userProperties:rel"])
    assert [v.authoredPath for v in values] == [absolute, "./" + os.path.relpath(d / "scan.usda", tmp_path)]


def test_source_layer_is_not_edited_and_result_matches_the_variant(folder, tmp_path):
    src = folder / "walk.usda"
    layer = Sdf.Layer.FindOrOpen(str(src))
    out = export_variant(src, "wide", tmp_path / "wide.usda")
    assert not layer.dirty  # the variant was chosen in the session layer, not in the open source layer
    stage = Usd.Stage.Open(str(src))
    assert stage.GetDefaultPrim().GetVariantSets().GetVariantSet("bodyShape").GetVariantSelection() == "original"
    body = read_variant(stage, stage.GetDefaultPrim(), "wide")
    back = skel_io.read_template(out)
    np.testing.assert_allclose(back.points, body.points, atol=1e-6)
    assert "variantSet" not in out.read_text()


def test_bad_input_exits_2_with_one_line_and_writes_nothing(folder, tmp_path, capsys):
    d = tmp_path / "person"
    shutil.copytree(folder, d)
    t = make_tiny_template()
    _variant_asset(t, d / "other_set.usda", {"tall": 1.2}, variant_set="shape")
    link = d / "link.usda"
    os.symlink(d / "shapes.usda", link)
    before = {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()}
    s = str(d / "shapes.usda")
    cases = [
        (["export-variant", s, "--variant", "tall", "--out", s], "must differ"),
        (["export-variant", s, "--variant", "tall", "--out", str(d / "flat" / ".." / "shapes.usda")], "must differ"),
        (["export-variant", s, "--variant", "tall", "--out", str(link)], "must differ"),
        (["export-variant", str(d / "walk.usda"), "--variant", "tall", "--out", str(d / "walk.usda")], "must differ"),
        (["export-variant", str(d / "other_set.usda"), "--variant", "tall", "--out", str(d / "x.usda")],
         "has no variant set 'bodyShape' (its variant sets: shape; pick one with --variant-set)"),
        (["export-variant", s, "--variant", "tall", "--variant-set", "nope", "--out", str(d / "x.usda")],
         "has no variant set 'nope' (its variant sets: bodyShape"),
        (["export-variant", str(d / "model.usda"), "--variant", "tall", "--out", str(d / "x.usda")],
         "it is already a plain asset"),
        (["export-variant", s, "--variant", "nope", "--out", str(d / "x.usda")], "no variant 'nope'"),
    ]
    (d / "flat").mkdir()
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, (argv, err)
        assert {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()} == before, argv
        assert link.is_symlink()
    # The right variant set works.
    out = d / "x.usda"
    assert main(["export-variant", str(d / "other_set.usda"), "--variant", "tall", "--variant-set", "shape",
                 "--out", str(out)]) == 0
    assert not Usd.Stage.Open(str(out)).GetDefaultPrim().GetVariantSets().GetNames()
