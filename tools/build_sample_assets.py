"""Rebuild sample_assets/ (template and the two correspondence sets) from the vendored MakeHuman subset.

Run from the repository root:  python tools/build_sample_assets.py
Every output is byte-for-byte reproducible; the seeds are documented in sample_assets/README.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

from usdbody.cli import main

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_assets"
MH = SAMPLE / "makehuman"
SETS = (("female", 1), ("male", 2))  # (sex, seed)
COUNT = 60


def build(only: str | None = None) -> int:
    steps = []
    if only in (None, "template"):
        steps.append(["import-makehuman", "--source", str(MH), "--out", str(SAMPLE / "template.usda")])
    if only in (None, "examples"):
        for sex, seed in SETS:
            steps.append(["population", "--source", str(MH), "--count", str(COUNT), "--sex", sex, "--seed", str(seed),
                          "--template", str(SAMPLE / "template.usda"), "--out", str(SAMPLE / f"examples_{sex}.usdc")])
    for argv in steps:
        print("usdbody", " ".join(argv), flush=True)
        rc = main(argv)
        if rc:
            return rc
    return 0


if __name__ == "__main__":
    sys.exit(build(sys.argv[1] if len(sys.argv) > 1 else None))
