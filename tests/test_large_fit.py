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


def test_each_chunk_opens_and_closes_its_file_even_when_the_command_holds_its_inputs(tmp_path, sample_template):
    """A crate file's pages stay resident while its layer is open, so the chunk reader must have the
    file's layer closed between chunks; inside a command, input protection holds every input's
    layer open (usdio.holding_layers), and the reader lets the examples file go."""
    import shutil

    from pxr import Sdf

    from usdbody.usdio import holding_layers
    from usdbody.usdio.example_chunks import iter_chunks
    from usdbody.usdio.stage import protect_inputs

    examples = tmp_path / "set.usdc"  # a path no other test has open
    shutil.copy(SAMPLE / "examples_female.usdc", examples)
    seen = []
    with holding_layers():
        protect_inputs(tmp_path / "model.usdc", examples)
        assert Sdf.Layer.Find(str(examples)) is not None  # held by input protection
        for bodies, where in iter_chunks([examples], sample_template, 25):
            seen.append(len(bodies.names))
            assert where == str(examples)
            assert Sdf.Layer.Find(str(examples)) is None, "the file's layer stayed open across chunks"
    assert seen == [25, 25, 10]
