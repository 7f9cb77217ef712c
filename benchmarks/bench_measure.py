"""Times usdbody.method.anthropometry.measure on 60 MakeHuman bodies (target: at most 2 s). Plain script.

Bodies: 30 women and 30 men with random macro sliders (weight and muscle 0..1, adult ages,
heights 0.2..0.8), built from ``$USDBODY_MAKEHUMAN`` or the vendored sample_assets/makehuman.
Also times measuring one body at a time with a body model's fields (fat %, hip/waist, stature),
as ``usdbody modify`` measures each variant (best of many calls; target: at most 4 ms).
Run: python benchmarks/bench_measure.py [--bodies 60] [--repeat 3] [--seed 0] [--single 200]
(--bodies above 64 measures in several chunks, as ``fit`` does.)
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import time

import numpy as np

from usdbody.method.anthropometry import MEASUREMENT_FIELDS, measure
from usdbody.method.landmarks import load_landmarks
from usdbody.makehuman.source import MakeHumanSource, Macros


def population(source: MakeHumanSource, n: int, seed: int):
    """n bodies alternating female/male: points (n, n_body, 3), sexes (n,) tuple."""
    rng = np.random.default_rng(seed)
    n_body = source.base_mesh().n_body
    pts, sexes = [], []
    for i in range(n):
        g = float(i % 2)
        m = Macros(gender=g, age=rng.uniform(0.5, 0.8), muscle=rng.uniform(0, 1), weight=rng.uniform(0, 1),
                   height=rng.uniform(0.2, 0.8), proportions=rng.uniform(0, 1))
        pts.append(source.body_points(m)[:n_body])
        sexes.append("male" if g else "female")
    return np.array(pts), tuple(sexes)


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bodies", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--single", type=int, default=200, help="calls per body for the one-body timing (0: skip)")
    args = ap.parse_args()
    src = MakeHumanSource(os.environ.get("USDBODY_MAKEHUMAN", str(Path(__file__).resolve().parents[1] / "sample_assets" / "makehuman")))
    mesh = src.base_mesh()
    t0 = time.perf_counter()
    pts, sexes = population(src, args.bodies, args.seed)
    print(f"generated {len(pts)} bodies in {time.perf_counter() - t0:.2f} s (not part of the timing)")
    lm = load_landmarks()
    t0 = time.perf_counter()
    m = measure(pts, mesh.face_vertex_counts, mesh.face_vertex_indices, sexes, lm)
    print(f"measure, first call (builds region edge tables): {time.perf_counter() - t0:.3f} s")
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        m = measure(pts, mesh.face_vertex_counts, mesh.face_vertex_indices, sexes, lm)
        times.append(time.perf_counter() - t0)
    best = min(times)
    print(f"measure, {len(pts)} bodies x {len(lm.girths)} girths: best {best:.3f} s, "
          f"median {np.median(times):.3f} s over {args.repeat} runs "
          f"({'within' if best <= 2.0 else 'OVER'} the 2 s target)")
    if args.single:
        fields = ("fat_percent", "hip_waist_ratio", "stature_cm")
        for sex in ("female", "male"):
            i = sexes.index(sex)
            one = lambda: measure(pts[i][None], mesh.face_vertex_counts, mesh.face_vertex_indices, [sex], lm,
                                  fields=fields)
            for _ in range(10):  # the band for this body's cuts is built on the first call
                one()
            best = min(_timed(one) for _ in range(args.single))
            print(f"measure one {sex} body ({', '.join(fields)}): best {1e3 * best:.2f} ms over {args.single} calls "
                  f"({'within' if best <= 4e-3 else 'OVER'} the 4 ms target)")
    fem = np.array(sexes) == "female"
    for f in MEASUREMENT_FIELDS:
        c = m.column(f)
        print(f"  {f:16s} women {c[fem].min():7.2f}..{c[fem].max():7.2f}   men {c[~fem].min():7.2f}..{c[~fem].max():7.2f}")


if __name__ == "__main__":
    main()
