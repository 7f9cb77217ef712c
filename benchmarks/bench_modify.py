"""`usdbody modify`, 3 variants, whole process: at most 2.6x the import floor. Plain script.

The floor, measured in the same run and interleaved with the command so the machine's load
cancels: ``python -c "import pxr.Usd, numpy, scipy"``. The command rigs sample woman female_007
and writes 3 variants (fat % 35 and 20, stature 175 cm), as .usdc (the ratio the goal is about)
and as .usda (7 MB of text; printed for reference). With git, the base commit's command is timed
too. Also times the in-process compute of one variant.
Run: python benchmarks/bench_modify.py [--rounds 5] [--no-base]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import SAMPLE

GOAL_RATIO = 2.6
FLOOR = [sys.executable, "-c", "import pxr.Usd, numpy, scipy"]


def wall(cmd, env=None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=tempfile.gettempdir())
    return time.perf_counter() - t0


def main() -> None:
    from _anchor import base_tree

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5, help="interleaved runs of each command (best kept)")
    ap.add_argument("--no-base", action="store_true")
    args = ap.parse_args()
    tree = None if args.no_base else base_tree()
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        model = d / "female.usdc"
        subprocess.run([sys.executable, "-m", "usdbody", "fit", "--template", str(SAMPLE / "template.usda"),
                        "--examples", str(SAMPLE / "examples_female.usdc"), "--out", str(model)], check=True,
                       capture_output=True, cwd=tempfile.gettempdir())

        def modify(out, model=model):
            return [sys.executable, "-m", "usdbody", "modify", str(model), str(SAMPLE / "examples_female.usdc"),
                    "--body", "female_007", "--variant", "heavy:fat_percent=35", "--variant", "slim:fat_percent=20",
                    "--variant", "tall:stature_cm=175", "--out", str(d / out)]

        # As after `pip install`, with bytecode caches: one warm-up run of each writes them (a
        # machine with PYTHONDONTWRITEBYTECODE=1 would otherwise compile usdbody on every run).
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        base_env = None
        base_model = d / "base_female.usdc"
        if tree is not None:
            base_env = dict(env, PYTHONPATH=str(tree))
            # the base reads only models of its own layout: it fits its own
            subprocess.run([sys.executable, "-m", "usdbody", "fit", "--template", str(SAMPLE / "template.usda"),
                            "--examples", str(SAMPLE / "examples_female.usdc"), "--out", str(base_model)],
                           check=True, capture_output=True, cwd=tempfile.gettempdir(), env=base_env)
        wall(FLOOR, env)
        wall(modify("warm.usdc"), env)
        if base_env is not None:
            wall(modify("warm_base.usdc", base_model), base_env)
        times = {"floor": [], "usdc": [], "usda": [], "base usdc": []}
        for i in range(args.rounds):
            times["floor"].append(wall(FLOOR, env))
            times["usdc"].append(wall(modify(f"out{i}.usdc"), env))
            times["usda"].append(wall(modify(f"out{i}.usda"), env))
            if base_env is not None:
                times["base usdc"].append(wall(modify(f"base{i}.usdc", base_model), base_env))
        best = {k: min(v) for k, v in times.items() if v}
    floor = best["floor"]
    print(f"best of {args.rounds} interleaved runs (wall, interpreter start included)")
    print(f"  floor  python -c 'import pxr.Usd, numpy, scipy'   {floor:6.3f} s")
    for k in ("usdc", "usda", "base usdc"):
        if k in best:
            print(f"  modify, 3 variants, {k:<9s}                   {best[k]:6.3f} s   {best[k] / floor:5.2f}x floor")
    r = best["usdc"] / floor
    print(f"modify (.usdc) / floor: {r:.2f}x (goal <= {GOAL_RATIO}x: {'OK' if r <= GOAL_RATIO else 'OVER'}); "
          f".usda: {best['usda'] / floor:.2f}x")


if __name__ == "__main__":
    main()
