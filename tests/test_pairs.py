"""The change of shape learned within people (fit --pairs), against closed forms and statsmodels."""

from __future__ import annotations

import json

import numpy as np
import pytest
import statsmodels.api as sm

from conftest import SAMPLE
from usdbody.cli import main
from usdbody.method.model import BodyShapeModel
from usdbody.method.pairs import cross_validate_pairs, fit_first_difference, fit_pair_terms, pair_basis
from usdbody.types import BodySet
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io

N = 20


def planted(n=40, K=7, p=3, k=1, seed=0, noise=0.0):
    """People's first states, a within-person change Δc = (B + H z) Δx (+ noise), and what made it."""
    rng = np.random.default_rng(seed)
    linear = rng.normal(size=(p + 1, K))
    directions = rng.normal(size=(k, K))
    x_a = rng.normal(size=(n, p)) * [5.0, 0.05, 10.0] + [20.0, 1.2, 170.0]
    c_a = rng.normal(size=(n, K))
    dx = rng.normal(size=(n, p)) * [6.0, 0.05, 8.0]
    z = (c_a - linear[0] - x_a @ linear[1:]) @ directions.T
    b, h = rng.normal(size=(K, p)), rng.normal(size=(K, p, k))
    slopes = b[None] + np.einsum("rpk,nk->nrp", h, z)  # (n, K, p)
    dc = np.einsum("nrp,np->nr", slopes, dx) + noise * rng.normal(size=(n, K))
    return dict(x_a=x_a, c_a=c_a, dx=dx, dc=dc, z=z, b=b, h=h, linear=linear, directions=directions)


def test_first_difference_recovers_a_planted_change_exactly():
    d = planted()
    # every direction learned: the coordinates are the changes themselves
    terms = fit_pair_terms(d["dx"], d["dc"], d["z"], np.eye(3), np.eye(3), np.zeros((7, 3)), d["linear"],
                           d["directions"], ("a", "b", "c"), [f"r{i}" for i in range(7)])
    # the person's own slopes, and so their change, are the planted ones
    for i in (0, 13, 39):
        z_i = terms.identity(d["c_a"][i], d["x_a"][i])
        assert np.allclose(z_i, d["z"][i], rtol=1e-12, atol=1e-12)
        assert np.allclose(terms.slopes_for(z_i), d["b"] + d["h"] @ d["z"][i], rtol=1e-9, atol=1e-9)
        assert np.allclose(terms.delta(d["c_a"][i], d["x_a"][i], d["x_a"][i] + d["dx"][i]), d["dc"][i], atol=1e-9)
        assert np.array_equal(terms.delta(d["c_a"][i], d["x_a"][i], d["x_a"][i]), np.zeros(7))
    # a second implementation: numpy's lstsq on the design built by hand, no intercept
    design = np.column_stack([d["dx"], np.einsum("np,nk->npk", d["dx"], d["z"]).reshape(40, -1)])
    ref = np.linalg.lstsq(design, d["dc"], rcond=None)[0]
    assert np.allclose(terms.fit.slopes, ref.T, rtol=1e-9, atol=1e-12)
    assert np.allclose(terms.fit.intercepts, 0.0)


