"""Tests of usdbody.method.regression against statsmodels' WLS/OLS and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import statsmodels.api as sm

from usdbody.errors import ParameterError
from usdbody.method.regression import (
    DEFAULT_PARAMETERS,
    design_matrix,
    fit_parameters,
    fit_wls,
    prune,
)

RTOL = 1e-8


def make_data(n=60, r=8, seed=11):
    """Measured parameters (dict of (n,)), responses (n, r) with known dependence, weights (n,)."""
    rng = np.random.default_rng(seed)
    fat = 28 + 6 * rng.standard_normal(n)
    hwr = 1.42 + 0.05 * rng.standard_normal(n)
    stature = 164 - 0.4 * (fat - 28) + 6 * rng.standard_normal(n)
    data = {"fat_percent": fat, "hip_waist_ratio": hwr, "stature_cm": stature, "waist_cm": 70 + fat}
    x = np.column_stack([fat, hwr, stature])
    beta = rng.standard_normal((3, r)) * [[0.5], [30.0], [0.2]]
    beta[:, 0] = [1.0, 0.0, 0.0]  # response 0 depends on fat only
    y = 3.0 + x @ beta + rng.standard_normal((n, r)) * np.linspace(0.5, 5.0, r)
    w = rng.uniform(0.1, 3.0, n)
    return data, x, y, w


def assert_matches_statsmodels(fit, x, y, w):
    """Every statistic of every response equals statsmodels' within RTOL."""
    for i in range(y.shape[1]):
        model = sm.WLS(y[:, i], sm.add_constant(x), weights=w) if w is not None else sm.OLS(
            y[:, i], sm.add_constant(x)
        )
        ref = model.fit()
        np.testing.assert_allclose(fit.coef[i], ref.params, rtol=RTOL)
        np.testing.assert_allclose(fit.se[i], ref.bse, rtol=RTOL)
        np.testing.assert_allclose(fit.t[i], ref.tvalues, rtol=RTOL)
        np.testing.assert_allclose(fit.p_values[i], ref.pvalues, rtol=RTOL, atol=1e-300)
        np.testing.assert_allclose(fit.f_ratio[i], ref.fvalue, rtol=RTOL)
        np.testing.assert_allclose(fit.f_p_value[i], ref.f_pvalue, rtol=RTOL, atol=1e-300)
        np.testing.assert_allclose(fit.r2[i], ref.rsquared, rtol=RTOL)
        np.testing.assert_allclose(fit.scale[i], ref.scale, rtol=RTOL)
        np.testing.assert_allclose(fit.cov_unscaled, ref.normalized_cov_params, rtol=1e-7)
        assert fit.df_resid == ref.df_resid


def test_weighted_fit_matches_statsmodels():
    _, x, y, w = make_data()
    fit = fit_wls(x, y, w, DEFAULT_PARAMETERS)
    assert fit.coef.shape == fit.se.shape == fit.t.shape == fit.p_values.shape == (8, 4)
    assert fit.f_ratio.shape == fit.r2.shape == (8,)
    assert fit.term_names == ("intercept",) + DEFAULT_PARAMETERS
    assert_matches_statsmodels(fit, x, y, w)


def test_unweighted_fit_matches_ols():
    _, x, y, _ = make_data(seed=12)
    assert_matches_statsmodels(fit_wls(x, y), x, y, None)


def test_single_parameter_and_single_response():
    data, x, y, w = make_data(seed=13)
    fit = fit_parameters(data, y[:, 3], w, names="stature_cm")
    assert fit.coef.shape == (1, 2) and fit.param_names == ("stature_cm",)
    assert_matches_statsmodels(fit, x[:, 2], y[:, 3:4], w)


def test_any_measured_field():
    data, _, y, w = make_data(seed=14)
    fit = fit_parameters(data, y, w, names=["waist_cm", "hip_waist_ratio"])
    x = np.column_stack([data["waist_cm"], data["hip_waist_ratio"]])
    assert_matches_statsmodels(fit, x, y, w)


