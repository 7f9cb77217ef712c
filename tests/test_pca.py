"""Tests of usdbody.method.pca against eigen-decompositions of the covariance and exact round trips."""

from __future__ import annotations

import numpy as np
import pytest

from usdbody.errors import ParameterError, SkeletonMismatchError, TopologyError
from usdbody.method.pca import DEFAULT_GROUPS, GroupedPCA, PCAGroup, check_groups, flatten, unflatten
from usdbody.types import BodyVectors


def synthetic_bodies(n=60, n_joints=53, n_vertices=400, seed=0, rank=12):
    """Low-rank-plus-noise body vectors: (n, m, 3) translations and scales, (n, v, 3) displacements."""
    rng = np.random.default_rng(seed)

    def block(count, base, amplitude):
        scales = amplitude * 0.6 ** np.arange(rank)  # decaying spectrum
        latent = rng.standard_normal((n, rank)) * scales
        basis = rng.standard_normal((rank, count * 3))
        noise = 1e-3 * amplitude * rng.standard_normal((n, count * 3))
        return (base + latent @ basis + noise).reshape(n, count, 3)

    return BodyVectors(
        translations=block(n_joints, 0.0, 0.01),
        scales=block(n_joints, 1.0, 0.05),
        displacements=block(n_vertices, 0.0, 0.003),
    )


@pytest.fixture(scope="module")
def bodies():
    return synthetic_bodies()


@pytest.fixture(scope="module")
def fitted(bodies):
    return GroupedPCA().fit(bodies)


def test_default_groups_are_the_papers_nine():
    assert [g.name for g in DEFAULT_GROUPS] == [
        f"{c}_{a}" for c in ("translation", "scale", "displacement") for a in "xyz"
    ]
    assert DEFAULT_GROUPS[4] == PCAGroup("scale_y", "scales", 1)


def test_round_trip_is_exact_at_full_size():
    bv = synthetic_bodies(n_vertices=13380, seed=1)
    pca = GroupedPCA().fit(bv)
    back = pca.inverse_transform(*pca.transform(bv))
    for name in ("translations", "scales", "displacements"):
        np.testing.assert_allclose(getattr(back, name), getattr(bv, name), rtol=0, atol=1e-9)
    assert all(1 <= k <= 25 for k in pca.n_components_.values())
    for comps in pca.components_.values():
        np.testing.assert_allclose(comps @ comps.T, np.eye(len(comps)), atol=1e-12)
    assert "displacement_z" in pca.summary()


def test_components_match_covariance_eigenvectors(bodies, fitted):
    arrays = flatten(bodies)
    for name, x in arrays.items():
        evals, evecs = np.linalg.eigh(np.cov(x, rowvar=False))
        evals, evecs = evals[::-1], evecs[:, ::-1]
        k = fitted.n_components_[name]
        comps = fitted.components_[name]
        np.testing.assert_allclose(fitted.explained_variance_[name], evals[:k], rtol=1e-8)
        np.testing.assert_allclose(fitted.explained_variance_ratio_[name], evals[:k] / evals.sum(), rtol=1e-8)
        # Same directions up to sign.
        np.testing.assert_allclose(np.abs(np.sum(comps * evecs[:, :k].T, axis=1)), 1.0, atol=1e-8)
        np.testing.assert_allclose(comps @ comps.T, np.eye(k), atol=1e-12)
        np.testing.assert_allclose(fitted.means_[name], x.mean(axis=0), atol=1e-15)
        # k is the smallest count reaching 99 %.
        cum = np.cumsum(evals) / evals.sum()
        assert cum[k - 1] >= 0.99 and (k == 1 or cum[k - 2] < 0.99)


def test_coefficient_variance_is_explained_variance(bodies, fitted):
    coefficients, _ = fitted.transform(bodies)
    for name, c in coefficients.items():
        np.testing.assert_allclose(c.var(axis=0, ddof=1), fitted.explained_variance_[name], rtol=1e-9)
        np.testing.assert_allclose(c.mean(axis=0), 0.0, atol=1e-12)