def test_the_part_of_a_change_the_pairs_do_not_span_keeps_the_base_slopes():
    rng = np.random.default_rng(1)
    n, K = 40, 7
    x_ex = rng.normal(size=(60, 3)) * [5.0, 0.05, 10.0]
    # weight-change pairs: fat and hip/waist move together, stature hardly
    w = rng.normal(size=n)
    dx = np.column_stack([6.0 * w, -0.04 * w + 0.004 * rng.normal(size=n), 0.3 * rng.normal(size=n)])
    basis, back, spread = pair_basis(dx, x_ex, ("fat", "hw", "stature"))
    # a second implementation: the SVD of the standardised changes
    sd = x_ex.std(axis=0)
    _, sv, vt = np.linalg.svd(dx / sd, full_matrices=False)
    assert np.allclose(spread, sv / np.sqrt(n), rtol=1e-9)
    assert basis.shape == (3, 1) and spread[1] < 0.5 <= spread[0]
    proj = sd[:, None] * np.outer(vt[0], vt[0]) / sd[None, :]  # Δx -> its spanned part
    assert np.allclose(basis @ back, proj.T, atol=1e-12)
    own, base = rng.normal(size=(K, 3)), rng.normal(size=(K, 3))
    dc = dx @ (own @ proj + base @ (np.eye(3) - proj)).T
    terms = fit_pair_terms(dx, dc, np.zeros((n, 0)), basis, back, base, np.zeros((4, K)), np.zeros((0, K)),
                           ("fat", "hw", "stature"), [f"r{i}" for i in range(K)])
    assert terms.fit.param_names[0].startswith("dir0 = ")
    assert np.allclose(terms.slopes_for(np.zeros(0)), own @ proj + base @ (np.eye(3) - proj), atol=1e-9)
    alone = np.array([0.0, 0.0, 5.0])  # stature alone: mostly the base slopes
    assert np.allclose(terms.delta(np.zeros(K), np.zeros(3), alone), (own @ proj + base @ (np.eye(3) - proj)) @ alone)
    from usdbody.errors import ParameterError

    with pytest.raises(ParameterError, match="too little"):
        pair_basis(dx * 0.01, x_ex, ("fat", "hw", "stature"))


def test_first_difference_statistics_match_statsmodels_ols_without_constant():
    d = planted(noise=0.3, k=0)
    fit = fit_first_difference(d["dx"], d["dc"], ("a", "b", "c"), [f"r{i}" for i in range(7)])
    for j in (0, 4, 6):
        ref = sm.OLS(d["dc"][:, j], d["dx"]).fit()  # no constant: uncentred R², F on (p, n - p)
        assert np.allclose(fit.coef[j, 1:], ref.params, rtol=1e-9)
        assert np.allclose(fit.se[j, 1:], ref.bse, rtol=1e-9)
        assert np.allclose(fit.t[j, 1:], ref.tvalues, rtol=1e-9)
        assert np.allclose(fit.p_values[j, 1:], ref.pvalues, rtol=1e-7, atol=1e-300)
        assert fit.f_ratio[j] == pytest.approx(ref.fvalue, rel=1e-9)
        assert fit.f_p_value[j] == pytest.approx(ref.f_pvalue, rel=1e-7, abs=1e-300)
        assert fit.r2[j] == pytest.approx(ref.rsquared, rel=1e-9)
        assert fit.df_resid == ref.df_resid
    assert np.isnan(fit.se[:, 0]).all() and np.all(fit.coef[:, 0] == 0)


def test_cross_validation_over_people_refits_by_hand_and_prefers_the_true_change():
    d = planted(n=30, k=1, noise=0.05)
    metric = np.eye(7)
    wrong = d["dx"] @ d["b"].T * 0.5  # a cross-sectional change of half the true size
    cv = cross_validate_pairs(d["dx"], d["dc"], d["z"], wrong, np.eye(3), np.eye(3), np.zeros((7, 3)), metric, (0, 1),
                              folds=5)
    err = np.zeros(30)
    for f in range(5):
        test = np.arange(30) % 5 == f
        beta = np.linalg.lstsq(d["dx"][~test], d["dc"][~test], rcond=None)[0]
        err[test] = np.sum((d["dx"][test] @ beta - d["dc"][test]) ** 2, axis=1)
    assert cv.rms_m[0] == pytest.approx(np.sqrt(err.mean()), rel=1e-9)
    assert cv.cross_sectional_rms_m == pytest.approx(np.sqrt(np.mean(np.sum((wrong - d["dc"]) ** 2, axis=1))))
    assert cv.best == 1  # the planted change follows the person


@pytest.fixture(scope="module")
def bodies():
    template = skel_io.read_template(SAMPLE / "template.usda")
    all_ = examples_io.read_examples(SAMPLE / "examples_female.usdc", template)
    return template, BodySet(all_.names[:N], all_.sexes[:N], all_.points[:N], all_.provenance[:N])


