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
