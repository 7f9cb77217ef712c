"""Blender (5.0, a real DCC) with modify's SD sliders: fixture from tools/make_blender_slider_fixture.py."""

from __future__ import annotations

import json

import numpy as np

from conftest import REPO

FIXTURE = REPO / "tests" / "fixtures" / "blender" / "sliders.npz"


def _yup(v):
    """Blender world (Z up) -> usdbody (Y up): (x, y, z)_blender = (x, -z, y)_yup."""
    return np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)


def test_blender_slider_at_1_is_one_sample_sd(female_model, sample_template):
    data = np.load(FIXTURE)
    info = json.loads(str(data["info"]))
    names = [k["name"] for k in info["shape_keys"]]
    params = female_model.parameter_names
    assert names == ["Basis"] + [f"{p}_{d}_1sd" for p in params for d in ("plus", "minus")]
    for k in info["shape_keys"][1:]:
        assert (k["slider_min"], k["slider_max"]) == (0.0, 1.0)  # Blender's sliders: 0..1 is the whole range
    std = {p.name: p.std for p in female_model.parameters_}
    expected = std["fat_percent"] * female_model.shape_per_unit(sample_template)["fat_percent"]
    for key in ("key_offsets", "evaluated_delta"):  # the key's data, and the mesh Blender shows at 1
        got = _yup(data[key].astype(np.float64))
        np.testing.assert_allclose(got, expected, atol=2e-5, err_msg=key)
    assert np.abs(expected).max() > 5e-3  # one SD of fat is a visible change
