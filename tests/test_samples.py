"""Sample data by name from any folder; plugin-path; the schema source agrees with the plugin files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO, SAMPLE
from usdbody import samples
from usdbody.cli import COMMANDS, build_parser, main


def test_names_resolve_to_the_sample_files():
    assert samples.sample_dir().resolve() == SAMPLE.resolve()
    assert Path(samples.resolve("walk")).resolve() == (SAMPLE / "motions" / "walk_procedural.usda").resolve()
    assert Path(samples.resolve("template")).resolve() == (SAMPLE / "template.usda").resolve()
    for s in samples.SAMPLES:
        assert samples.sample_path(s.name).exists(), s


def test_an_existing_file_wins_over_a_sample_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "walk").write_text("mine")
    assert samples.resolve("walk") == "walk"
    assert samples.resolve("no_such_thing.usda") == "no_such_thing.usda"  # the command reports it


def test_env_override_must_be_a_sample_folder(tmp_path, monkeypatch):
    from usdbody.errors import InputError

    monkeypatch.setenv(samples.ENV, str(tmp_path))
    with pytest.raises(InputError, match="USDBODY_SAMPLES"):
        samples.sample_dir()


def test_installed_copy_is_preferred(tmp_path, monkeypatch):
    """A wheel's layout: usdbody/sample_assets beside the modules (setup.py copies it there)."""
    pkg = tmp_path / "usdbody"
    (pkg / "sample_assets").mkdir(parents=True)
    for name in ("template.usda", "examples_female.usdc"):
        (pkg / "sample_assets" / name).write_text("")
    monkeypatch.setattr(samples, "__file__", str(pkg / "samples.py"))
    assert samples.sample_dir() == pkg / "sample_assets"


