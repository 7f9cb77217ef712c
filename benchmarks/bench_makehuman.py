"""Times the MakeHuman import (base.obj parse, template build) and the population generator. Plain script.

Targets: base.obj parse well under 1 s; template build about 1 s; 60 bodies in a few
seconds. Also prints, per sex, the statistics the population must satisfy (stature
span and bounds, closest pair, slider correlation, and, when usdbody.method.anthropometry is
importable, the Hodgdon fat % span).
Run: python benchmarks/bench_makehuman.py [--source DIR] [--count 60] [--female-seed 1] [--male-seed 2]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import time

import numpy as np

from usdbody.makehuman.source import MakeHumanSource, build_template
from usdbody.makehuman.files import read_obj
from usdbody.makehuman.population import sample_population


def _best(f, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", default=os.environ.get("USDBODY_MAKEHUMAN", str(Path(__file__).resolve().parents[1] / "sample_assets" / "makehuman")))
    ap.add_argument("--count", type=int, default=60)
    ap.add_argument("--female-seed", type=int, default=1)
    ap.add_argument("--male-seed", type=int, default=2)
    args = ap.parse_args()

    t, mesh = _best(lambda: read_obj(os.path.join(args.source, "3dobjs", "base.obj")))
    print(f"read_obj base.obj: best {t:.3f} s ({len(mesh.points_obj)} vertices, {len(mesh.face_vertex_counts)} body faces)")
    for rig in ("game_engine", "default"):
        t, (tpl, rep) = _best(lambda: build_template(MakeHumanSource(args.source), rig))
        print(f"build_template {rig}: best {t:.3f} s from a fresh source ({rep.n_joints} joints, "
              f"dropped weight share {rep.dropped_weight_share:.5f})")

    try:
        from usdbody.method.anthropometry import measure
    except ImportError:
        measure = None
    src = MakeHumanSource(args.source)
    faces = (src.base_mesh().face_vertex_counts, src.base_mesh().face_vertex_indices)
    for sex, seed in (("female", args.female_seed), ("male", args.male_seed)):
        t0 = time.perf_counter()
        bs = sample_population(src, args.count, sex, seed)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        sample_population(src, args.count, sex, seed)
        cached = time.perf_counter() - t0
        st = 100 * np.ptp(bs.points[:, :, 1], axis=1)
        p = bs.points
        closest = min(np.linalg.norm(p[i] - p[:i], axis=2).mean(axis=1).min() for i in range(1, len(p)))
        h = np.array([q["macros"]["height"] for q in bs.provenance])
        w = np.array([q["macros"]["weight"] for q in bs.provenance])
        print(f"population {sex} seed {seed}: {args.count} bodies in {first:.2f} s (first, parses targets), "
              f"{cached:.2f} s (targets cached)")
        print(f"  stature {st.min():.1f}..{st.max():.1f} cm (median {np.median(st):.1f}); closest pair "
              f"{1000 * closest:.1f} mm mean vertex distance; corr(height, weight) {np.corrcoef(h, w)[0, 1]:+.2f}; "
              f"weight slider {w.min():.2f}..{w.max():.2f}")
        if measure is not None:
            m = measure(bs.points, *faces, bs.sexes)
            print(f"  fat % {m.fat_percent.min():.1f}..{m.fat_percent.max():.1f}; "
                  f"hip/waist {m.hip_waist_ratio.min():.2f}..{m.hip_waist_ratio.max():.2f}")


if __name__ == "__main__":
    main()
