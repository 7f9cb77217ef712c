"""The committed sample assets are exactly what the project's commands make from the vendored subset."""

from __future__ import annotations

import re

import numpy as np
from conftest import SAMPLE
from usdbody.cli import main

MH = SAMPLE / "makehuman"
NUMBER = re.compile(r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?")


def same_text_but_rounding(a: str, b: str, rtol=1e-9, atol=1e-9):
    """a and b are equal apart from numbers that differ in their last digits.

    The template's rest transforms and joint regressor go through LAPACK, whose kernels OpenBLAS
    picks by CPU, so another processor changes the last bits (the regressor's least squares amplify
    them to 2e-10 between two of the project's machines; 1e-9 of a weight on metre-scale points is
    a nanometre). The same machine gives the same bytes (tests/test_import_makehuman.py), and the
    text around the numbers must be identical."""
    assert NUMBER.sub("#", a) == NUMBER.sub("#", b), "the files differ in more than numbers"
    x = np.array([float(t) for t in NUMBER.findall(a)])
    y = np.array([float(t) for t in NUMBER.findall(b)])
    assert x.shape == y.shape
    bad = ~np.isclose(x, y, rtol=rtol, atol=atol)
    assert not bad.any(), f"{bad.sum()} numbers differ, the worst by {np.abs(x - y)[bad].max():g}"


def test_template_rebuilds_byte_for_byte(tmp_path):
    out = tmp_path / "template.usda"
    assert main(["import-makehuman", "--source", str(MH), "--out", str(out)]) == 0
    if out.read_bytes() != (SAMPLE / "template.usda").read_bytes():
        same_text_but_rounding(out.read_text(), (SAMPLE / "template.usda").read_text())


def test_example_sets_rebuild_byte_for_byte(tmp_path):
    for sex, seed in (("female", 1), ("male", 2)):
        out = tmp_path / f"examples_{sex}.usdc"
        assert main(["population", "--source", str(MH), "--count", "60", "--sex", sex, "--seed", str(seed),
                     "--template", str(SAMPLE / "template.usda"), "--out", str(out)]) == 0
        assert out.read_bytes() == (SAMPLE / f"examples_{sex}.usdc").read_bytes(), sex


def test_licence_note_is_vendored():
    text = (MH / "LICENSE.md").read_text()
    assert "CC0" in text or "Creative Commons" in text
    assert "MakeHuman" in (MH / "README.md").read_text()