def test_few_examples_badly_conditioned_units():
    # n = p + 2 (one residual d.o.f.) and parameters in very different units.
    rng = np.random.default_rng(5)
    x = np.column_stack([rng.normal(1e4, 10, 5), rng.normal(1e-3, 1e-4, 5), rng.normal(0, 1, 5)])
    y = rng.normal(size=(5, 2))
    w = rng.uniform(0.5, 2, 5)
    fit = fit_wls(x, y, w)
    assert fit.df_resid == 1
    assert_matches_statsmodels(fit, x, y, w)


def test_weight_scale_leaves_inference_unchanged():
    _, x, y, w = make_data(seed=15)
    a, b = fit_wls(x, y, w), fit_wls(x, y, 7.5 * w)
    for name in ("coef", "se", "t", "p_values", "f_ratio", "r2"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-10)


def test_zero_weight_rows_count_like_statsmodels():
    _, x, y, w = make_data(seed=16)
    w = w.copy()
    w[:5] = 0.0
    assert_matches_statsmodels(fit_wls(x, y, w), x, y, w)


def test_negative_weights_solve_the_normal_equations():
    _, x, y, w = make_data(seed=17)
    w = w.copy()
    w[[3, 9]] = -0.4
    fit = fit_wls(x, y, w)
    design = np.column_stack([np.ones(len(w)), x])
    ref = np.linalg.solve(design.T @ (w[:, None] * design), design.T @ (w[:, None] * y)).T
    np.testing.assert_allclose(fit.coef, ref, rtol=1e-9)


def test_predict_and_delta():
    _, x, y, w = make_data(seed=18)
    fit = fit_wls(x, y, w)
    fitted = fit.predict(x)
    assert fitted.shape == y.shape
    # Weighted residuals are orthogonal to the design (normal equations).
    design = np.column_stack([np.ones(len(w)), x])
    np.testing.assert_allclose(design.T @ (w[:, None] * (y - fitted)), 0.0, atol=1e-8)
    assert fit.predict(x[0]).shape == (8,)
    assert fit.predict(x.reshape(3, 20, 3)).shape == (3, 20, 8)
    np.testing.assert_allclose(fit.delta(x[0], x[1]), fitted[1] - fitted[0], atol=1e-10)
    with pytest.raises(ParameterError, match=r"\(\.\.\., 3\)"):
        fit.predict(np.zeros(2))


def test_prune_zeroes_insignificant_slopes_and_keeps_mean_prediction():
    _, x, y, w = make_data(seed=19)
    fit = fit_wls(x, y, w)
    pruned = prune(fit, 0.05)
    mask = fit.p_values[:, 1:] > 0.05
    assert mask.any() and (~mask).any()
    np.testing.assert_array_equal(pruned.pruned, mask)
    np.testing.assert_array_equal(pruned.slopes[mask], 0.0)
    np.testing.assert_array_equal(pruned.slopes[~mask], fit.slopes[~mask])
    assert not pruned.pruned[0, 0] and pruned.pruned[0, 1:].all()  # response 0: fat only
    # Weighted mean of the predictions is preserved ...
    np.testing.assert_allclose(w @ pruned.predict(x) / w.sum(), w @ fit.predict(x) / w.sum(), rtol=1e-12)
    # ... and the intercept is the WLS intercept given the kept slopes.
    offsets = y - x @ pruned.slopes.T
    np.testing.assert_allclose(pruned.intercepts, w @ offsets / w.sum(), rtol=1e-12)
    np.testing.assert_array_equal(pruned.p_values, fit.p_values)
    assert pruned.alpha == 0.05 and fit.alpha is None and not fit.pruned.any()
    assert "pruned" in pruned.summary()


@pytest.mark.parametrize("alpha", [0.0, 1.0, -0.1, 2.0])
def test_prune_bad_alpha(alpha):
    _, x, y, w = make_data()
    with pytest.raises(ParameterError, match="alpha"):
        prune(fit_wls(x, y, w), alpha)


