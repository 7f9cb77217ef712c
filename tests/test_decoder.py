"""The modifier's folded decode (usdbody.method.decoder) against the PCA decode and the skinning it folds."""

import numpy as np
import pytest

from test_bodyvector import _rotation, synthetic_template
from usdbody.method import bodyvector as bvm
from usdbody.method.decoder import build_point_maps, point_maps
from usdbody.method.pca import GroupedPCA, PCAGroup


def _decode(pca, template, coefficients, residual):
    """The reference: PCA inverse transform, then the template skinned with J plus D."""
    bv = pca.inverse_transform(pca.unstack_coefficients(coefficients), residual)
    return bvm.reconstruct(template, bv), template.rig.bind_positions + bv.translations


GROUPINGS = {
    "per axis": None,
    # axis=None groups interleave x, y, z in one PCA: their components move every coordinate
    "whole parts": (PCAGroup("t", "translations", None), PCAGroup("s", "scales", None),
                    PCAGroup("d", "displacements", None)),
}


@pytest.mark.parametrize("regressor", [False, True])
@pytest.mark.parametrize("grouping", list(GROUPINGS))
@pytest.mark.parametrize("geom_bind", [False, True])
def test_maps_equal_the_pca_decode_and_skinning(regressor, grouping, geom_bind):
    tpl = synthetic_template(seed=3, n=900, regressor=regressor)
    if geom_bind:
        g = np.eye(4)
        g[:3, :3] = _rotation(np.random.default_rng(5)) * 1.3
        g[3, :3] = [0.05, -0.2, 0.4]
        tpl = tpl.replace(geom_bind_transform=g)
    rng = np.random.default_rng(11)
    bodies = tpl.points + rng.normal(scale=0.02, size=(30,) + tpl.points.shape)
    groups = GROUPINGS[grouping]
    pca = (GroupedPCA(variance=0.95) if groups is None else GroupedPCA(groups=groups, variance=0.95))
    pca.fit(bvm.decompose(tpl, bodies))
    maps = build_point_maps(pca, tpl)
    body = tpl.points + rng.normal(scale=0.02, size=tpl.points.shape)
    coeffs, residual = pca.transform(bvm.decompose(tpl, body))
    c = pca.stack_coefficients(coeffs)
    points0, joints0 = _decode(pca, tpl, c, residual)
    assert np.abs(points0 - body).max() < 1e-9  # the decode of the body's own coefficients is the body
    for scale in (0.0, 0.3, 3.0):
        dc = scale * rng.normal(size=c.size)
        want_points, want_joints = _decode(pca, tpl, c + dc, residual)
        points, joints = maps.moved(body, joints0, dc)
        assert np.abs(points - want_points).max() < 1e-9
        assert np.abs(joints - want_joints).max() < 1e-12
    # with no change, the body itself comes back exactly
    same, _ = maps.moved(body, joints0, np.zeros(c.size))
    assert np.array_equal(same, body)


def test_maps_are_cached_per_pca_and_template():
    tpl = synthetic_template(seed=4, n=600)
    rng = np.random.default_rng(2)
    bodies = tpl.points + rng.normal(scale=0.02, size=(12,) + tpl.points.shape)
    pca = GroupedPCA(variance=0.9).fit(bvm.decompose(tpl, bodies))
    other = GroupedPCA(variance=0.9).fit(bvm.decompose(tpl, bodies[::-1]))
    assert point_maps(pca, tpl) is point_maps(pca, tpl)
    assert point_maps(other, tpl) is not point_maps(pca, tpl)


