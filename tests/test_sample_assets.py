"""The committed sample assets are what the project's commands make from the vendored subset
(byte for byte, or to the last bits another CPU's LAPACK kernels change: conftest.same_text_but_rounding)."""

from __future__ import annotations

from conftest import SAMPLE, same_text_but_rounding
from usdbody.cli import main

MH = SAMPLE / "makehuman"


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
