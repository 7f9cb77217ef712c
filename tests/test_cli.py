"""The console command: help for every subcommand, usage errors exit 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

from usdbody.cli import COMMANDS, build_parser, main


def test_top_level_help_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name.replace("_", "-") in out


@pytest.mark.parametrize("name", [c.replace("_", "-") for c in COMMANDS])
def test_every_subcommand_has_help_with_an_example(name, capsys):
    assert main([name, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: usdbody {name}")
    assert "example" in out


def test_usage_errors_exit_2(capsys):
    assert main([]) == 2
    assert main(["no-such-command"]) == 2
    assert main(["fit", "--template"]) == 2
    assert "usdbody: error:" in capsys.readouterr().err


def test_console_script_entry_point():
    r = subprocess.run([sys.executable, "-m", "usdbody", "validate"], capture_output=True, text=True)
    assert r.returncode == 2 and "required" in r.stderr
    assert build_parser().prog == "usdbody"


def test_no_command_overwrites_its_inputs(tmp_path, capsys, female_model_path):
    import shutil

    from conftest import SAMPLE

    tpl = shutil.copy(SAMPLE / "template.usda", tmp_path / "t.usda")
    ex = shutil.copy(SAMPLE / "examples_female.usdc", tmp_path / "e.usdc")
    model = shutil.copy(female_model_path, tmp_path / "m.usdc")
    before = {p: open(p, "rb").read() for p in (tpl, ex, model)}
    runs = [["rig", ex, "--body", "female_001", "--template", tpl, "--out", ex],
            ["rig", ex, "--body", "female_001", "--template", tpl, "--out", tpl],
            ["fit", "--template", tpl, "--examples", ex, "--out", tpl],
            ["modify", model, ex, "--body", "female_001", "--variant", "a:fat_percent=30", "--out", model],
            ["modify", model, ex, "--body", "female_001", "--variant", "a:fat_percent=30", "--out", ex],
            ["synthesize", model, "--set", "fat_percent=30", "--out", model]]
    for argv in runs:
        assert main([str(a) for a in argv]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "also an input" in err[0], err
    for p, data in before.items():
        assert open(p, "rb").read() == data, p


def test_each_command_builds_alone_with_the_same_options(capsys):
    """main() builds only the subcommand it runs; that parser is the one the full parser holds."""
    import importlib

    from usdbody.cli import COMMANDS, build_parser, command_module

    full = build_parser()
    sub = next(a for a in full._actions if a.dest == "command")
    for module in COMMANDS:
        name = importlib.import_module(f"usdbody.commands.{module}").NAME
        assert command_module(name) == module
        alone = next(a for a in build_parser(module)._actions if a.dest == "command").choices[name]
        assert alone.format_help() == sub.choices[name].format_help()
    assert command_module("modfy") is None and command_module("export_variant") is None


def test_only_usdio_imports_pxr():
    """The house rule, checked on the source: every other module is pure numpy (or calls usdio)."""
    import ast

    from conftest import REPO

    offenders = []
    for path in sorted((REPO / "usdbody").rglob("*.py")):
        if "usdio" in path.relative_to(REPO / "usdbody").parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else []
            if any(n == "pxr" or n.startswith("pxr.") for n in names):
                offenders.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert not offenders, offenders