def test_samples_command_lists_paths_and_json(capsys):
    assert main(["samples"]) == 0
    out = capsys.readouterr().out
    assert "walk" in out and str(SAMPLE / "motions" / "walk_procedural.usda") in out
    assert main(["samples", "walk"]) == 0
    assert capsys.readouterr().out.strip() == str(SAMPLE / "motions" / "walk_procedural.usda")
    assert main(["samples", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "usdbody.samples/1"
    assert [s["name"] for s in doc["samples"]] == list(samples.names())
    assert all(Path(s["path"]).exists() for s in doc["samples"])
    assert main(["samples", "nope"]) == 2
    assert "no sample named 'nope'" in capsys.readouterr().err


def test_a_sample_name_works_from_an_empty_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["measure", "template", "--sex", "female", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert 150 < doc["bodies"][0]["stature_cm"] < 190
    assert main(["measure", "examples_female", "--body", "female_003", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["bodies"][0]["name"] == "female_003"
    assert list(tmp_path.iterdir()) == []


def test_no_help_or_doc_points_at_shared():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert len(sub.choices) == len(COMMANDS)
    for name, p in sub.choices.items():
        text = p.format_help()
        assert "../shared" not in text and "shared/makehuman" not in text, name
        assert "sample_assets/" not in text or name == "samples", name  # examples work from any folder
    assert "../shared" not in (REPO / "README.md").read_text()
    for p in list((REPO / "usdbody").rglob("*.py")) + list((REPO / "sample_assets").rglob("*.md")):
        assert "../shared" not in p.read_text(encoding="utf-8"), p


def test_makehuman_sources_default_to_the_bundled_subset():
    parser = build_parser()
    for cmd in (["import-makehuman", "--out", "x.usda"],
                ["population", "--count", "1", "--sex", "female", "--seed", "1", "--out", "x.usdc"]):
        args = parser.parse_args(cmd)
        assert Path(args.source).resolve() == (SAMPLE / "makehuman").resolve()


def test_measure_into_a_closed_pipe_ends_quietly():
    """`usdbody measure ... | head`: the reader goes away before the table is written."""
    p = subprocess.Popen([sys.executable, "-m", "usdbody", "measure", "template", "--sex", "female"],
                         cwd=str(REPO), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    rc = p.wait()
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert rc == 141


def test_plugin_path_lets_plain_pxr_see_the_schema(tmp_path, capsys):
    """With plain pxr, GetAppliedSchemas shows BodyShapeAPI only with PXR_PLUGINPATH_NAME set."""
    from usdbody.usdio.variants import ShapeVariant, write_variant_asset
    from usdbody.usdio import skel as skel_io

    assert main(["plugin-path"]) == 0
    folder = capsys.readouterr().out.strip()
    assert (Path(folder) / "plugInfo.json").is_file()
    t = skel_io.read_template(SAMPLE / "template.usda")
    asset = tmp_path / "a.usda"
    write_variant_asset(asset, t, [ShapeVariant("original", t, ("fat_percent",), (30.0,), (30.0,), (30.0,))])
    code = ("import sys; from pxr import Usd; s = Usd.Stage.Open(sys.argv[1]); "
            "print(list(s.GetDefaultPrim().GetAppliedSchemas()))")
    env = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    plain = subprocess.run([sys.executable, "-c", code, str(asset)], env=env, capture_output=True, text=True)
    assert plain.returncode == 0 and "BodyShapeAPI" not in plain.stdout, plain
    with_path = subprocess.run([sys.executable, "-c", code, str(asset)], env={**env, "PXR_PLUGINPATH_NAME": folder},
                               capture_output=True, text=True)
    assert "BodyShapeAPI" in with_path.stdout, with_path
    assert main(["plugin-path", "--shell"]) == 0
    assert capsys.readouterr().out.startswith(f"export PXR_PLUGINPATH_NAME={folder}")


def test_schema_source_agrees_with_the_plugin_files():
    """schemas/usdBody/schema.usda (source) vs the package's generatedSchema.usda and plugInfo.json."""
    from pxr import Sdf

    from usdbody.usdio._plugin import SCHEMA_DIR

    src = Sdf.Layer.FindOrOpen(str(REPO / "schemas" / "usdBody" / "schema.usda"))
    gen = Sdf.Layer.FindOrOpen(str(SCHEMA_DIR / "generatedSchema.usda"))
    classes = [p for p in src.rootPrims if p.name != "GLOBAL"]
    assert sorted(p.name for p in classes) == sorted(p.name for p in gen.rootPrims)
    for cls in classes:
        g = gen.GetPrimAtPath(cls.path)
        assert g is not None, cls.name
        assert sorted(cls.properties.keys()) == sorted(g.properties.keys()), cls.name
        for name, prop in cls.properties.items():
            gp = g.properties[name]
            assert (prop.typeName, prop.default, prop.variability) == (gp.typeName, gp.default, gp.variability), name
            # usdGenSchema keeps a doc's first sentence as userDocBrief
            brief = " ".join(gp.customData.get("userDocBrief", "").split())
            assert brief and " ".join(prop.documentation.split()).startswith(brief), name
        brief = " ".join(g.customData.get("userDocBrief", "").split())
        assert brief and " ".join(cls.documentation.split()).startswith(brief), cls.name
    text = "\n".join(ln for ln in (SCHEMA_DIR / "plugInfo.json").read_text().splitlines()
                     if not ln.lstrip().startswith("#"))  # plugInfo allows comment lines
    info = json.loads(text)["Plugins"][0]["Info"]["Types"]
    kinds = {t["schemaIdentifier"]: t["schemaKind"] for t in info.values()}
    for cls in classes:
        api = cls.customData.get("apiSchemaType")
        assert kinds[cls.name] == ("singleApplyAPI" if api == "singleApply" else "concreteTyped"), cls.name
    assert not (SCHEMA_DIR / "schema.usda").exists()  # one source, outside the package


def test_packaging_metadata():
    import tomllib

    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert meta["project"]["license"] == "Apache-2.0"  # an SPDX expression, not the deprecated table
    assert any(d.startswith("tqdm") for d in meta["project"]["dependencies"])
    assert "demo/" in (REPO / ".gitignore").read_text().split()
    assert "graft sample_assets" in (REPO / "MANIFEST.in").read_text()  # the sdist can build the wheel
