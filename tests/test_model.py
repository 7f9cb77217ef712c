"""The fitted model: calibration, regression against statsmodels, bit-exact asset round trip, schema, errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import SAMPLE, make_tiny_template
from usdbody.method.calibration import weighted_slope
from usdbody.cli import main
from usdbody.method.model import BodyShapeModel
from usdbody.types import BodySet
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io
from usdbody.usdio.model import read_model, write_model


def test_calibration_on_skewed_female_sample(female_model):
    m = female_model
    fat, stature = m.measurements_["fat_percent"], m.measurements_["stature_cm"]
    _, before = weighted_slope(fat, stature, np.ones_like(fat))
    assert before < -0.5  # the sample really is skewed: tall-slim and short-heavy
    intercept, after = weighted_slope(fat, stature, m.weights_)
    assert abs(after) < 1e-9
    assert abs(m.weights_.mean() - 1.0) < 1e-12
    assert intercept == pytest.approx(stature.mean(), abs=1e-9)


def test_model_asset_round_trips_bit_for_bit(female_model, female_model_path, sample_template, tmp_path):
    again = write_model(female_model, sample_template, SAMPLE / "template.usda", tmp_path / "again.usdc")
    a, b = female_model.to_arrays(), read_model(again)[0].to_arrays()
    assert sorted(a) == sorted(b)
    for k in a:
        if isinstance(a[k], str):
            assert a[k] == b[k], k
        else:
            assert a[k].dtype.kind == b[k].dtype.kind and a[k].shape == b[k].shape, k
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k
    assert again.read_bytes() == female_model_path.read_bytes()  # deterministic writer
    assert main(["validate", str(female_model_path)]) == 0


def test_schema_is_applied_in_a_fresh_process(female_model_path):
    code = ("import usdbody, sys\nfrom pxr import Usd\n"
            f"s = Usd.Stage.Open({str(female_model_path)!r})\n"
            "p = s.GetDefaultPrim().GetChild('Model')\n"
            "print(s.GetDefaultPrim().GetTypeName(), p.IsA('BodyShapeModel'), p.GetTypeName(),"
            " len(p.GetAttribute('usdBody:parameterNames').Get()))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["Xform", "True", "BodyShapeModel", "3"]


def test_regression_statistics_match_statsmodels(sample_template, female_set):
    sm = pytest.importorskip("statsmodels.api")
    m = BodyShapeModel(calibration=("stature_cm~fat_percent=0",), calibration_bounds=(0.1, 10.0))
    m.fit(sample_template, female_set)
    assert m.weights_.min() >= 0.1 - 1e-12
    x = np.stack([m.measurements_[p] for p in m.parameter_names], 1)
    design = sm.add_constant(x)
    r = m.regression_
    for k in (0, 5, m.coefficients_.shape[1] - 1):
        ref = sm.WLS(m.coefficients_[:, k], design, weights=m.weights_).fit()
        np.testing.assert_allclose(r.coef[k], ref.params, rtol=1e-8, atol=1e-12 * np.abs(ref.params).max())
        np.testing.assert_allclose(r.se[k], ref.bse, rtol=1e-8)
        np.testing.assert_allclose(r.p_values[k], ref.pvalues, rtol=1e-8, atol=1e-300)
        assert r.f_ratio[k] == pytest.approx(ref.fvalue, rel=1e-8)
        assert r.f_p_value[k] == pytest.approx(ref.f_pvalue, rel=1e-8)
        assert r.r2[k] == pytest.approx(ref.rsquared, rel=1e-8)


def _fit_fails(argv, out, capsys, needle):
    assert main(["fit", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not out.exists()


def test_bad_fits_exit_2_and_write_nothing(tmp_path, capsys, sample_template, female_set):
    out = tmp_path / "m.usdc"
    ex = str(SAMPLE / "examples_female.usdc")
    tpl = str(SAMPLE / "template.usda")
    tiny = skel_io.write_template(make_tiny_template(), tmp_path / "tiny.usda")
    _fit_fails(["--template", str(tiny), "--examples", ex], out, capsys, "vertices")
    few = examples_io.write_examples(sample_template, BodySet(female_set.names[:4], female_set.sexes[:4],
                                                              female_set.points[:4]), tmp_path / "few.usdc")
    _fit_fails(["--template", tpl, "--examples", str(few)], out, capsys, "4 examples")
    same = examples_io.write_examples(sample_template, BodySet([f"b{i}" for i in range(8)], ["female"] * 8,
                                                               np.repeat(female_set.points[:1], 8, 0)),
                                      tmp_path / "same.usdc")
    _fit_fails(["--template", tpl, "--examples", str(same)], out, capsys, "variance")
    _fit_fails(["--template", tpl, "--examples", ex, "--params", "fat_percent", "shoe_size"], out, capsys, "shoe_size")
    _fit_fails(["--template", tpl, "--examples", ex, "--calibrate", "--bounds", "0.99", "1.01"], out, capsys, "calibrat")
    _fit_fails(["--template", tpl, "--examples", ex, "--calibrate", "height~fat_percent=0"], out, capsys, "height")
    _fit_fails(["--template", tpl, "--examples", ex, "--calibrate", "stature_cm~fat_percent=0",
                "--calibrate", "stature_cm~fat_percent=1"], out, capsys, "cannot satisfy")


def test_pca_on_sixty_examples_prints_components_and_round_trips(sample_template, female_set):
    from usdbody.method.bodyvector import decompose
    from usdbody.method.pca import GroupedPCA

    bv = decompose(sample_template, female_set.points)
    pca = GroupedPCA().fit(bv)
    print("\ncomponents per group (explained variance):")
    for g in pca.groups_:
        ratio = float(np.sum(pca.explained_variance_ratio_[g.name]))
        print(f"  {g.name:<15} {pca.n_components_[g.name]:3d}  {100 * ratio:6.2f} %")
        assert ratio >= 0.99 or pca.n_components_[g.name] == 25
    coeffs, residual = pca.transform(bv)
    back = pca.inverse_transform(coeffs, residual)
    for part in ("translations", "scales", "displacements"):
        assert np.abs(getattr(back, part) - getattr(bv, part)).max() < 1e-9


def test_variant_asset_has_the_api_in_a_fresh_process(female_model_path, tmp_path):
    out = tmp_path / "v.usda"
    assert main(["modify", str(female_model_path), str(SAMPLE / "examples_female.usdc"), "--body", "female_002",
                 "--variant", "a:fat_percent=30", "--out", str(out)]) == 0
    code = ("import usdbody\nfrom pxr import Usd\n"
            f"s = Usd.Stage.Open({str(out)!r})\np = s.GetDefaultPrim()\n"
            "print(p.HasAPI('BodyShapeAPI'), list(p.GetAttribute('usdBody:parameterNames').Get()))\n")
    out_text = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out_text.split(" ", 1)[0] == "True" and "fat_percent" in out_text