def test_changes_of_many_rows_equal_moved_row_by_row_and_per_unit_is_cached_by_value():
    """PointMaps.changes reads each block once for many coefficient rows, bit for bit what moved
    gives row by row from zero; per_unit caches its read-only result by the slopes' values."""
    tpl = synthetic_template(seed=6, n=700)
    rng = np.random.default_rng(8)
    bodies = tpl.points + rng.normal(scale=0.02, size=(20,) + tpl.points.shape)
    pca = GroupedPCA(variance=0.95).fit(bvm.decompose(tpl, bodies))
    maps = build_point_maps(pca, tpl)
    k = sum(pca.n_components_.values())
    rows = rng.normal(size=(4, k))
    zero = np.zeros_like(tpl.points), np.zeros((tpl.n_joints, 3))
    for (points, joints), row in zip(maps.changes(rows), rows):
        want_points, want_joints = maps.moved(*zero, row)
        assert np.array_equal(points, want_points) and np.array_equal(joints, want_joints)
    slopes = rows[:3].T.copy()  # (K, p)
    per = maps.per_unit(slopes)
    assert per.shape == (3,) + tpl.points.shape and not per.flags.writeable
    assert np.array_equal(per[1], maps.moved(*zero, slopes[:, 1])[0])
    assert maps.per_unit(slopes.copy()) is per  # same values, another array: the cached result
    assert maps.per_unit(slopes * 2) is not per


@pytest.mark.parametrize("method", ["linear", "person"])
def test_modifier_steps_equal_the_models_own_modify(sample_template, female_set, female_model, method):
    from usdbody.commands.rig import rig_loaded
    from usdbody.method.model import BodyShapeModel
    from usdbody.method.modifier import BodyModifier
    from usdbody.usdio.bodies import LoadedBody

    if method == "person":
        female_model = BodyShapeModel(ranks=(3,)).fit(sample_template, female_set)  # identity terms on
        assert female_model.person_ is not None and female_model.person_.k > 0
    i = female_set.names.index("female_007")
    rigged = rig_loaded(sample_template, LoadedBody("female_007", "female", female_set.points[i]))
    mod = BodyModifier(female_model, sample_template, rigged, "female")
    assert mod._steps.steps is not None  # every change model is linear in the parameter change
    assert np.array_equal(mod.step_for(mod.source).points, rigged.points)
    for change in ({"fat_percent": 6.0}, {"hip_waist_ratio": -0.05}, {"stature_cm": 8.0}):
        target = mod.source + np.array([change.get(p, 0.0) for p in female_model.parameter_names])
        want = female_model.modify_encoded(sample_template, mod.coefficients, mod.residual, mod.source, target)
        got = mod.step_for(target)
        assert np.abs(got.points - want.points).max() < 1e-12
        assert np.abs(got.joints - want.joints).max() < 1e-12


def test_parameter_steps_equal_the_map_of_the_models_change_and_fall_back_when_not_linear():
    from usdbody.method.decoder import ParameterSteps

    tpl = synthetic_template(seed=6, n=700, regressor=True)
    rng = np.random.default_rng(9)
    bodies = tpl.points + rng.normal(scale=0.02, size=(16,) + tpl.points.shape)
    pca = GroupedPCA(variance=0.95).fit(bvm.decompose(tpl, bodies))
    maps = build_point_maps(pca, tpl)
    k = len(pca.coefficient_names_)
    slopes = rng.normal(size=(k, 3))
    joints0 = tpl.rig.bind_positions
    linear = ParameterSteps(maps, lambda dx: slopes @ dx, 3, tpl.points, joints0)
    bent = ParameterSteps(maps, lambda dx: slopes @ (dx + 0.3 * dx**2), 3, tpl.points, joints0)
    assert linear.steps is not None and bent.steps is None  # the check sees the curvature
    one = ParameterSteps(maps, lambda dx: slopes[:, :1] @ (dx + 0.3 * dx**2), 1, tpl.points, joints0)
    assert one.steps is None  # also with a single parameter
    for dx in (np.array([1.5, -2.0, 0.25]), np.array([0.0, 0.0, -4.0])):
        want = maps.moved(tpl.points, joints0, slopes @ dx)
        got = linear.at(dx)
        assert np.abs(got[0] - want[0]).max() < 1e-12 and np.abs(got[1] - want[1]).max() < 1e-12
        want = maps.moved(tpl.points, joints0, slopes @ (dx + 0.3 * dx**2))
        got = bent.at(dx)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
