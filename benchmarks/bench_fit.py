"""`usdbody fit` on N = 1000 bodies: at most 8 s, whole command (default model and --method linear). Plain script.

The 1000 women come from ``usdbody population --count 1000 --sex female --seed 1`` (generated
once per run, not timed; ``--source`` or ``$USDBODY_MAKEHUMAN`` for a full MakeHuman set, else
the bundled one). With git, the base commit's fit runs on the same set, interleaved, so the ratio
cancels the machine's load (the issue measured the base at 11.7-14.2 s on an idle machine).
Also times measuring, decomposition + PCA in-process on the bundled 60 women.
Run: python benchmarks/bench_fit.py [--count 1000] [--rounds 2] [--no-base]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import SAMPLE, report

GOAL_S = 8.0
ISSUE_BASE_S = (11.7, 14.2)


def run(cmd, env=None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=tempfile.gettempdir())
    return time.perf_counter() - t0


def in_process() -> None:
    from usdbody.method.anthropometry import measure
    from usdbody.method.bodyvector import decompose
    from usdbody.method.pca import GroupedPCA
    from usdbody.usdio import examples as examples_io
    from usdbody.usdio import skel as skel_io

    template = skel_io.read_template(SAMPLE / "template.usda")
    bodies = examples_io.read_examples(SAMPLE / "examples_female.usdc", template)
    t0 = time.perf_counter()
    measure(bodies.points, template.face_vertex_counts, template.face_vertex_indices, bodies.sexes)
    t1 = time.perf_counter()
    bv = decompose(template, bodies.points)
    t2 = time.perf_counter()
    GroupedPCA().fit(bv)
    t3 = time.perf_counter()
    report("measure 60 bodies", t1 - t0)
    report("decompose 60 bodies", t2 - t1)
    report("grouped PCA of 60 body vectors", t3 - t2)


def main() -> None:
    from _anchor import base_tree

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--source", default=os.environ.get("USDBODY_MAKEHUMAN", str(SAMPLE / "makehuman")))
    ap.add_argument("--no-base", action="store_true")
    args = ap.parse_args()
    in_process()
    tree = None if args.no_base else base_tree()
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        examples = d / f"female_{args.count}.usdc"
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "usdbody", "population", "--source", args.source, "--count",
                        str(args.count), "--sex", "female", "--seed", "1", "--template",
                        str(SAMPLE / "template.usda"), "--out", str(examples)], check=True, capture_output=True)
        print(f"generated {args.count} bodies in {time.perf_counter() - t0:.1f} s (not timed)")

        def fit(out, *extra):
            return [sys.executable, "-m", "usdbody", "fit", "--template", str(SAMPLE / "template.usda"),
                    "--examples", str(examples), "--out", str(d / out), *extra]

        now, linear, base = [], [], []
        for i in range(args.rounds):
            now.append(run(fit(f"m{i}.usdc")))
            # The paper's model: what the base commit fits (the default person model of issue 16
            # adds a cross-validated choice of its identity rank).
            linear.append(run(fit(f"l{i}.usdc", "--method", "linear")))
            if tree is not None:
                base.append(run(fit(f"b{i}.usdc"), dict(os.environ, PYTHONPATH=str(tree))))
    t = min(now)
    print(f"usdbody fit, N = {args.count}, whole command (default person model): {t:.2f} s (goal <= {GOAL_S:g} s: "
          f"{'OK' if t <= GOAL_S else 'OVER'})")
    t = min(linear)
    print(f"usdbody fit --method linear (the base commit's model): {t:.2f} s")
    if base:
        b = min(base)
        r = t / b
        print(f"  base commit: {b:.2f} s; linear now/base {r:.3f}x; idle-machine estimate "
              f"{r * ISSUE_BASE_S[0]:.1f}-{r * ISSUE_BASE_S[1]:.1f} s (goal ratio <= {GOAL_S / ISSUE_BASE_S[1]:.2f}"
              f"-{GOAL_S / ISSUE_BASE_S[0]:.2f})")


if __name__ == "__main__":
    main()
