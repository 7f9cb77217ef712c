"""`usdbody crowd` of 100 people on a LocalCluster of 2 worker processes, with the acceptance checks:
no two people within 5 mm RMS of each other; measured means within 0.25 SD of the requested ones and
SDs within 20 %; every file passes `usdbody validate`. Prints the wall time.

Run: python benchmarks/bench_crowd.py [--count 100] [--workers 2]
"""

import argparse
import csv
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import SAMPLE
from usdbody.cli import main
from usdbody.usdio import skel as skel_io
from usdbody.usdio.validate import validate_file

def bench():
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    ASK = {"fat_percent": (28.0, 4.0), "hip_waist_ratio": (1.47, 0.05), "stature_cm": (163.0, 7.0)}

    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        model = d / "female.usdc"
        assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples",
                     str(SAMPLE / "examples_female.usdc"), "--out", str(model)]) == 0
        t0 = time.perf_counter()
        assert main(["crowd", str(model), "--count", str(a.count), "--workers", str(a.workers), "--seed", "1",
                     "--set", *[f"{p}={m}±{s}" for p, (m, s) in ASK.items()],
                     "--variant", "heavy:fat_percent=36", "--out", str(d / "crowd")]) == 0
        wall = time.perf_counter() - t0
        rows = list(csv.DictReader(open(d / "crowd" / "index.csv")))
        pts = np.stack([skel_io.read_template(d / "crowd" / r["file"]).points for r in rows])
        flat = pts.reshape(len(pts), -1)
        sq = (flat ** 2).sum(1)
        dist2 = (sq[:, None] + sq[None] - 2 * flat @ flat.T) / pts.shape[1]
        closest = np.sqrt(np.clip(dist2[np.triu_indices(len(pts), 1)], 0, None)).min()
        print(f"crowd of {a.count} on {a.workers} workers: {wall:.1f} s; closest pair {closest * 1000:.1f} mm RMS "
              f"(target > 5 mm){'  OK' if closest > 0.005 else '  FAILS'}")
        for p, (m, s) in ASK.items():
            v = np.array([float(r[f"measured_{p}"]) for r in rows])
            dm, rs = abs(v.mean() - m) / s, v.std(ddof=1) / s - 1
            ok = dm <= 0.25 and abs(rs) <= 0.2
            print(f"  {p}: mean {v.mean():.4g} (asked {m}, {dm:.2f} SD off), SD {v.std(ddof=1):.3g} (asked {s}, "
                  f"{rs * 100:+.0f} %){'  OK' if ok else '  FAILS'}")
        t0 = time.perf_counter()
        bad = [r["file"] for r in rows if [f for f in validate_file(d / "crowd" / r["file"]) if f.severity == "error"]]
        print(f"validate: {len(rows) - len(bad)} of {len(rows)} files pass ({time.perf_counter() - t0:.1f} s)"
              + (f"; failing: {', '.join(bad[:5])}" if bad else ""))


if __name__ == "__main__":  # the worker processes re-import this file
    bench()