def test_signs_are_deterministic(bodies, fitted):
    for comps in fitted.components_.values():
        pivot = np.argmax(np.abs(comps), axis=1)
        assert np.all(comps[np.arange(len(comps)), pivot] > 0)
    perm = np.random.default_rng(3).permutation(60)
    shuffled = BodyVectors(
        bodies.translations[perm], bodies.scales[perm], bodies.displacements[perm]
    )
    other = GroupedPCA().fit(shuffled)
    for name in fitted.components_:
        np.testing.assert_allclose(other.components_[name], fitted.components_[name], atol=1e-9)


def test_cap_and_full_variance(bodies):
    capped = GroupedPCA(max_components=3).fit(bodies)
    assert set(capped.n_components_.values()) == {3}
    full = GroupedPCA(variance=1.0, max_components=None).fit(bodies)
    # Generic data of 60 bodies has rank 59 after centring (53 for the 53-joint groups).
    assert full.n_components_ == {name: min(59, f) for name, f in full.n_features_.items()}
    coefficients, residual = full.transform(bodies)
    assert max(np.abs(r).max() for r in residual.values()) < 1e-12


def test_residual_is_orthogonal_and_projection_round_trips(bodies, fitted):
    coefficients, residual = fitted.transform(bodies)
    for name, r in residual.items():
        np.testing.assert_allclose(r @ fitted.components_[name].T, 0.0, atol=1e-12)
    projected = fitted.inverse_transform(coefficients)  # no residual
    again, rest = fitted.transform(projected)
    for name in coefficients:
        np.testing.assert_allclose(again[name], coefficients[name], atol=1e-12)
        np.testing.assert_allclose(rest[name], 0.0, atol=1e-12)


def test_single_body_without_leading_axis(bodies, fitted):
    one = BodyVectors(bodies.translations[5], bodies.scales[5], bodies.displacements[5])
    coefficients, residual = fitted.transform(one)
    assert coefficients["scale_x"].shape == (fitted.n_components_["scale_x"],)
    back = fitted.inverse_transform(coefficients, residual)
    np.testing.assert_allclose(back.displacements, one.displacements, atol=1e-12)
    assert back.scales.shape == (53, 3)


def test_stack_and_names(bodies, fitted):
    coefficients, _ = fitted.transform(bodies)
    matrix = fitted.stack_coefficients(coefficients)
    assert matrix.shape == (60, sum(fitted.n_components_.values())) == (60, len(fitted.coefficient_names_))
    first = fitted.n_components_["translation_x"]
    assert fitted.coefficient_names_[0] == "translation_x:0"
    assert fitted.coefficient_names_[first] == "translation_y:0"
    np.testing.assert_array_equal(matrix[:, first], coefficients["translation_y"][:, 0])
    back = fitted.unstack_coefficients(matrix)
    for name in coefficients:
        np.testing.assert_array_equal(back[name], coefficients[name])
    with pytest.raises(ParameterError, match="expected"):
        fitted.unstack_coefficients(matrix[:, 1:])
    with pytest.raises(ParameterError, match="leading shapes"):
        fitted.stack_coefficients(dict(coefficients, scale_x=coefficients["scale_x"][:3]))


def test_constant_group_keeps_no_component(bodies):
    flat = BodyVectors(bodies.translations, np.ones_like(bodies.scales), bodies.displacements)
    pca = GroupedPCA().fit(flat)
    assert pca.n_components_["scale_x"] == 0 and pca.components_["scale_x"].shape == (0, 53)
    assert not any(name.startswith("scale_") for name in pca.coefficient_names_)
    back = pca.inverse_transform(*pca.transform(flat))
    np.testing.assert_array_equal(back.scales, 1.0)


