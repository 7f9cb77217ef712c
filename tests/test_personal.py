"""The person-dependent model, its selection by cross-validation and `usdbody evaluate`, against independent recomputations."""

from __future__ import annotations

import json

import numpy as np
import pytest
import statsmodels.api as sm

from conftest import SAMPLE
from usdbody.cli import main
from usdbody.method.model import BodyShapeModel, vertex_metric
from usdbody.method.personal import cross_validate, fit_person_terms
from usdbody.method.regression import fit_wls
from usdbody.types import BodySet
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io

N = 24


@pytest.fixture(scope="module")
def data():
    template = skel_io.read_template(SAMPLE / "template.usda")
    bodies = examples_io.read_examples(SAMPLE / "examples_female.usdc", template)
    sub = BodySet(bodies.names[:N], bodies.sexes[:N], bodies.points[:N], bodies.provenance[:N])
    model = BodyShapeModel(method="linear").fit(template, sub)
    x = np.stack([model.measurements_[p] for p in model.parameter_names], axis=1)
    return template, sub, model, x, vertex_metric(model, template)


def test_vertex_metric_measures_mean_squared_vertex_moves(data):
    template, _, model, _, metric = data
    rng = np.random.default_rng(0)
    dc = rng.normal(size=model.coefficients_.shape[1]) * 0.01
    zero = np.zeros_like(dc)
    moved = model.decode(template, dc).points - model.decode(template, zero).points
    assert np.sum((metric @ dc) ** 2) == pytest.approx(np.mean(np.sum(moved**2, axis=1)), rel=1e-9)


def test_interaction_statistics_match_statsmodels(data):
    _, _, model, x, metric = data
    c = model.coefficients_
    terms = fit_person_terms(x, c, np.ones(N), metric, 2, model.parameter_names, model.pca_.coefficient_names_)
    z = terms.identity(c, x)
    # Identity coordinates are standardised and uncorrelated with the parameters (they are residuals).
    assert np.allclose(np.mean(z**2, axis=0), 1.0)
    assert np.allclose(np.column_stack([np.ones(N), x]).T @ z, 0.0, atol=1e-8)
    xc = x - x.mean(axis=0)
    design = sm.add_constant(np.column_stack([xc, z, np.einsum("np,nk->npk", xc, z).reshape(N, -1)]))
    for j in (0, 3, 17):
        ref = sm.WLS(c[:, j], design, weights=np.ones(N)).fit()
        assert np.allclose(terms.fit.coef[j], ref.params, rtol=1e-6, atol=1e-12)
        assert np.allclose(terms.fit.se[j], ref.bse, rtol=1e-6)
        assert np.allclose(terms.fit.p_values[j], ref.pvalues, rtol=1e-5, atol=1e-12)
        assert terms.fit.f_ratio[j] == pytest.approx(ref.fvalue, rel=1e-6)


def test_person_dependent_delta(data):
    _, _, model, x, metric = data
    c = model.coefficients_
    terms = fit_person_terms(x, c, np.ones(N), metric, 2, model.parameter_names, model.pca_.coefficient_names_)
    dx = np.array([5.0, 0.0, 0.0])
    assert np.array_equal(terms.delta(c[0], x[0], x[0]), np.zeros(c.shape[1]))
    d0, d1 = terms.delta(c[0], x[0], x[0] + dx), terms.delta(c[1], x[1], x[1] + dx)
    assert not np.allclose(d0, d1)  # the change follows the person
    # ... and is linear in the parameter change, with the person's own slopes
    assert np.allclose(d0, terms.slopes_for(terms.identity(c[0], x[0])) @ dx)


