"""`usdbody population --count N`: N = 1000 within 15 s, and time per body at N = 1000 at most
1.5x that at N = 60 (linear in N). Plain script.

Each count runs as its own process (the command as a user runs it, interpreter start and writing
included) and is also timed in-process (``sample_population`` alone), both in the same run so the
machine's load cancels in the per-body ratio.
Run: python benchmarks/bench_population.py [--counts 60 1000] [--source DIR] [--repeat 1]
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

GOAL_S = 15.0  # N = 1000, whole command
GOAL_RATIO = 1.5  # time per body at the largest N over that at the smallest
FLOOR = [sys.executable, "-c", "import pxr.Usd, numpy, scipy"]
FLOOR_IDLE_S = 0.165  # the idle-machine figure for FLOOR: wall x FLOOR_IDLE_S / FLOOR now ~ idle wall


def _wall(cmd) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def command_wall(n: int, source: str, out: Path) -> float:
    cmd = [sys.executable, "-m", "usdbody", "population", "--source", source, "--count", str(n),
           "--sex", "female", "--seed", "1", "--template", str(SAMPLE / "template.usda"), "--out", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def in_process(n: int, source: str) -> float:
    from usdbody.makehuman.source import MakeHumanSource
    from usdbody.makehuman.population import sample_population
    from usdbody.usdio import skel as skel_io

    template = skel_io.read_template(SAMPLE / "template.usda")
    src = MakeHumanSource(source)
    sample_population(src, 2, "female", 1, template=template)  # warm the target cache
    t0 = time.perf_counter()
    sample_population(src, n, "female", 1, template=template)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[60, 1000])
    ap.add_argument("--source", default=os.environ.get("USDBODY_MAKEHUMAN", str(SAMPLE / "makehuman")))
    ap.add_argument("--repeat", type=int, default=1, help="best of this many runs per count")
    args = ap.parse_args()
    counts = sorted(args.counts)
    walls, inproc, floors = {}, {}, []
    with tempfile.TemporaryDirectory() as d:
        for n in counts:
            floors += [_wall(FLOOR) for _ in range(3)]
            walls[n] = min(command_wall(n, args.source, Path(d) / f"p{n}.usdc") for _ in range(args.repeat))
            floors += [_wall(FLOOR) for _ in range(3)]
            inproc[n] = min(in_process(n, args.source) for _ in range(args.repeat))
            print(f"population --count {n:5d}: command {walls[n]:7.2f} s ({walls[n] / n * 1000:6.2f} ms/body), "
                  f"sample_population {inproc[n]:7.2f} s ({inproc[n] / n * 1000:6.2f} ms/body)")
    lo, hi = counts[0], counts[-1]
    r_cmd = (walls[hi] / hi) / (walls[lo] / lo)
    r_in = (inproc[hi] / hi) / (inproc[lo] / lo)
    print(f"time per body at N = {hi} over N = {lo}: command {r_cmd:.2f}x, sample_population {r_in:.2f}x "
          f"(goal <= {GOAL_RATIO}x: {'OK' if max(r_cmd, r_in) <= GOAL_RATIO else 'OVER'})")
    load = min(floors) / FLOOR_IDLE_S
    if hi == 1000:
        idle = walls[hi] / load
        print(f"population --count 1000, whole command: {walls[hi]:.2f} s (goal <= {GOAL_S:g} s: "
              f"{'OK' if walls[hi] <= GOAL_S else 'OVER'}); the import floor ran {load:.2f}x its idle time, "
              f"so about {idle:.1f} s idle ({'OK' if idle <= GOAL_S else 'OVER'})")


if __name__ == "__main__":
    main()
