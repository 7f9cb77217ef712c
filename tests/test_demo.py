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


def test_demo_shows_two_different_women_with_ordered_variants(tmp_path, capsys):
    """The demo's women differ visibly (short and light vs tall and heavy); variants in the order made."""
    import json

    from usdbody.commands.demo import contrasting_bodies, variant_targets
    from usdbody.method.guards import WARN_SDS, target_sds
    from usdbody.usdio.model import read_model

    model_path = tmp_path / "m.usdc"
    assert main(["fit", "--template", "template", "--examples", "examples_female", "--calibrate", "--bounds", "0.1",
                 "10", "--out", str(model_path)]) == 0
    capsys.readouterr()
    model = read_model(model_path)[0]
    light, heavy = contrasting_bodies(model)
    i, j = model.body_names_.index(light), model.body_names_.index(heavy)
    fat, st = model.measurements_["fat_percent"], model.measurements_["stature_cm"]
    assert st[j] - st[i] > 12 and fat[j] - fat[i] > 8, (light, heavy)
    for k in (i, j):
        own = {p: float(model.measurements_[p][k]) for p in model.parameter_names}
        targets = variant_targets(model, own)
        assert list(targets) == ["fat_low", "fat_high", "hwr_low", "hwr_high", "short", "tall"]
        for name, (p, v) in targets.items():
            x = [v if q == p else own[q] for q in model.parameter_names]
            sds = target_sds(x, model.parameters_)[model.parameter_names.index(p)]
            assert sds < WARN_SDS, (name, sds)  # the demo never trips modify's warnings
            assert (v < own[p]) == (name in ("fat_low", "hwr_low", "short")) and v != own[p]
    assert main(["measure", "examples_female", "--body", light, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["bodies"][0]["name"] == light