def test_cross_validation_rank_zero_is_the_linear_models_kfold_error(data):
    _, _, model, x, metric = data
    c = model.coefficients_
    cv = cross_validate(x, c, np.ones(N), metric, ranks=(0,), folds=4)
    err = []
    for f in range(4):
        test = np.arange(N) % 4 == f
        fit = fit_wls(x[~test], c[~test])
        err.append(np.sum(((fit.predict(x[test]) - c[test]) @ metric.T) ** 2, axis=1))
    ref = np.sqrt(np.mean(np.concatenate(err)))
    assert cv.rms_m[0] == pytest.approx(ref, rel=1e-9)
    assert cv.paper_rms_m == pytest.approx(ref, rel=1e-9)


def test_cross_validation_of_a_restriction_refits_without_those_slopes(data):
    _, _, model, x, metric = data
    c = model.coefficients_
    fixed = np.zeros((c.shape[1], 3), bool)
    fixed[:5, :2] = True  # the first 5 responses on stature alone
    cv = cross_validate(x, c, np.ones(N), metric, ranks=(0,), folds=4, fixed=fixed)
    err = []
    for f in range(4):
        test = np.arange(N) % 4 == f
        full = fit_wls(x[~test], c[~test])
        pred = full.predict(x[test])
        # zeroed slopes move into the intercept at the training mean; the partial stature slope stays
        pred[:, :5] = full.intercepts[:5] + full.slopes[:5, :2] @ full.x_mean[:2] + x[test, 2:] @ full.slopes[:5, 2:].T
        err.append(np.sum(((pred - c[test]) @ metric.T) ** 2, axis=1))
    assert cv.rms_m[0] == pytest.approx(np.sqrt(np.mean(np.concatenate(err))), rel=1e-9)


def test_person_model_holds_joints_to_stature_and_round_trips(data):
    template, sub, _, _, _ = data
    m = BodyShapeModel(ranks=(0, 1, 2), folds=4).fit(template, sub)
    assert m.method_ == "person" and m.joint_params_ == ("stature_cm",)
    assert m.person_.k == m.selection_.ranks[int(np.argmin(m.selection_.rms_m))]
    c, x = m.coefficients_[3], np.array([m.measurements_[p][3] for p in m.parameter_names])
    d = m.delta(c, x, x + np.array([6.0, 0.05, 0.0]))  # fat and hip/waist only
    translations = np.array([n.startswith("translation") for n in m.pca_.coefficient_names_])
    assert np.all(d[translations] == 0.0) and np.any(d[~translations] != 0.0)
    assert np.any(m.delta(c, x, x + np.array([0.0, 0.0, 5.0]))[translations] != 0.0)
    back = BodyShapeModel.from_arrays(m.to_arrays())
    assert back.method_ == "person" and back.person_.k == m.person_.k
    assert np.array_equal(back.delta(c, x, x + 1.0), m.delta(c, x, x + 1.0))
    forced = BodyShapeModel(ranks=(2,), folds=4).fit(template, sub)
    assert forced.person_.k == 2 and forced.person_.fit.pruned[translations][:, :2].all()


def test_assets_without_a_method_read_as_linear(data):
    _, _, model, _, _ = data
    d = {k: v for k, v in model.to_arrays().items() if k != "method" and not k.startswith("selection/")}
    old = BodyShapeModel.from_arrays(d)
    assert old.method_ == "linear" and old.person_ is None
    x = np.array([25.0, 1.45, 160.0])
    assert np.array_equal(old.delta(model.coefficients_[0], x, x + 1), model.regression_.delta(x, x + 1))


def test_evaluate_loo_matches_refits_by_hand(data, tmp_path, capsys):
    template, sub, _, _, _ = data
    examples = tmp_path / "set.usdc"
    examples_io.write_examples(template, sub, examples)
    model_path = tmp_path / "m.usdc"
    assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples", str(examples), "--method", "linear",
                 "--out", str(model_path)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(model_path), "--examples", str(examples), "--param-bodies", "0", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    cv = result["cross_validation"]
    assert cv["folds"] == "leave-one-out" and cv["n_bodies"] == N
    measured = data[2].measurements_
    for i in (0, 7, 19):
        keep = [j for j in range(N) if j != i]
        rest = BodySet([sub.names[j] for j in keep], [sub.sexes[j] for j in keep], sub.points[keep])
        m = BodyShapeModel(method="linear").fit(template, rest)
        x = np.array([measured[p][i] for p in m.parameter_names])
        rms = np.sqrt(np.mean(np.sum((m.synthesize(template, x).points - sub.points[i]) ** 2, axis=1)))
        assert cv["per_body_mm"][sub.names[i]] == pytest.approx(1000 * rms, rel=1e-7)


