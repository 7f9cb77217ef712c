"""Timings of body-vector decomposition and joint-regressor training on MakeHuman bodies.

Run: python benchmarks/bench_bodyvector.py [--source sample_assets/makehuman] [--repeat 5]

Prints: the template's one-off precomputation (design matrix + Cholesky factors),
decomposing one body (13380 vertices, 53 joints) with and without the regressor,
decomposing the 60-body sample sets (female seed 1, male seed 2) and fitting the
grouped PCA on them, reconstruction and rig_body, and the full regressor training
(``train_for_template``: generating the training bodies + fit + held-out check).

On a loaded machine OpenBLAS's threaded Cholesky can be 100x slower than single-threaded;
compare with ``OPENBLAS_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from usdbody.method import bodyvector as bvm
from usdbody.method import jointregressor as jr
from usdbody.makehuman.source import MakeHumanSource, build_template
from usdbody.makehuman.population import sample_population

REPO = Path(__file__).resolve().parents[1]


def timed(label: str, repeat: int, func):
    """Run func `repeat` times, print best and median wall time (ms), return the last result."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = func()
        times.append(time.perf_counter() - t0)
    print(f"{label:<58} best {1e3 * min(times):9.1f} ms   median {1e3 * float(np.median(times)):9.1f} ms")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", default=str(REPO / "sample_assets" / "makehuman"))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    source = MakeHumanSource(args.source)
    template, _ = build_template(source)
    t0 = time.perf_counter()
    reg, note = jr.train_for_template(source, template)
    print(f"train_for_template: {time.perf_counter() - t0:.2f} s\n  {note}")
    rigged = bvm.attach_regressor(template, reg)

    t0 = time.perf_counter()
    women = sample_population(source, 60, "female", 1, template=template)
    men = sample_population(source, 60, "male", 2, template=template)
    print(f"generating the sample sets (2 x 60 bodies): {time.perf_counter() - t0:.2f} s (not part of the fit)")

    for tpl, tag in ((rigged, "regressor"), (template, "no regressor")):
        bvm._CACHE.pop(tpl, None)  # measure the one-off precomputation
        timed(f"precompute design matrix + Cholesky ({tag})", 1, lambda: bvm.decompose(tpl, tpl.points))
        timed(f"decompose 1 body ({tag})", args.repeat * 4, lambda: bvm.decompose(tpl, women.points[0]))
        timed(f"decompose 60 bodies, batch ({tag})", args.repeat, lambda: bvm.decompose(tpl, women.points))
    timed("decompose 60 bodies one at a time (regressor)", args.repeat,
          lambda: [bvm.decompose(rigged, q) for q in men.points])

    try:
        from usdbody.method.pca import GroupedPCA
    except ImportError:
        GroupedPCA = None
    if GroupedPCA is not None:
        def decompose_and_pca():
            bv = bvm.decompose(rigged, women.points)
            return GroupedPCA().fit(bv)

        timed("decompose 60 bodies + GroupedPCA().fit", args.repeat, decompose_and_pca)

    bv = bvm.decompose(rigged, women.points)
    timed("reconstruct 60 bodies", args.repeat, lambda: bvm.reconstruct(rigged, bv))
    timed("rig_body 1 body", args.repeat, lambda: bvm.rig_body(rigged, women.points[0]))
    err = max(np.abs(bvm.reconstruct(rigged, bvm.decompose(rigged, s.points)) - s.points).max() for s in (women, men))
    print(f"reconstruction max |error| over 120 bodies: {err:.2e} m")


if __name__ == "__main__":
    main()
