"""`usdbody report`: exact CSV tables (the paper's Tables 1-2), the Markdown summary, figures and errors."""

from __future__ import annotations

import csv
import sys

import numpy as np
import pytest

from usdbody.cli import main

from conftest import SAMPLE, SHARED_MAKEHUMAN

N_SMALL = 12  # bodies of the fallback model when the sample assets are not built


def _inputs():
    """(template, bodies) from sample_assets/, or a small MakeHuman population when they are missing."""
    from usdbody.usdio import examples as examples_io
    from usdbody.usdio import skel as skel_io

    tpl, ex = SAMPLE / "template.usda", SAMPLE / "examples_female.usdc"
    if tpl.is_file() and ex.is_file():
        template = skel_io.read_template(tpl)
        return template, examples_io.read_examples(ex, template), tpl
    from usdbody.makehuman.source import MakeHumanSource, build_template
    from usdbody.makehuman.population import sample_population

    if not SHARED_MAKEHUMAN.is_dir():
        pytest.skip("neither sample_assets/ nor the MakeHuman data are available")
    source = MakeHumanSource(SHARED_MAKEHUMAN)
    template, _ = build_template(source)
    return template, sample_population(source, N_SMALL, "female", seed=5, template=template), None


@pytest.fixture(scope="session")
def models(tmp_path_factory):
    """{"cal": path, "plain": path} of two model assets: the paper's calibration, and none."""
    from usdbody.method.model import BodyShapeModel
    from usdbody.usdio import skel as skel_io
    from usdbody.usdio.model import write_model

    folder = tmp_path_factory.mktemp("report_models")
    template, bodies, tpl_path = _inputs()
    if tpl_path is None:
        tpl_path = skel_io.write_template(template, folder / "template.usda")
    out = {}
    from usdbody.method.calibration import CalibrationWarning

    # The paper's unbounded calibration gives a few negative weights on this sample, and says so.
    with pytest.warns(CalibrationWarning, match="weights below 0"):
        cal = BodyShapeModel(calibration=("stature_cm~fat_percent=0",)).fit(template, bodies)
    out["cal"] = write_model(cal, template, tpl_path, folder / "model.usdc")
    plain = BodyShapeModel(calibration=None, max_components=5).fit(template, bodies)
    out["plain"] = write_model(plain, template, tpl_path, folder / "plain.usdc", preview_shapes=False)
    return out


@pytest.fixture(scope="session")
def report(models, tmp_path_factory):
    """(model, report folder, stdout lines) of the calibrated model's report."""
    from usdbody.usdio.model import read_model

    out = tmp_path_factory.mktemp("report") / "rep"
    assert main(["report", str(models["cal"]), "--out", str(out)]) == 0
    return read_model(models["cal"])[0], out


def _read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def _bits(values) -> np.ndarray:
    """float64 values as their raw 64-bit patterns (exact comparison, -0.0 and NaN included)."""
    return np.asarray(values, dtype=np.float64).view(np.uint64)


def _floats(rows, col) -> np.ndarray:
    return np.array([float(r[col]) for r in rows])


def test_calibration_csv(report):
    model, out = report
    header, rows = _read_csv(out / "calibration.csv")
    params = list(model.parameter_names)
    assert header == ["name", *params, "weight"]  # the default constraint uses parameters only
    assert [r[0] for r in rows] == list(model.body_names_)
    for j, p in enumerate(params, start=1):
        assert np.array_equal(_bits(_floats(rows, j)), _bits(model.measurements_[p]))
    assert np.array_equal(_bits(_floats(rows, len(params) + 1)), _bits(model.weights_))
    assert np.array_equal(_bits(model.weights_), _bits(model.calibration_.weights))


def test_coefficients_csv(report):
    model, out = report
    header, rows = _read_csv(out / "coefficients.csv")
    pca = model.pca_
    expected = ["name"] + [f"{g.name}:{i}" for g in pca.groups_ for i in range(pca.n_components_[g.name])]
    assert header == expected
    assert [r[0] for r in rows] == list(model.body_names_)
    values = np.array([[float(v) for v in r[1:]] for r in rows])
    assert values.shape == model.coefficients_.shape
    assert np.array_equal(_bits(values), _bits(model.coefficients_))


