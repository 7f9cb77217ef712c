"""Large-sample fit: `fit --chunk-size` on N = 1,000 and 5,000 MakeHuman population bodies against the
in-memory `fit` at N = 1,000. Targets: peak RSS grows at most ~20 % from N = 1,000 to 5,000; the
chunked model's E(x) within 1e-6 relative of the in-memory model's at N = 1,000. Wall time per N.

Each fit runs in its own interpreter (its peak RSS is its own). The example sets are generated once
(`usdbody population`, a few minutes for 5,000 bodies) into --data, and reused when present.

Run: python benchmarks/bench_large_fit.py --data /tmp/large [--chunk 250]
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from _common import SAMPLE

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from usdbody.cli import main
rc = main(sys.argv[1:])
print(json.dumps({"rc": rc, "seconds": time.perf_counter() - t0,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def fit(argv):
    r = subprocess.run([sys.executable, "-c", CHILD, "fit", "--template", str(SAMPLE / "template.usda"),
                        "--method", "linear", *argv], capture_output=True, text=True)
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert doc["rc"] == 0, r.stderr[-2000:]
    return doc


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, type=Path)
    ap.add_argument("--chunk", type=int, default=250)
    a = ap.parse_args()
    a.data.mkdir(parents=True, exist_ok=True)
    sets = {"pop_a.usdc": (1000, 11), "pop_b.usdc": (4000, 12)}
    for name, (count, seed) in sets.items():
        if not (a.data / name).exists():
            subprocess.run([sys.executable, "-m", "usdbody", "population", "--count", str(count), "--sex", "female",
                            "--seed", str(seed), "--template", str(SAMPLE / "template.usda"),
                            "--out", str(a.data / name)], check=True)
    one, five = [str(a.data / "pop_a.usdc")], [str(a.data / "pop_a.usdc"), str(a.data / "pop_b.usdc")]
    runs = {
        "in-memory N=1000": fit(["--examples", *one, "--out", str(a.data / "mem1000.usdc")]),
        "chunked N=1000": fit(["--examples", *one, "--chunk-size", str(a.chunk), "--out", str(a.data / "chk1000.usdc")]),
        "chunked N=5000": fit(["--examples", *five, "--chunk-size", str(a.chunk), "--out", str(a.data / "chk5000.usdc")]),
    }
    for k, v in runs.items():
        print(f"{k:<20} wall {v['seconds']:7.1f} s   peak RSS {v['peak_rss_mb']:7.0f} MB")
    growth = runs["chunked N=5000"]["peak_rss_mb"] / runs["chunked N=1000"]["peak_rss_mb"] - 1
    print(f"chunked peak RSS growth 1000 -> 5000: {growth * 100:+.1f} % (target <= ~20 %)"
          f"{'  OK' if growth <= 0.2 else '  OVER'}")

    from usdbody.usdio import skel as skel_io
    from usdbody.usdio.model import read_model

    template = skel_io.read_template(SAMPLE / "template.usda")
    mem, chk = read_model(a.data / "mem1000.usdc")[0], read_model(a.data / "chk1000.usdc")[0]
    assert mem.pca_.n_components_ == chk.pca_.n_components_, (mem.pca_.n_components_, chk.pca_.n_components_)
    x = np.stack([mem.measurements_[p] for p in mem.parameter_names], axis=1)
    worst = 0.0
    for xi in x[::10]:
        e1, e2 = mem.synthesize(template, xi).points, chk.synthesize(template, xi).points
        worst = max(worst, float(np.linalg.norm(e2 - e1) / np.linalg.norm(e1)))
    print(f"E(x) of the chunked vs the in-memory model, N=1000, 100 bodies' x: max relative difference "
          f"{worst:.2e} (target <= 1e-6){'  OK' if worst <= 1e-6 else '  FAILS'}")


if __name__ == "__main__":
    main()