def test_modify_holds_ground_and_unnamed_parameters_without_exact(data):
    from usdbody.method.bodyvector import rig_body
    from usdbody.method.modifier import TOLERANCES, BodyModifier, measure_params

    template, sub, model, _, _ = data
    body = sub.points[N - 1]
    rigged = rig_body(template, body, name="b").replace(info={"sex": "female"})
    mod = BodyModifier(model, template, rigged, "female")
    target = mod.source + np.array([8.0, 0.0, 0.0])
    r = mod.variant("heavy", target, named={"fat_percent"})
    measured = measure_params(model, template, r.shape.points, "female")
    assert abs(measured[1] - mod.source[1]) <= TOLERANCES["hip_waist_ratio"]
    assert abs(measured[2] - mod.source[2]) <= TOLERANCES["stature_cm"]
    assert measured[0] > mod.source[0] + 4.0  # the named one is changed, not iterated
    assert r.shape.points[:, 1].min() == pytest.approx(body[:, 1].min(), abs=1e-12)
    same = mod.variant("same", mod.source, named=set())
    assert np.abs(same.shape.points - body).max() < 1e-6


def test_bad_settings_and_evaluate_usage_are_refused(data, tmp_path, capsys):
    from usdbody.errors import ParameterError

    template, sub, _, _, _ = data
    for kw in ({"method": "quadratic"}, {"ranks": (-1,)}, {"ranks": ()}, {"folds": 1}, {"joint_params": ("neck_cm",)}):
        with pytest.raises(ParameterError):
            BodyShapeModel(**kw).fit(template, sub)
    model_path = tmp_path / "m.usdc"
    examples = tmp_path / "set.usdc"
    examples_io.write_examples(template, sub, examples)
    assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples", str(examples), "--method", "linear",
                 "--out", str(model_path)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(model_path)]) == 2
    assert "needs --examples" in capsys.readouterr().err
    assert main(["evaluate", str(model_path), "--examples", str(examples), "--folds", "1"]) == 2
    # Refused after --out was created: the folder goes again, as report's does.
    few = tmp_path / "few.usdc"
    examples_io.write_examples(template, BodySet(sub.names[:4], sub.sexes[:4], sub.points[:4]), few)
    capsys.readouterr()
    assert main(["evaluate", str(model_path), "--examples", str(few), "--out", str(tmp_path / "ev")]) == 2
    assert "too few" in capsys.readouterr().err
    assert not (tmp_path / "ev").exists()


def test_holding_that_cannot_converge_keeps_the_closest_iterate(data, monkeypatch):
    import usdbody.method.modifier as modifier
    from usdbody.method.bodyvector import rig_body
    from usdbody.errors import ComputationError

    template, sub, model, _, _ = data
    rigged = rig_body(template, sub.points[2], name="b").replace(info={"sex": "female"})
    mod = modifier.BodyModifier(model, template, rigged, "female")
    monkeypatch.setattr(modifier, "TOLERANCES", {p: 1e-12 for p in model.parameter_names})
    monkeypatch.setattr(modifier, "MAX_ITERATIONS", 2)
    target = mod.source + np.array([5.0, 0.0, 0.0])
    r = mod.variant("heavy", target, named={"fat_percent"})  # no exception: holding is best effort
    first = modifier.measure_params(model, template, mod.shape_for(target).points, "female")
    assert np.max(np.abs(r.measured - target)[1:]) <= np.max(np.abs(first - target)[1:])
    with pytest.raises(ComputationError, match="--exact"):
        mod.variant("heavy", target, exact=True)
