"""The README's worked session, as written, from an empty folder: in-process, and (-m slow) from a wheel."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from conftest import REPO


def session_commands() -> list:
    """The ```sh block after 'A worked session' in the README, one argv per line, comments dropped."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = re.search(r"A worked session.*?```sh\n(.*?)```", text, re.S).group(1)
    lines = [ln.split("  #")[0].strip() for ln in block.splitlines()]
    return [shlex.split(ln) for ln in lines if ln]


def test_the_session_uses_only_sample_names():
    cmds = session_commands()
    assert len(cmds) >= 9 and all(c[0] == "usdbody" for c in cmds)
    words = " ".join(" ".join(c) for c in cmds)
    assert "sample_assets" not in words and "shared" not in words and "path/to" not in words


def _check_outputs(folder: Path, validate_json: str):
    for name in ("anna.obj", "scans.usdc", "model.usdc", "model_report/report.md", "anna.usda",
                 "anna_shapes.usda", "anna_walk.usda", "anna_shapes.png", "anna_heavier_12.obj"):
        assert (folder / name).is_file(), name
    doc = json.loads(validate_json)
    assert doc["schema"] == "usdbody.validate/1" and doc["passed"] and doc["errors"] == 0


def test_worked_session_in_process(tmp_path, monkeypatch, capsys):
    from usdbody.cli import main

    monkeypatch.chdir(tmp_path)
    out = ""
    for argv in session_commands():
        capsys.readouterr()
        assert main(argv[1:]) == 0, argv
        out = capsys.readouterr().out
    _check_outputs(tmp_path, out)
    assert "usdbody.samples" not in out  # the last command printed only its own document


@pytest.mark.slow
def test_worked_session_from_a_wheel_in_a_fresh_venv(tmp_path):
    """Build a wheel, install it (not editable) in a new venv, run the session in an empty folder."""
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(REPO)], check=True,
                   capture_output=True)
    wheel = next(dist.glob("usdbody-*.whl"))
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheel)], check=True, capture_output=True)
    work = tmp_path / "empty"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "USDBODY_SAMPLES", "VIRTUAL_ENV")}
    env["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    where = subprocess.run([str(py), "-c", "import usdbody, sys; print(usdbody.__file__)"], cwd=work, env=env,
                           capture_output=True, text=True, check=True).stdout
    assert str(env_dir) in where and str(REPO) not in where  # the installed copy, not the clone
    out = ""
    for argv in session_commands():
        r = subprocess.run([str(env_dir / "bin" / argv[0]), *argv[1:]], cwd=work, env=env, capture_output=True,
                           text=True)
        assert r.returncode == 0, (argv, r.stderr)
        assert "Traceback" not in r.stderr and str(REPO) not in r.stdout, (argv, r.stderr, r.stdout)
        out = r.stdout
    _check_outputs(work, out)
    r = subprocess.run([str(env_dir / "bin" / "usdbody"), "demo", "--out", "demo"], cwd=work, env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0 and (work / "demo" / "index.md").is_file(), r.stderr
