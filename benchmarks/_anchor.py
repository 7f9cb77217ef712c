"""Run a benchmark's worker on another commit's usdbody, for a before/after ratio in the same run.

``base_tree(commit)`` exports the commit's ``usdbody/`` package with ``git archive`` into a
temporary folder; ``run_worker(script, tree, args)`` runs ``python script --worker ...`` with
that folder first on PYTHONPATH and returns the JSON the worker printed on its last line.
Without git (an unpacked wheel, no history), ``base_tree`` returns None and the benchmarks
print absolute figures only.
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import ROOT

# The last commit before the speed work of issue 17 (main with issues 11 and 13 merged).
BASE_COMMIT = "4f66c751682ef620ec509ae42c5e0d6113e891df"


def base_tree(commit: str = BASE_COMMIT) -> Path | None:
    """A temporary folder holding ``usdbody/`` as of ``commit``, or None if git cannot export it."""
    d = Path(tempfile.mkdtemp(prefix="usdbody-base-"))
    atexit.register(shutil.rmtree, d, True)
    try:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "usdbody"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(d)], input=archive, check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return d


def run_worker(script: str, tree: Path | None, args=()) -> dict:
    """Run ``script --worker args`` (tree None: this checkout) and return its JSON result."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(tree)] + [p for p in [env.get("PYTHONPATH")] if p])
    out = subprocess.run([sys.executable, script, "--worker", *map(str, args)], check=True, capture_output=True,
                         text=True, env=env, cwd=tempfile.gettempdir()).stdout
    return json.loads(out.strip().splitlines()[-1])


_OLD_NAMES = {"usdbody.makehuman.source": "usdbody.makehuman", "usdbody.makehuman.files": "usdbody.makehuman_files",
              "usdbody.makehuman.population": "usdbody.makehuman_population"}


def module(name: str):
    """usdbody's module ``name`` as laid out today, or where it stood before the packages (the base
    commit's flat top: usdbody.method.model was usdbody.model), so one worker runs on both trees."""
    import importlib

    import usdbody

    # Decided by the tree usdbody was imported from: an editable install's finder would otherwise
    # serve today's subpackages to the base commit's tree.
    if (Path(usdbody.__file__).parent / "method").is_dir():
        return importlib.import_module(name)
    old = _OLD_NAMES.get(name) or name.replace("usdbody.method.", "usdbody.").replace("usdbody.render.", "usdbody.")
    return importlib.import_module(old)