def test_sample_weight_equals_repeating_bodies(bodies):
    counts = np.random.default_rng(4).integers(1, 4, size=60)
    idx = np.repeat(np.arange(60), counts)
    repeated = BodyVectors(bodies.translations[idx], bodies.scales[idx], bodies.displacements[idx])
    weighted = GroupedPCA(max_components=5).fit(bodies, sample_weight=counts)
    plain = GroupedPCA(max_components=5).fit(repeated)
    for name in weighted.components_:
        np.testing.assert_allclose(weighted.means_[name], plain.means_[name], atol=1e-13)
        np.testing.assert_allclose(weighted.components_[name], plain.components_[name], atol=1e-8)
        np.testing.assert_allclose(
            weighted.explained_variance_ratio_[name], plain.explained_variance_ratio_[name], rtol=1e-9
        )
    back = weighted.inverse_transform(*weighted.transform(bodies))
    np.testing.assert_allclose(back.displacements, bodies.displacements, atol=1e-12)


def test_custom_groups_with_all_axes(bodies):
    groups = [
        ("translations", "translations", None),
        ("scales", "scales", None),
        ("displacement_x", "displacements", 0),
        ("displacement_yz_y", "displacements", 1),
        ("displacement_yz_z", "displacements", 2),
    ]
    pca = GroupedPCA(groups).fit(bodies)
    assert pca.n_features_["translations"] == 53 * 3
    back = pca.inverse_transform(*pca.transform(bodies))
    np.testing.assert_allclose(back.translations, bodies.translations, atol=1e-12)
    arrays = flatten(bodies, groups)
    np.testing.assert_array_equal(arrays["translations"][:, 3:6], bodies.translations[:, 1])
    round_trip = unflatten(arrays, groups, {"translations": 53, "scales": 53, "displacements": 400})
    np.testing.assert_array_equal(round_trip.scales, bodies.scales)


@pytest.mark.parametrize(
    "groups, match",
    [
        (DEFAULT_GROUPS[:-1], "uncovered"),
        (DEFAULT_GROUPS + (("extra", "scales", 0),), "both hold"),
        (DEFAULT_GROUPS[:-1] + (("translation_x", "displacements", 2),), "unique"),
        (DEFAULT_GROUPS[:-1] + (("d", "normals", 2),), "component"),
        (DEFAULT_GROUPS[:-1] + (("d", "displacements", 3),), "axis"),
        ((), "no PCA group"),
        ((1, 2), "triples"),
    ],
)
def test_bad_groups(groups, match):
    with pytest.raises(ParameterError, match=match):
        check_groups(groups)


def test_bad_parameters_and_inputs(bodies, fitted):
    with pytest.raises(ParameterError, match="variance"):
        GroupedPCA(variance=1.5).fit(bodies)
    with pytest.raises(ParameterError, match="variance"):
        GroupedPCA(variance=0.0).fit(bodies)
    with pytest.raises(ParameterError, match="max_components"):
        GroupedPCA(max_components=0).fit(bodies)
    with pytest.raises(ParameterError, match="max_components"):
        GroupedPCA(max_components=2.5).fit(bodies)
    with pytest.raises(ParameterError, match="variance"):
        GroupedPCA(variance="lots").fit(bodies)
    with pytest.raises(ParameterError, match="one leading shape"):
        GroupedPCA().fit(BodyVectors(bodies.translations[:10], bodies.scales, bodies.displacements))
    with pytest.raises(ParameterError, match="sample_weight"):
        GroupedPCA().fit(bodies, sample_weight=-np.ones(60))
    with pytest.raises(ParameterError, match="at least 2 bodies"):
        GroupedPCA().fit(BodyVectors(bodies.translations[0], bodies.scales[0], bodies.displacements[0]))
    with pytest.raises(ParameterError, match="not fitted"):
        GroupedPCA().transform(bodies)
    with pytest.raises(TopologyError, match="400"):
        fitted.transform(BodyVectors(bodies.translations, bodies.scales, bodies.displacements[:, :10]))
    with pytest.raises(SkeletonMismatchError, match="53"):
        fitted.transform(BodyVectors(bodies.translations[:, :5], bodies.scales, bodies.displacements))
    coefficients, _ = fitted.transform(bodies)
    with pytest.raises(ParameterError, match="lack group"):
        fitted.inverse_transform({k: v for k, v in coefficients.items() if k != "scale_y"})
    assert GroupedPCA().fit(bodies) is not None  # fit returns self
    pca = GroupedPCA()
    assert pca.fit(bodies) is pca
