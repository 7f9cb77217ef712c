"""The bundled sample assets: where they live (installed or in a clone) and their names.

A wheel carries a copy of the repository's ``sample_assets/`` as ``usdbody/sample_assets/`` (the
build step in ``setup.py`` copies it); an editable install or a clone uses the repository's own
folder. ``USDBODY_SAMPLES`` overrides both. Commands take a sample's name wherever they take an
input file, so ``--animation walk`` or ``--template template`` works from any folder.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from .errors import InputError

ENV = "USDBODY_SAMPLES"


@dataclass(frozen=True)
class Sample:
    """One named sample: its path relative to the sample folder and what it is."""

    name: str
    relpath: str
    description: str


SAMPLES = (
    Sample("template", "template.usda",
           "template: MakeHuman's default human, game_engine rig (53 joints), joint regressor"),
    Sample("examples_female", "examples_female.usdc", "correspondence set: 60 adult women (female_000..059)"),
    Sample("examples_male", "examples_male.usdc", "correspondence set: 60 adult men (male_000..059)"),
    Sample("walk", "motions/walk_procedural.usda", "motion: a procedural walk loop (not motion capture)"),
    Sample("tpose", "motions/tpose.usda", "motion: the rig's MPFB2 T-pose, one frame"),
    Sample("scan_anna", "scans/anna.ply", "raw scan: a held-back MakeHuman woman, own topology, noise, holes, "
           "any heading (for register)"),
    Sample("makehuman", "makehuman", "MakeHuman asset folder (CC0 subset) for import-makehuman and population"),
)
_BY_NAME = {s.name: s for s in SAMPLES}


def _is_sample_dir(d: Path) -> bool:
    return (d / "template.usda").is_file() and (d / "examples_female.usdc").is_file()


def sample_dir() -> Path:
    """The sample assets folder: $USDBODY_SAMPLES, the installed copy, or the clone's sample_assets/."""
    env = os.environ.get(ENV)
    if env:
        d = Path(env)
        if not _is_sample_dir(d):
            raise InputError(f"{d}: ${ENV} is not a sample assets folder (expected template.usda and "
                             f"examples_female.usdc)")
        return d
    here = Path(__file__).resolve().parent
    for d in (here / "sample_assets", here.parent / "sample_assets"):
        if _is_sample_dir(d):
            return d
    raise InputError(f"the sample assets are not installed (looked in {here / 'sample_assets'} and "
                     f"{here.parent / 'sample_assets'}); set ${ENV} to a copy of the repository's sample_assets/")


def names() -> tuple:
    return tuple(_BY_NAME)


def sample_path(name: str) -> Path:
    """The path of the named sample; InputError listing the names otherwise."""
    if name not in _BY_NAME:
        raise InputError(f"no sample named {name!r}; samples: {', '.join(_BY_NAME)} (`usdbody samples` lists them)")
    return sample_dir() / _BY_NAME[name].relpath


def resolve(arg: str) -> str:
    """An input argument as a path: itself when such a file or folder exists, else the sample of that
    name, else unchanged (so the command reports the missing file in its own words)."""
    if arg is None or arg in ("", "-") or os.path.exists(arg) or arg not in _BY_NAME:
        return arg
    try:
        return str(sample_path(arg))
    except InputError:
        return arg


def input_path(arg: str) -> str:
    """argparse ``type=`` for input files: a path, or the name of a bundled sample."""
    return resolve(arg)