def test_model_learns_a_planted_change_from_pair_bodies_and_round_trips(bodies):
    template, sub = bodies
    model = BodyShapeModel(ranks=(0,), folds=4).fit(template, sub)
    rng = np.random.default_rng(5)
    K = model.coefficients_.shape[1]
    x_a = np.stack([model.measurements_[p] for p in model.parameter_names], axis=1)
    dx = rng.normal(size=x_a.shape) * [8.0, 0.08, 12.0]  # every direction spanned
    s_true = rng.normal(size=(K, 3)) * 0.01
    c_a, r_a = zip(*(model.encode(template, p) for p in sub.points))
    b_points = np.array([model.decode(template, c + s_true @ d, r).points for c, r, d in zip(c_a, r_a, dx)])
    model.fit_pairs(template, sub.points, b_points, x_a, x_a + dx, ranks=(0,), folds=4)
    assert model.change_ == "pairs" and model.pairs_.basis.shape == (3, 3)
    # A planted coefficient change reaches the bodies' re-measured coefficients through a fixed linear
    # map P (points -> body vector is a projection); the change within people is exactly P s_true.
    expected = np.stack([model.encode(template, model.decode(template, c_a[0] + s_true[:, j], r_a[0]).points)[0]
                         - c_a[0] for j in range(3)], axis=1)
    assert np.abs(expected - s_true).max() > 1e-4  # (so the check below is not the trivial one)
    assert np.allclose(model.pairs_.slopes_for(np.zeros(0)), expected, rtol=1e-6, atol=1e-9)
    assert np.allclose(model.delta(c_a[3], x_a[3], x_a[3] + 1.0), expected @ np.ones(3), rtol=1e-6, atol=1e-9)
    back = BodyShapeModel.from_arrays(model.to_arrays())
    assert back.change_ == "pairs" and back.pair_selection_.n_pairs == N
    assert np.array_equal(back.delta(c_a[3], x_a[3], x_a[3] + 1.0), model.delta(c_a[3], x_a[3], x_a[3] + 1.0))
    assert np.array_equal(back.pairs_.fit.p_values, model.pairs_.fit.p_values, equal_nan=True)
    # refitting without pairs forgets them
    model.fit(template, sub)
    assert model.change_ == "cross-sectional" and model.pairs_ is None


def _pair_sets(template, sub, tmp_path):
    """A: the bodies; B: each made heavier by a linear model, by different amounts (real modified bodies)."""
    from usdbody.method.bodyvector import rig_body
    from usdbody.method.modifier import BodyModifier

    lin = BodyShapeModel(method="linear").fit(template, sub)
    heavy = []
    for i, pts in enumerate(sub.points):
        mod = BodyModifier(lin, template, rig_body(template, pts, name="p").replace(info={"sex": "female"}), "female")
        step = np.array([2.0 + 0.6 * i, 0.04 * np.sin(i), 0.0])
        heavy.append(mod.shape_for(mod.source + step).points)
    a, b = tmp_path / "a.usdc", tmp_path / "b.usdc"
    examples_io.write_examples(template, sub, a)
    examples_io.write_examples(template, BodySet(sub.names, sub.sexes, np.array(heavy)), b)
    return a, b