def test_too_few_examples():
    _, x, y, w = make_data()
    with pytest.raises(ParameterError, match="at least 5 examples, got 4"):
        fit_wls(x[:4], y[:4], w[:4])


def test_constant_parameter_is_named():
    data, _, y, w = make_data()
    data = dict(data, hip_waist_ratio=np.full(60, 1.4))
    with pytest.raises(ParameterError, match="'hip_waist_ratio' has no variance"):
        fit_parameters(data, y, w)


def test_collinear_parameters():
    data, _, y, w = make_data()
    with pytest.raises(ParameterError, match="collinear"):
        fit_parameters(data, y, w, names=["fat_percent", "waist_cm"])


def test_unknown_parameter_and_bad_inputs():
    data, x, y, w = make_data()
    with pytest.raises(ParameterError, match="'bmi'.*available"):
        design_matrix(data, ["bmi"])
    with pytest.raises(ParameterError, match="repeat"):
        design_matrix(data, ["fat_percent", "fat_percent"])
    with pytest.raises(ParameterError, match="weights"):
        fit_wls(x, y, w[:-1])
    with pytest.raises(ParameterError, match="weights"):
        fit_wls(x, y, np.zeros(60))
    with pytest.raises(ParameterError, match="response rows"):
        fit_wls(x, y[:-1])
    with pytest.raises(ParameterError, match="names"):
        fit_wls(x, y, param_names=["a", "b"])
    with pytest.raises(ParameterError, match="finite"):
        fit_wls(np.where(x == x[0, 0], np.nan, x), y)


def test_summary_lists_responses():
    _, x, y, w = make_data()
    fit = fit_wls(x, y, w, DEFAULT_PARAMETERS, [f"scale_x:{i}" for i in range(8)])
    text = fit.summary(max_responses=3)
    assert "scale_x:2" in text and "scale_x:3" not in text and "stature_cm" in text


def test_modifier_on_bodies_linear_in_the_parameters():
    """PCA -> WLS -> b' = E(x_trg) + (b − E(x_src)) -> body: exact when bodies are linear in x."""
    from usdbody.method.pca import GroupedPCA
    from usdbody.types import BodyVectors

    data, x, _, w = make_data(n=30, seed=21)
    rng = np.random.default_rng(22)
    base = rng.standard_normal((1, 20 * 3 * 2 + 100 * 3))
    effect = rng.standard_normal((3, base.shape[1])) * 0.01
    flat = base + (x - x.mean(axis=0)) @ effect  # (30, f), rank 3 after centring

    def bodies(rows):
        rows = np.atleast_2d(rows)
        return BodyVectors(
            rows[:, :60].reshape(-1, 20, 3), 1 + rows[:, 60:120].reshape(-1, 20, 3), rows[:, 120:].reshape(-1, 100, 3)
        )

    # variance=1: keep every real direction (the hip/waist one explains < 1 %).
    pca = GroupedPCA(variance=1.0).fit(bodies(flat))
    assert set(pca.n_components_.values()) == {3}
    coefficients, residual = pca.transform(bodies(flat))
    fit = fit_parameters(data, pca.stack_coefficients(coefficients), w, response_names=pca.coefficient_names_)
    np.testing.assert_allclose(fit.r2, 1.0, atol=1e-10)
    target = x[7] + [4.0, -0.05, 6.0]
    moved = pca.stack_coefficients(coefficients)[3] + fit.delta(x[3], target)
    body = pca.inverse_transform(pca.unstack_coefficients(moved), {k: v[3] for k, v in residual.items()})
    expected = bodies(base + (target - x.mean(axis=0)) @ effect)
    np.testing.assert_allclose(body.displacements, expected.displacements[0], atol=1e-10)
    np.testing.assert_allclose(body.scales, expected.scales[0], atol=1e-10)