def test_regression_csv(report):
    model, out = report
    header, rows = _read_csv(out / "regression.csv")
    r = model.regression_
    expected = ["group", "component", "n", "r2", "f_ratio", "f_p_value", "intercept", "intercept_se"]
    for p in r.param_names:
        expected += [p, f"{p}_se", f"{p}_t", f"{p}_p"]
    assert header == expected
    assert len(rows) == sum(model.pca_.n_components_.values()) == r.n_responses
    assert [f"{row[0]}:{row[1]}" for row in rows] == list(r.response_names)
    assert all(int(row[2]) == r.n for row in rows)
    col = {h: i for i, h in enumerate(header)}
    for name, arr in (("r2", r.r2), ("f_ratio", r.f_ratio), ("f_p_value", r.f_p_value),
                      ("intercept", r.coef[:, 0]), ("intercept_se", r.se[:, 0])):
        assert np.array_equal(_bits(_floats(rows, col[name])), _bits(arr)), name
    for j, p in enumerate(r.param_names, start=1):
        for suffix, arr in (("", r.coef), ("_se", r.se), ("_t", r.t), ("_p", r.p_values)):
            assert np.array_equal(_bits(_floats(rows, col[p + suffix])), _bits(arr[:, j])), p + suffix


def test_markdown_mentions_every_file_and_pngs_decode(report):
    from PIL import Image

    model, out = report
    md = (out / "report.md").read_text()
    files = sorted(p.name for p in out.iterdir() if p.name != "report.md")
    expected_pngs = [f"fig_component_{p}.png" for p in model.parameter_names] + ["fig_calibration.png"]
    assert sorted(f for f in files if f.endswith(".png")) == sorted(expected_pngs)
    for name in files:
        assert f"]({name})" in md, name  # linked (CSV) or embedded (PNG)
    for name in expected_pngs:
        with Image.open(out / name) as im:
            assert im.format == "PNG" and im.size[0] > 400 and im.size[1] > 300
    assert f"**{len(model.body_names_)} bodies**" in md
    for p in model.parameters_:
        assert f"`{p.name}` | {p.unit} |" in md
    for g in model.pca_.groups_:
        assert f"| `{g.name}` |" in md
    cal = model.calibration_
    assert f"**{cal.n_negative} negative**" in md
    assert f"{cal.coefficients_before[0][1]:.6g}" in md
    assert "skipped" not in md
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left


def test_significant_tables_are_sorted_and_complete(report):
    from usdbody.render.report import SKELETON_KINDS, significant_terms

    model, out = report
    r = model.regression_
    kind = {g.name: g.component for g in model.pca_.groups_}
    skeleton = np.array([kind[n.rpartition(":")[0]] in SKELETON_KINDS for n in r.response_names])
    for kinds, rows_mask in ((SKELETON_KINDS, skeleton), (("displacements",), ~skeleton)):
        recs, n_all = significant_terms(model, kinds, top=1000)
        assert n_all == int(np.sum(r.p_values[rows_mask, 1:] < 0.05)) == len(recs)
        ps = [d["p"] for d in recs]
        assert ps == sorted(ps) and all(p < 0.05 for p in ps)
        for d in recs[:3]:
            i, j = r.response_names.index(d["response"]), r.param_names.index(d["parameter"]) + 1
            assert d["coef"] == r.coef[i, j] and d["se"] == r.se[i, j] and d["f"] == r.t[i, j] ** 2
    md = (out / "report.md").read_text()
    top = significant_terms(model, SKELETON_KINDS)[0][0]
    assert f"| `{top['response']}` | `{top['parameter']}` | {top['coef']:.6g} |" in md


def test_component_plot_geometry(report):
    """The plotted line is the model's E along one parameter and each point's offset is its residual."""
    from usdbody.render.plots import partial_effect, strongest_component

    model, _ = report
    r = model.regression_
    x_all = np.stack([model.measurements_[p] for p in r.param_names], axis=1)
    for j, p in enumerate(r.param_names):
        i = strongest_component(model, p)
        assert r.t[i, j + 1] ** 2 == np.max(r.t[:, j + 1] ** 2)
        d = partial_effect(model, p, i)
        model_residual = model.coefficients_[:, i] - r.predict(x_all)[:, i]
        np.testing.assert_allclose(d["y"] - (d["intercept"] + d["slope"] * d["x"]), model_residual,
                                   atol=1e-12 * np.abs(model.coefficients_[:, i]).max())
        np.testing.assert_allclose(d["residual"], model_residual, atol=1e-12 * np.abs(model.coefficients_[:, i]).max())
        assert d["slope"] == r.coef[i, j + 1]
        # at the weighted mean parameters the line gives the model's prediction there
        np.testing.assert_allclose(d["intercept"] + d["slope"] * r.x_mean[j], r.predict(r.x_mean)[i], rtol=1e-12,
                                   atol=1e-12)


