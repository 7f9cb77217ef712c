"""`usdbody demo`: the whole pipeline end to end; every output exists, is explained and validates."""

from __future__ import annotations

import re

from usdbody.cli import main
from usdbody.usdio.validate import validate_file


def test_demo_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    index = (out / "index.md").read_text()
    links = set(re.findall(r"\]\(([^)]+)\)", index))
    assert links and all((out / link).is_file() for link in links), sorted(links)
    written = sorted(p.name for p in out.glob("*.usd*")) + sorted(p.name for p in out.glob("*.png"))
    for name in written:
        assert name in index, f"{name} is not explained in index.md"
    for p in out.glob("*.usd*"):
        errors = [f for f in validate_file(p) if f.severity == "error"]
        assert not errors, (p.name, [str(f) for f in errors])
    assert len(list(out.glob("*_shapes.usdc"))) == 2 and len(list(out.glob("*_walk.usdc"))) == 2
    assert (out / "report" / "regression.csv").is_file()
