"""fit --chunk-size: the chunked fit equals the in-memory one (E(x), coefficients, components kept)."""

from __future__ import annotations

import numpy as np

from conftest import SAMPLE


def test_chunked_fit_equals_in_memory(tmp_path, female_model, sample_template):
    from usdbody.cli import main
    from usdbody.usdio.model import read_model

    out = tmp_path / "chunked.usdc"
    assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples", str(SAMPLE / "examples_female.usdc"),
                 "--calibrate", "--method", "linear", "--chunk-size", "16", "--scratch", str(tmp_path),
                 "--out", str(out)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chunked.usdc"]  # the spilled vectors are gone
    chunked = read_model(out)[0]
    a = female_model
    assert chunked.pca_.n_components_ == a.pca_.n_components_
    assert chunked.body_names_ == a.body_names_
    np.testing.assert_allclose(chunked.weights_, a.weights_, rtol=1e-9, atol=1e-12)
    scale = np.abs(a.coefficients_).max()
    np.testing.assert_allclose(chunked.coefficients_, a.coefficients_, atol=1e-8 * scale)
    x = np.stack([a.measurements_[p] for p in a.parameter_names], axis=1)
    for xi in x[::6]:
        e1 = a.synthesize(sample_template, xi).points
        e2 = chunked.synthesize(sample_template, xi).points
        assert np.linalg.norm(e2 - e1) / np.linalg.norm(e1) < 1e-9


def test_several_example_files_need_chunks(tmp_path, capsys):
    from conftest import assert_cli_fails

    out = tmp_path / "m.usdc"
    assert_cli_fails(["fit", "--template", SAMPLE / "template.usda", "--examples", SAMPLE / "examples_female.usdc",
                      SAMPLE / "examples_male.usdc", "--out", out], out, capsys, "need --chunk-size")
    assert_cli_fails(["fit", "--template", SAMPLE / "template.usda", "--examples", SAMPLE / "examples_female.usdc",
                      "--chunk-size", "1", "--out", out], out, capsys, "--chunk-size 1")
