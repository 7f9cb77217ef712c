"""`usdbody batch`: 40 modify jobs with 3 variants each on a LocalCluster of 2 worker processes,
against the same jobs one after another in this process (same library path, model loaded once).
Target: batch at least 1.7x faster, the cluster's start-up included.

Run: python benchmarks/bench_batch.py [--jobs 40] [--workers 2]
"""

import argparse
import tempfile
import time
from pathlib import Path

from _common import SAMPLE
from usdbody.bulk.batch import load_shared, plan, run_batch, run_job
from usdbody.bulk.runner import dask_client
from usdbody.cli import main

ap = argparse.ArgumentParser()
ap.add_argument("--jobs", type=int, default=40)
ap.add_argument("--workers", type=int, default=2)
a = ap.parse_args()

if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        model = d / "female.usdc"
        assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples",
                     str(SAMPLE / "examples_female.usdc"), "--out", str(model)]) == 0
        lines = ["command,model,body,name,variants,out"]
        for i in range(a.jobs):
            lines.append(f"modify,{model},{SAMPLE / 'examples_female.usdc'},female_{i % 60:03d},"
                         f"heavy:fat_percent=30;slim:fat_percent=22;tall:stature_cm=165,job{i:03d}.usdc")
        manifest = d / "jobs.csv"
        manifest.write_text("\n".join(lines) + "\n")

        jobs, models, _ = plan(manifest, d / "seq")
        (d / "seq").mkdir()
        t0 = time.perf_counter()
        shared = load_shared(models)
        key = next(iter(shared))
        for j in jobs:
            assert j.error is None, j.error
            r = run_job({"row": j.row, "command": j.command, "name": j.name, "output": j.output, "argv": j.argv,
                         "model": j.model, "template": j.template, "digest": j.digest, "out_dir": str(d / "seq")},
                        shared[key])
            assert r["status"] == "ok", r
        sequential = time.perf_counter() - t0

        (d / "par").mkdir()
        t0 = time.perf_counter()
        with dask_client(workers=a.workers, dashboard=False) as c:
            t1 = time.perf_counter()
            summary = run_batch(manifest, d / "par", c)
        parallel = time.perf_counter() - t0
        assert summary["ok"] == a.jobs, summary
        same = all((d / "seq" / j.output).read_bytes() == (d / "par" / j.output).read_bytes() for j in jobs)
        print(f"{a.jobs} modify jobs x 3 variants: one process {sequential:.1f} s; batch on {a.workers} workers "
              f"{parallel:.1f} s ({parallel - (t1 - t0):.1f} s after the cluster's {t1 - t0:.1f} s start-up)")
        speedup = sequential / parallel
        print(f"speed-up {speedup:.2f}x (target >= 1.7x){'  OK' if speedup >= 1.7 else '  BELOW target'}; "
              f"outputs byte-identical: {same}")
