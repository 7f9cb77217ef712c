"""Tests of usdbody.method.calibration against closed forms and statsmodels' WLS."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.optimize
import statsmodels.api as sm

from usdbody.method.calibration import (
    CalibrationConstraint,
    CalibrationWarning,
    calibrate,
    parse_constraint,
    parse_constraints,
    weighted_coefficients,
    weighted_slope,
)
from usdbody.errors import CalibrationError, InputError, ParameterError

# With r = -0.6 and n = 60 the least-norm weights of the extreme bodies go negative
# (as the warning says); tests that expect a warning use pytest.warns explicitly.
pytestmark = pytest.mark.filterwarnings("ignore::usdbody.method.calibration.CalibrationWarning")


def skewed_female_sample(n=60, seed=2003, rho=-0.6, skew=0.5):
    """Synthetic skewed sample: fat % right-skewed, stature correlated with it (corr ~ rho).

    -> dict of (n,) arrays: fat_percent, stature_cm, hip_waist_ratio.
    """
    rng = np.random.default_rng(seed)
    z = rng.multivariate_normal([0.0, 0.0], [[1.0, rho], [rho, 1.0]], size=n)
    fat = 28.0 + 5.0 * z[:, 0] + skew * 4.0 * (np.exp(0.6 * z[:, 0]) - 1.0)
    stature = 164.0 + 6.5 * z[:, 1]
    hwr = 1.42 + 0.004 * (fat - 28.0) + 0.04 * rng.standard_normal(n)
    return {"fat_percent": fat, "stature_cm": stature, "hip_waist_ratio": hwr}


@pytest.fixture
def mild_sample():
    """A weakly correlated sample whose least-norm weights are all positive."""
    data = skewed_female_sample(seed=10, rho=-0.4)
    return data


@pytest.fixture
def sample():
    data = skewed_female_sample()
    r = np.corrcoef(data["fat_percent"], data["stature_cm"])[0, 1]
    assert r < -0.45  # the sample really is skewed: tall-slim / short-fat
    return data


def closed_form_weights(x, y, b1, slope):
    """Independent least-norm weights for one constraint with regressors [1, x].

    Lagrange: w_k = 1 + λ3 + (λ1 + λ2 x_k) r_k with r_k = b1 + slope x_k − y_k.
    Substituting into Σ w r = 0, Σ w x r = 0, Σ w = n gives a 3x3 system in sums,
    solved here by Cramer's rule.  x, y : (n,) -> (n,).
    """
    n = len(x)
    r = b1 + slope * x - y
    s_r, s_xr, s_rr = r.sum(), (x * r).sum(), (r * r).sum()
    s_xrr, s_xxrr = (x * r * r).sum(), (x * x * r * r).sum()
    m = np.array([[s_rr, s_xrr, s_r], [s_xrr, s_xxrr, s_xr], [s_r, s_xr, n]])
    rhs = np.array([-s_r, -s_xr, 0.0])

    def det3(a):
        return (
            a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
            - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
            + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0])
        )

    d = det3(m)
    lam = []
    for i in range(3):
        mi = m.copy()
        mi[:, i] = rhs
        lam.append(det3(mi) / d)
    return 1.0 + lam[2] + (lam[0] + lam[1] * x) * r


def wls_params(y, x, w):
    """statsmodels WLS [intercept, slopes...]; x : (n,) or (n, q); needs w >= 0."""
    assert np.all(w >= 0)
    return sm.WLS(y, sm.add_constant(x), weights=w).fit().params


def normal_equations(y, x, w):
    """[intercept, slopes...] from Xᵀ W X β = Xᵀ W y directly (works for negative w too)."""
    design = np.column_stack([np.ones_like(y), x])
    return np.linalg.solve(design.T @ (w[:, None] * design), design.T @ (w * y))


def fit_params(y, x, w):
    """statsmodels when the weights allow it (it whitens with sqrt(w)), else the normal equations."""
    return wls_params(y, x, w) if np.all(w >= 0) else normal_equations(y, x, w)


def test_acceptance_slope_zero_and_mean_one(sample):
    with pytest.warns(CalibrationWarning):
        result = calibrate(sample, "stature_cm~fat_percent=0")
    w = result.weights
    x, y = sample["fat_percent"], sample["stature_cm"]
    xm, ym = w @ x / w.sum(), w @ y / w.sum()
    slope = np.sum(w * (x - xm) * (y - ym)) / np.sum(w * (x - xm) ** 2)
    assert abs(slope) < 1e-9
    assert abs(weighted_slope(x, y, w)[1]) < 1e-9
    assert abs(w.mean() - 1.0) < 1e-12
    params = normal_equations(y, x, w)
    assert abs(params[1]) < 1e-9
    # The intercept defaults to the sample mean of stature: weighted mean is preserved.
    np.testing.assert_allclose(params[0], sample["stature_cm"].mean(), rtol=1e-12)
    assert result.slopes_before[0][0] < -0.2
    assert abs(result.slopes_after[0][0]) < 1e-9


def test_weights_match_closed_form(sample):
    x, y = sample["fat_percent"], sample["stature_cm"]
    for spec, b1, slope in [
        ("stature_cm~fat_percent=0", y.mean(), 0.0),
        ("stature_cm~fat_percent=0@166.5", 166.5, 0.0),
        ("stature_cm~fat_percent=-0.1@168", 168.0, -0.1),
    ]:
        expected = closed_form_weights(x, y, b1, slope)
        got = calibrate(sample, spec).weights
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10)


def test_weighted_fit_has_exactly_the_given_coefficients(sample):
    result = calibrate(sample, "stature_cm~fat_percent=0.25@158.0")
    params = fit_params(sample["stature_cm"], sample["fat_percent"], result.weights)
    np.testing.assert_allclose(params, [158.0, 0.25], rtol=1e-10)
    np.testing.assert_allclose(result.coefficients_after[0], [158.0, 0.25], rtol=1e-10)
    assert result.intercepts == (158.0,)


def test_default_intercept_with_nonzero_slope_passes_through_means(sample):
    x, y = sample["fat_percent"], sample["stature_cm"]
    result = calibrate(sample, "stature_cm~fat_percent=-0.2")
    np.testing.assert_allclose(result.intercepts[0], y.mean() + 0.2 * x.mean(), rtol=1e-14)
    params = fit_params(y, x, result.weights)
    np.testing.assert_allclose(params, [y.mean() + 0.2 * x.mean(), -0.2], rtol=1e-10)


def constraint_matrix(data, response, regressors, coefs, intercept):
    """Paper eq. 3 built independently: L[j, k] = x_k^j (x_k·β − y_k) -> (q+1, n)."""
    y = data[response]
    design = np.column_stack([np.ones_like(y)] + [data[r] for r in regressors])
    beta = np.concatenate([[intercept], coefs])
    return (design * (design @ beta - y)[:, None]).T


def test_several_constraints_at_once(sample):
    result = calibrate(sample, "stature_cm~fat_percent=0; hip_waist_ratio~fat_percent=0")
    w = result.weights
    fat = sample["fat_percent"]
    for name, target in [("stature_cm", 0.0), ("hip_waist_ratio", 0.0)]:
        params = fit_params(sample[name], fat, w)
        assert abs(params[1] - target) < 1e-9
        np.testing.assert_allclose(params[0], sample[name].mean(), rtol=1e-12)
    # Least norm: w − 1 lies in the row space of A = [L1; L2; 1ᵀ].
    a = np.vstack(
        [
            constraint_matrix(sample, "stature_cm", ["fat_percent"], [0.0], sample["stature_cm"].mean()),
            constraint_matrix(
                sample, "hip_waist_ratio", ["fat_percent"], [0.0], sample["hip_waist_ratio"].mean()
            ),
            np.ones((1, fat.size)),
        ]
    )
    reference = 1.0 + np.linalg.lstsq(a, np.concatenate([-a[:-1].sum(axis=1), [0.0]]), rcond=None)[0]
    np.testing.assert_allclose(w, reference, atol=1e-9)
    assert len(result.slopes_after) == 2


def test_multi_regressor_constraint(sample):
    result = calibrate(sample, "stature_cm~fat_percent+hip_waist_ratio=0,0")
    x = np.column_stack([sample["fat_percent"], sample["hip_waist_ratio"]])
    params = fit_params(sample["stature_cm"], x, result.weights)
    np.testing.assert_allclose(params[1:], [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(params[0], sample["stature_cm"].mean(), rtol=1e-12)
    assert result.slopes_after[0].shape == (2,)


def test_least_norm_beats_other_feasible_weights(sample):
    w = calibrate(sample, "stature_cm~fat_percent=0").weights
    a = np.vstack(
        [
            constraint_matrix(sample, "stature_cm", ["fat_percent"], [0.0], sample["stature_cm"].mean()),
            np.ones((1, w.size)),
        ]
    )
    # Moving along the null space of A keeps feasibility and can only increase G.
    null = np.linalg.svd(a)[2][a.shape[0]:]
    rng = np.random.default_rng(1)
    for _ in range(5):
        other = w + null.T @ rng.standard_normal(null.shape[0]) * 0.05
        assert np.sum((other - 1) ** 2) > np.sum((w - 1) ** 2)


def test_already_calibrated_sample_keeps_unit_weights():
    # slope exactly 0 and intercept = mean: w = 1 solves the problem.
    data = {"x": np.array([-1.0, 0.0, 1.0, -1.0, 0.0, 1.0]), "y": np.array([1.0, 2, 3, 3, 2, 1])}
    np.testing.assert_allclose(calibrate(data, "y~x=0").weights, np.ones(6), atol=1e-14)


def test_duplicate_constraints_are_consistent(sample):
    single = calibrate(sample, "stature_cm~fat_percent=0").weights
    double = calibrate(sample, ["stature_cm~fat_percent=0", "stature_cm~fat_percent=0"]).weights
    np.testing.assert_allclose(double, single, atol=1e-10)


def test_inconsistent_calibration_raises():
    # y is exactly linear in x, so a different intercept with the same slope cannot be met.
    x = np.linspace(0.0, 1.0, 10)
    data = {"x": x, "y": 2.0 + 3.0 * x}
    with pytest.raises(CalibrationError, match="cannot be satisfied") as info:
        calibrate(data, "y~x=3@5")
    assert "\n" not in str(info.value)
    assert isinstance(info.value, InputError)


def test_negative_weights_warn():
    data = skewed_female_sample(seed=3, rho=-0.85, skew=1.5)
    with pytest.warns(CalibrationWarning, match="below 0"):
        result = calibrate(data, "stature_cm~fat_percent=0@170")
    assert result.n_negative == int(np.sum(result.weights < 0)) > 0


def test_no_warning_without_negative_weights(mild_sample):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = calibrate(mild_sample)
    assert result.n_negative == 0
    params = wls_params(mild_sample["stature_cm"], mild_sample["fat_percent"], result.weights)
    np.testing.assert_allclose(params, [mild_sample["stature_cm"].mean(), 0.0], atol=1e-9)


def _dual_certificate(a, t, w, lo, hi):
    """KKT check: μ with w = clip(1 + Aᵀμ, lo, hi), μ from the free weights -> max mismatch."""
    free = (w > lo + 1e-7) & (w < hi - 1e-7)
    mu = np.linalg.lstsq(a[:, free].T, w[free] - 1.0, rcond=None)[0]
    return np.abs(np.clip(1.0 + a.T @ mu, lo, hi) - w).max()


def test_bounded_variant_is_the_constrained_optimum(sample):
    data, lo, hi = sample, 0.1, 10.0
    target = data["stature_cm"].mean()
    with pytest.warns(CalibrationWarning):
        free_w = calibrate(data).weights
    result = calibrate(data, bounds=(lo, hi))
    w = result.weights
    assert result.bounded and result.n_negative == 0
    assert w.min() >= lo - 1e-12 and w.max() <= hi + 1e-12
    assert np.sum(np.isclose(w, lo)) > 0  # some bound is active
    assert abs(w.mean() - 1.0) < 1e-12
    params = wls_params(data["stature_cm"], data["fat_percent"], w)
    np.testing.assert_allclose(params, [target, 0.0], atol=1e-9)
    a = np.vstack(
        [constraint_matrix(data, "stature_cm", ["fat_percent"], [0.0], target), np.ones((1, w.size))]
    )
    t = np.array([0.0, 0.0, w.size])
    assert _dual_certificate(a, t, w, lo, hi) < 1e-8
    assert np.sum((w - 1) ** 2) >= np.sum((free_w - 1) ** 2)
    # An independent solver of the same problem reaches the same objective.
    ref = scipy.optimize.minimize(
        lambda v: 0.5 * np.sum((v - 1) ** 2),
        np.ones(w.size),
        jac=lambda v: v - 1,
        method="trust-constr",
        bounds=scipy.optimize.Bounds(lo, hi),
        constraints=[scipy.optimize.LinearConstraint(a, t, t)],
        options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000},
    )
    assert 0.5 * np.sum((w - 1) ** 2) <= ref.fun + 1e-6


def test_bounded_equals_unbounded_when_inside(mild_sample):
    free_w = calibrate(mild_sample).weights
    assert 0.1 < free_w.min() and free_w.max() < 10
    np.testing.assert_allclose(calibrate(mild_sample, bounds=(0.1, 10)).weights, free_w, atol=1e-13)


def test_bounded_infeasible_raises(sample):
    with pytest.raises(CalibrationError, match=r"\[0.1, 10\]"):
        calibrate(sample, "stature_cm~fat_percent=0@200", bounds=(0.1, 10))


@pytest.mark.parametrize("bounds", [(1.0, 2.0), (0.5, 1.0), (2.0, 0.5), (0.1, np.inf), "ab", (1,)])
def test_bad_bounds(sample, bounds):
    with pytest.raises(ParameterError, match="bounds"):
        calibrate(sample, bounds=bounds)


def test_unknown_variable(sample):
    with pytest.raises(ParameterError, match="'waist_cm'.*available"):
        calibrate(sample, "waist_cm~fat_percent=0")


def test_constant_or_collinear_regressor(sample):
    with pytest.raises(ParameterError, match="'flat' .* no variance"):
        calibrate(dict(sample, flat=np.full(60, 2.0)), "stature_cm~flat=0")
    with pytest.raises(ParameterError, match="collinear"):
        calibrate(dict(sample, twice=2 * sample["fat_percent"]), "stature_cm~fat_percent+twice=0,0")


def test_non_finite_variable(sample):
    data = dict(sample, fat_percent=np.where(np.arange(60) == 3, np.nan, sample["fat_percent"]))
    with pytest.raises(ParameterError, match="fat_percent"):
        calibrate(data)


@pytest.mark.parametrize(
    "spec, expected",
    [
        ("stature_cm~fat_percent=0", ("stature_cm", ("fat_percent",), (0.0,), None)),
        (" stature_cm ~ fat_percent = 0 @ 165.2 ", ("stature_cm", ("fat_percent",), (0.0,), 165.2)),
        ("y~a+b=1.5,-2e-3", ("y", ("a", "b"), (1.5, -0.002), None)),
        ("y~a=-.5@-1E2", ("y", ("a",), (-0.5,), -100.0)),
    ],
)
def test_parse_constraint(spec, expected):
    con = parse_constraint(spec)
    assert (con.response, con.regressors, con.coefficients, con.intercept) == expected
    assert parse_constraint(str(con)) == con


@pytest.mark.parametrize(
    "spec",
    [
        "",
        "stature_cm",
        "stature_cm~fat_percent",
        "stature_cm~=0",
        "~fat_percent=0",
        "stature_cm~fat_percent=",
        "stature_cm~fat_percent=abc",
        "stature_cm~fat_percent=0@",
        "stature_cm~fat_percent=0@1@2",
        "stature_cm~fat percent=0",
        "stature_cm~fat_percent+hip_waist_ratio=0",
        "stature_cm~fat_percent=0,1",
        "stature_cm~stature_cm=0",
        "y~a+a=0,0",
        "y~a=nan",
    ],
)
def test_parse_malformed(spec):
    with pytest.raises(ParameterError):
        parse_constraint(spec)


def test_parse_constraints_list_and_semicolons():
    cons = parse_constraints("a~b=0; c~b=1@2")
    assert [c.response for c in cons] == ["a", "c"]
    assert parse_constraints([cons[0], "c~b=1@2"]) == cons
    with pytest.raises(ParameterError):
        parse_constraints([])
    with pytest.raises(ParameterError):
        parse_constraint(3.0)
    assert CalibrationConstraint("y", "x", 0.0).regressors == ("x",)


def test_weighted_coefficients_match_statsmodels():
    rng = np.random.default_rng(7)
    x = rng.normal(size=(40, 2)) * [10.0, 0.1] + [170.0, 1.4]
    y = x @ [0.3, -20.0] + rng.normal(size=40)
    w = rng.uniform(0.2, 3.0, size=40)
    np.testing.assert_allclose(weighted_coefficients(x, y, w), fit_params(y, x, w), rtol=1e-10)
    a, b = weighted_slope(x[:, 0], y, w)
    np.testing.assert_allclose([a, b], fit_params(y, x[:, 0], w), rtol=1e-10)


def test_summary_mentions_every_constraint(sample):
    text = calibrate(sample, "stature_cm~fat_percent=0;hip_waist_ratio~fat_percent=0").summary()
    assert "stature_cm ~ fat_percent" in text and "hip_waist_ratio ~ fat_percent" in text
    assert text.count("\n") == 2
