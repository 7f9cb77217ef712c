"""The linear skeleton model's numpy products against A as an explicit scipy.sparse matrix, built
here from the model's definition (bodyvector's docstring), and the numpy path against the sparse
path it hands large batches to."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse

from usdbody.method import bodyvector
from usdbody.method.skeletonmodel import SPARSE_FROM


@pytest.fixture(scope="module", params=["sample", "tiny"])
def model(request, sample_template, tiny_template):
    return bodyvector._model(sample_template if request.param == "sample" else tiny_template)


def _explicit_a(model) -> scipy.sparse.csr_matrix:
    """(3n, 6m) A, entry by entry from p'_v = sum_i w_vi (R diag(s) R^T (p_v - c_j) + c_j + T_j)."""
    rows, cols, vals = [], [], []
    n, m = model.n, model.m
    for i in range(model.k_inf):
        j = model.idx[:, i]
        w = model.w[:, i]
        rel = model.rest - model.centres[j]  # (n, 3)
        for c in range(3):
            rows.append(3 * np.arange(n) + c)
            cols.append(3 * j + c)
            vals.append(w)
            for k in range(3):
                axis = model.axes[j, k]  # (n, 3)
                rows.append(3 * np.arange(n) + c)
                cols.append(3 * m + 3 * j + k)
                vals.append(w * np.einsum("vc,vc->v", axis, rel) * axis[:, c])
    return scipy.sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                   shape=(3 * n, 6 * m))


@pytest.mark.parametrize("b", [1, 3, SPARSE_FROM + 2])
def test_products_are_as(model, b):
    a = _explicit_a(model)
    rng = np.random.default_rng(b)
    t = rng.normal(scale=0.02, size=(b, model.m, 3))
    s = 1 + rng.normal(scale=0.1, size=(b, model.m, 3))
    r = rng.normal(size=(b, model.n, 3))
    x = np.concatenate([t.reshape(b, -1), s.reshape(b, -1)], axis=1)
    want = (a @ x.T).T.reshape(b, model.n, 3) + model.b0
    assert np.allclose(model.skin(t, s), want, rtol=0, atol=1e-13)
    at = (a.T @ r.reshape(b, -1).T).T  # (b, 6m)
    assert np.allclose(model.at_r(r).reshape(b, -1), at[:, : 3 * model.m], rtol=1e-12, atol=1e-10)
    assert np.allclose(model.as_r(r).reshape(b, -1), at[:, 3 * model.m :], rtol=1e-12, atol=1e-10)


def test_normal_matrices_are_as(model):
    a = _explicit_a(model)
    full = (a.T @ a).toarray() + model.ridge * np.eye(6 * model.m)
    scale = np.abs(full).max()
    assert np.allclose(model.normal_full, full, rtol=0, atol=1e-12 * scale)
    assert np.allclose(model.normal_s, full[3 * model.m :, 3 * model.m :], rtol=0, atol=1e-12 * scale)


def test_one_body_decomposes_as_in_a_batch(sample_template, female_set):
    """decompose of one body (numpy products) equals its row of a batch large enough for the
    sparse path, to rounding."""
    pts = female_set.points[: SPARSE_FROM + 1]
    batch = bodyvector.decompose(sample_template, pts)
    for i in (0, SPARSE_FROM):
        one = bodyvector.decompose(sample_template, pts[i])
        assert np.allclose(one.scales, batch.scales[i], rtol=0, atol=1e-12)
        assert np.allclose(one.translations, batch.translations[i], rtol=0, atol=1e-12)
        assert np.allclose(one.displacements, batch.displacements[i], rtol=0, atol=1e-12)
