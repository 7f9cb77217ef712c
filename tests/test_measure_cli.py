"""`usdbody measure`: every kind of input, JSON shape, and errors with exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import SAMPLE, make_tiny_template
from usdbody.method.anthropometry import MEASUREMENT_FIELDS, measure
from usdbody.cli import main
from usdbody.meshfiles import write_obj
from usdbody.types import BodySet
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io

KEYS = ["name", "sex", "variant", *MEASUREMENT_FIELDS]


def _json(capsys, argv):
    assert main(["measure", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)["bodies"]


def test_correspondence_set_json_matches_the_library(capsys, sample_template, female_set):
    rows = _json(capsys, [str(SAMPLE / "examples_female.usdc")])
    assert len(rows) == 60 and all(list(r) == KEYS for r in rows)
    ref = measure(female_set.points, sample_template.face_vertex_counts, sample_template.face_vertex_indices,
                  female_set.sexes)
    for f in MEASUREMENT_FIELDS:
        np.testing.assert_allclose([r[f] for r in rows], ref.column(f), rtol=0, atol=1e-9)
    one = _json(capsys, [str(SAMPLE / "examples_female.usdc"), "--body", "female_004"])
    assert one == [rows[4]]


def test_template_obj_and_variant_inputs(capsys, tmp_path, sample_template, female_set):
    t = _json(capsys, [str(SAMPLE / "template.usda"), "--sex", "male"])
    assert t[0]["sex"] == "male" and 150 < t[0]["stature_cm"] < 185
    obj = write_obj(tmp_path / "scan.obj", female_set.points[2], sample_template.face_vertex_counts,
                    sample_template.face_vertex_indices)
    o = _json(capsys, [str(obj), "--template", str(SAMPLE / "template.usda"), "--sex", "female"])
    assert o[0]["name"] == "scan"
    whole = _json(capsys, [str(SAMPLE / "examples_female.usdc"), "--body", female_set.names[2]])
    for f in MEASUREMENT_FIELDS:
        assert o[0][f] == pytest.approx(whole[0][f], abs=1e-5)
    assert main(["measure", str(SAMPLE / "examples_female.usdc"), "--body", "female_000"]) == 0
    table = capsys.readouterr().out
    assert "fat %" in table and "female_000" in table


def test_variants(capsys, tmp_path, female_model_path):
    out = tmp_path / "v.usda"
    assert main(["modify", str(female_model_path), str(SAMPLE / "examples_female.usdc"), "--body", "female_009",
                 "--variant", "heavy:fat_percent=33", "--out", str(out)]) == 0
    capsys.readouterr()
    rows = _json(capsys, [str(out), "--all-variants"])
    assert [r["variant"] for r in rows] == ["original", "heavy"]  # the order they were made
    assert rows[1]["fat_percent"] > rows[0]["fat_percent"]
    only = _json(capsys, [str(out), "--variant", "heavy"])
    assert only == [rows[1]]


def _fails(capsys, argv, needle):
    assert main(["measure", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_bad_bodies(capsys, tmp_path, sample_template):
    tiny = skel_io.write_template(make_tiny_template(), tmp_path / "tiny.usda")
    _fails(capsys, [str(SAMPLE / "examples_female.usdc"), "--template", str(tiny)], "vertices")
    flat = sample_template.points.copy()
    flat[:, 2] = 0.0  # every cross-section collapses to a segment: zero area
    set_path = examples_io.write_examples(sample_template, BodySet(["flat"], ["female"], flat[None]),
                                          tmp_path / "flat.usda")
    _fails(capsys, [str(set_path)], "flat")
    _fails(capsys, [str(SAMPLE / "template.usda")], "--sex")
    assert main(["measure", str(SAMPLE / "template.usda"), "--sex", "other"]) == 2
    assert "invalid choice: 'other'" in capsys.readouterr().err
    _fails(capsys, [str(SAMPLE / "examples_female.usdc"), "--body", "nobody"], "nobody")
    _fails(capsys, [str(tmp_path / "missing.usda")], "no such file")
    _fails(capsys, [str(SAMPLE / "template.usda"), "--sex", "female", "--all-variants"], "no variants")


def test_geom_bind_transform_is_honoured(capsys, tmp_path, sample_template):
    # The same body authored in centimetres with geomBindTransform scaling it back to metres.
    g = np.diag([0.01, 0.01, 0.01, 1.0])
    cm = sample_template.replace(points=sample_template.points * 100, geom_bind_transform=g, info={"sex": "female"})
    path = skel_io.write_template(cm, tmp_path / "cm.usda")
    a = _json(capsys, [str(path)])[0]
    b = _json(capsys, [str(SAMPLE / "template.usda"), "--sex", "female"])[0]
    for f in MEASUREMENT_FIELDS:
        assert a[f] == pytest.approx(b[f], abs=1e-4), f


def test_mesh_file_units_and_axis(capsys, tmp_path, sample_template):
    # The template as a Z-up OBJ in centimetres.
    p = sample_template.points
    z_up_cm = np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1) * 100
    obj = write_obj(tmp_path / "t_cm_z.obj", z_up_cm, sample_template.face_vertex_counts,
                    sample_template.face_vertex_indices)
    a = _json(capsys, [str(obj), "--template", str(SAMPLE / "template.usda"), "--sex", "female",
                       "--mesh-scale", "0.01", "--mesh-up", "z"])[0]
    b = _json(capsys, [str(SAMPLE / "template.usda"), "--sex", "female"])[0]
    for f in MEASUREMENT_FIELDS:
        assert a[f] == pytest.approx(b[f], abs=1e-4), f
    # Read as metres Y-up it lies along Z: refused, naming the option that fixes it (then the units).
    assert main(["measure", str(obj), "--template", str(SAMPLE / "template.usda"), "--sex", "female"]) == 2
    assert "the body lies along Z: pass --mesh-up z" in capsys.readouterr().err
    assert main(["measure", str(obj), "--template", str(SAMPLE / "template.usda"), "--sex", "female",
                 "--mesh-up", "z"]) == 2
    assert "looks like centimetres: pass --mesh-scale 0.01" in capsys.readouterr().err
