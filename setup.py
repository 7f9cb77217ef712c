"""Build step for the wheel: ship a copy of the repository's sample_assets/ inside the package.

Everything else is declared in pyproject.toml. The repository keeps sample_assets/ at its top
level (the tools, tests and README use it there); a wheel carries it as usdbody/sample_assets/, so
`usdbody samples`, `--animation walk` and `usdbody demo` work after a plain `pip install`. An
editable install reads the repository's folder directly (see usdbody/samples.py).
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


class BuildPyWithSamples(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        src = HERE / "sample_assets"
        if not (src / "template.usda").is_file():
            raise SystemExit(f"{src}: the sample assets are missing; build from a full clone or sdist")
        dst = Path(self.build_lib) / "usdbody" / "sample_assets"
        if dst.exists():
            shutil.rmtree(dst)
        shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", ".*"))


setup(cmdclass={"build_py": BuildPyWithSamples})