def test_rerun_is_byte_identical(report, models, tmp_path):
    _, out = report
    again = tmp_path / "again"
    assert main(["report", str(models["cal"]), "--out", str(again)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(p.name for p in again.iterdir())
    for name in names:
        assert (out / name).read_bytes() == (again / name).read_bytes(), name


def test_without_matplotlib(models, tmp_path, monkeypatch, capsys):
    from usdbody.usdio.model import read_model

    model = read_model(models["cal"])[0]
    for mod in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` now raises ImportError
    out = tmp_path / "rep"
    assert main(["report", str(models["cal"]), "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    person = ["person_regression.csv"] if model.person_ is not None else []
    assert sorted(p.name for p in out.iterdir()) == sorted(["calibration.csv", "coefficients.csv", "regression.csv",
                                                            "report.md", *person])
    md = (out / "report.md").read_text()
    assert "No figures were drawn." in md
    figs = [f"fig_component_{p}.png" for p in model.parameter_names] + ["fig_calibration.png"]
    assert f"- skipped {', '.join(f'`{n}`' for n in figs)}: matplotlib is not installed" in md
    assert f"skipped {', '.join(figs)}: matplotlib is not installed" in stdout
    assert "usdbody[plots]" in md


def test_uncalibrated_model(models, tmp_path):
    from usdbody.usdio.model import read_model

    model = read_model(models["plain"])[0]
    out = tmp_path / "rep"
    assert main(["report", str(models["plain"]), "--out", str(out)]) == 0
    header, rows = _read_csv(out / "calibration.csv")
    assert header == ["name", *model.parameter_names, "weight"]
    assert all(row[-1] == "1.0" for row in rows)
    md = (out / "report.md").read_text()
    assert "No calibration: every body has weight 1" in md
    assert "- skipped `fig_calibration.png`: the model has no calibration" in md
    assert not (out / "fig_calibration.png").exists()
    _, reg = _read_csv(out / "regression.csv")
    assert len(reg) == sum(model.pca_.n_components_.values())


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("usdbody report: error:"), err
    for n in needles:
        assert n in err, err


def test_missing_model(tmp_path, capsys):
    missing = tmp_path / "nope.usdc"
    assert main(["report", str(missing), "--out", str(tmp_path / "rep")]) == 2
    _one_line_error(capsys, str(missing))
    assert not (tmp_path / "rep").exists()


def test_not_a_model(tmp_path, capsys):
    bogus = tmp_path / "bogus.usda"
    bogus.write_text("#usda 1.0\n\ndef Xform \"World\"\n{\n}\n")
    assert main(["report", str(bogus), "--out", str(tmp_path / "rep")]) == 2
    _one_line_error(capsys, str(bogus), "BodyShapeModel")
    garbage = tmp_path / "garbage.usdc"
    garbage.write_bytes(b"not usd at all")
    assert main(["report", str(garbage), "--out", str(tmp_path / "rep")]) == 2
    _one_line_error(capsys, str(garbage))


def test_out_is_a_file(models, tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("keep me")
    assert main(["report", str(models["cal"]), "--out", str(target)]) == 2
    _one_line_error(capsys, str(target), "not a folder")
    assert target.read_text() == "keep me"


def test_no_plots_option(models, tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(models["cal"]), "--out", str(out), "--no-plots"]) == 0
    assert not list(out.glob("*.png"))
    assert "(--no-plots)" in (out / "report.md").read_text()
    assert "(--no-plots)" in capsys.readouterr().out


def test_a_second_report_removes_the_first_reports_stale_figures(models, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "rep"
    assert main(["report", str(models["cal"]), "--out", str(out)]) == 0
    assert (out / "fig_calibration.png").is_file()
    assert main(["report", str(models["plain"]), "--out", str(out)]) == 0
    assert not (out / "fig_calibration.png").exists()
    md = (out / "report.md").read_text()
    assert all(p.name in md for p in out.glob("fig_*.png"))