def test_fit_pairs_cli_reports_and_modify_keeps_identity(bodies, tmp_path, capsys):
    from usdbody.method.bodyvector import rig_body
    from usdbody.method.modifier import BodyModifier
    from usdbody.usdio.model import read_model

    template, sub = bodies
    a, b = _pair_sets(template, sub, tmp_path)
    out = tmp_path / "m.usdc"
    capsys.readouterr()
    assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples", str(a), "--pairs", str(a), str(b),
                 "--ranks", "0", "--folds", "4", "--out", str(out), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)["pairs"]
    assert rec["n_pairs"] == N and len(rec["directions"]) == sum(v >= 0.5 for v in rec["spread"]) >= 1
    assert rec["spread"][-1] < 0.5  # stature did not change: its direction is the examples'

    assert rec["change"] == "pairs"
    assert rec["cross_validation"]["pairs"][0]["rms_mm"] < rec["cross_validation"]["cross_sectional_rms_mm"]
    model = read_model(out)[0]
    assert model.change_ == "pairs"
    rigged = rig_body(template, sub.points[2], name="p").replace(info={"sex": "female"})
    mod = BodyModifier(model, template, rigged, "female")
    same = mod.variant("same", mod.source)
    assert np.abs(same.shape.points - sub.points[2]).max() < 1e-6
    exact = mod.variant("heavy", mod.source + np.array([5.0, 0.0, 0.0]), exact=True)
    assert np.all(np.abs(exact.measured - exact.target) <= mod.tolerances(exact.target))

    # The report carries the pairs' terms: every coefficient and p-value of the stored fit.
    import csv

    rep = tmp_path / "report"
    assert main(["report", str(out), "--no-plots", "--out", str(rep)]) == 0
    text = (rep / "report.md").read_text()
    assert "## The change learned from pairs" in text and "pairs_regression.csv" in text
    rows = list(csv.reader((rep / "pairs_regression.csv").open()))
    fit = model.pairs_.fit
    assert len(rows) == 1 + len(fit.response_names)
    first = fit.param_names[0]
    col, pcol = rows[0].index(first), rows[0].index(f"{first}_p")
    assert np.allclose([float(r[col]) for r in rows[1:]], fit.coef[:, 1], rtol=1e-12, atol=0)
    assert np.allclose([float(r[pcol]) for r in rows[1:]], fit.p_values[:, 1], rtol=1e-12, atol=0)


def test_mismatched_or_misused_pairs_are_refused_in_one_line(bodies, tmp_path, capsys):
    template, sub = bodies
    a, b = tmp_path / "a.usdc", tmp_path / "b.usdc"
    examples_io.write_examples(template, BodySet(sub.names[:6], sub.sexes[:6], sub.points[:6]), a)
    renamed = tuple(sub.names[:5]) + ("stranger",)
    examples_io.write_examples(template, BodySet(renamed, sub.sexes[:6], sub.points[:6]), b)
    out = tmp_path / "m.usdc"
    base = ["fit", "--template", str(SAMPLE / "template.usda"), "--examples", str(SAMPLE / "examples_female.usdc")]
    capsys.readouterr()
    assert main([*base, "--pairs", str(a), str(b), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(b) in err and sub.names[5] in err
    assert main([*base, "--pairs", str(b), str(a), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(a) in err and "stranger" in err
    assert main([*base, "--method", "linear", "--pairs", str(a), str(a), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--method person" in err
    assert not out.exists()


def test_population_twins_are_heldback_checks_pairs_and_refuse_bad_usage(tmp_path, capsys):
    from usdbody.makehuman.population import body_from_provenance, sample_population
    from usdbody.makehuman.source import MakeHumanSource

    a, b = tmp_path / "a.usdc", tmp_path / "b.usdc"
    args = ["population", "--source", str(SAMPLE / "makehuman"), "--count", "3", "--sex", "male", "--seed", "5",
            "--skew", "0", "--template", str(SAMPLE / "template.usda"), "--twins", "0.1:0.3", "0.7:0.9"]
    assert main([*args, "--out", str(a), str(b)]) == 0
    template = skel_io.read_template(SAMPLE / "template.usda")
    sa, sb = (examples_io.read_examples(p, template) for p in (a, b))
    assert sa.names == sb.names
    # as tools/heldback_check.py's pairs() builds them
    source = MakeHumanSource(SAMPLE / "makehuman")
    people = sample_population(source, 3, "male", 5, skew=0.0, template=template)
    rng = np.random.default_rng(5)
    for i, prov in enumerate(people.provenance):
        lo, hi = rng.uniform(0.1, 0.3), rng.uniform(0.7, 0.9)
        assert np.allclose(sa.points[i], body_from_provenance(source, prov, weight=lo), atol=1e-6)
        assert np.allclose(sb.points[i], body_from_provenance(source, prov, weight=hi), atol=1e-6)
    capsys.readouterr()
    for bad in (["--out", str(tmp_path / "c.usdc")], ["--out", str(a), str(a)], ["--twins", "0.9:0.1", "1", "--out",
                                                                                   str(a), str(b)]):
        assert main([*(args if bad[0] != "--twins" else args[:-3]), *bad]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "c.usdc").exists()
