"""`usdbody batch`: 40 modify jobs with 3 variants each on a LocalCluster of 2 worker processes,
against the same jobs one after another in this process (same library path, model loaded once).

Target: at least 1.7x faster on a running cluster (workers up and warm, as a farm reached with
--scheduler is). The cold figure, which adds the cluster's start-up and the workers' first imports,
is printed beside it, and so is the machine's own ceiling: the same jobs split between two plain
worker processes (multiprocessing, no Dask), warm, so a shortfall can be told from the machine's.
The two sides alternate round by round (a shared host's speed drifts by some 10 % over minutes);
the best of each side is compared, and every round's own ratio is printed too.

Run: python benchmarks/bench_batch.py [--jobs 40] [--workers 2] [--repeat 3]
"""

import argparse
import multiprocessing
import os
import tempfile
import time
from pathlib import Path

# The one-process side runs with the workers' USD setting too (usdbody.threads.worker_env: the pool
# held to one thread, which also makes one process faster), so the speed-up is against the faster
# sequential run. Set before usdbody loads pxr; checked against worker_env below.
os.environ.update({"PXR_WORK_THREAD_LIMIT": "1", "TF_ENV_SETTING_ALERTS_ENABLED": "0"})

from _common import SAMPLE  # noqa: E402
from usdbody.threads import worker_env  # noqa: E402
from usdbody.bulk.batch import load_shared, plan, run_batch, run_job  # noqa: E402
from usdbody.bulk.runner import dask_client  # noqa: E402
from usdbody.cli import main  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--jobs", type=int, default=40)
ap.add_argument("--workers", type=int, default=2)
ap.add_argument("--repeat", type=int, default=3, help="rounds of both sides; the best of each is kept")
a = ap.parse_args()


def sequential(manifest, out):
    """Seconds to run every row one after another in this process, the model read once."""
    out.mkdir()
    t0 = time.perf_counter()
    jobs, models, _ = plan(manifest, out)
    shared = load_shared(models)
    key = next(iter(shared))
    for j in jobs:
        assert j.error is None, j.error
        r = run_job(_payload(j, out), shared[key])
        assert r["status"] == "ok", r
    return time.perf_counter() - t0, jobs, shared[key]


def _payload(j, out):
    return {"row": j.row, "command": j.command, "name": j.name, "output": j.output, "argv": j.argv,
            "model": j.model, "template": j.template, "digest": j.digest, "out_dir": str(out)}


def _plain_share(args):
    """One plain process's share of the jobs: seconds for them all."""
    payloads, shared = args
    t0 = time.perf_counter()
    for p in payloads:
        assert run_job(p, shared)["status"] == "ok"
    return time.perf_counter() - t0


def plain_processes(jobs, shared, out, n):
    """Seconds for ``n`` warm plain processes to run the jobs, split evenly (the machine's ceiling)."""
    out.mkdir()
    (out / "warm").mkdir()
    with multiprocessing.get_context("spawn").Pool(n) as pool:
        pool.map(_plain_share, [([_payload(jobs[0], out / "warm")], shared)] * n)  # imports, caches
        t0 = time.perf_counter()
        pool.map(_plain_share, [([_payload(j, out) for j in jobs[k::n]], shared) for k in range(n)])
        return time.perf_counter() - t0


def batch(manifest, out, client):
    out.mkdir()
    t0 = time.perf_counter()
    summary = run_batch(manifest, out, client)
    assert summary["ok"] == a.jobs, summary
    return time.perf_counter() - t0


if __name__ == "__main__":
    assert all(os.environ[k] == v for k, v in worker_env().items()), "the workers' settings changed"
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

        # The two sides alternate, round by round, so both sample the same spells of a shared
        # host's noise; the cluster (and its cold first batch) comes first.
        seq, warm = [], []
        t0 = time.perf_counter()
        with dask_client(workers=a.workers, dashboard=False) as c:
            started = time.perf_counter() - t0
            cold = started + batch(manifest, d / "cold", c)
            for k in range(a.repeat):
                s, jobs, shared = sequential(manifest, d / f"seq{k}")
                seq.append(s)
                warm.append(batch(manifest, d / f"warm{k}", c))
        ceiling = min(plain_processes(jobs, shared, d / f"plain{k}", a.workers) for k in range(a.repeat))
        same = all((d / "seq0" / j.output).read_bytes() == (d / out / j.output).read_bytes()
                   for j in jobs for out in ("cold", "warm0"))
        s, w = min(seq), min(warm)
        print(f"{a.jobs} modify jobs x 3 variants: one process {s:.2f} s; on {a.workers} running workers "
              f"{w:.2f} s; cold {cold:.2f} s (the cluster's start-up {started:.2f} s, then the first batch)")
        speedup = s / w
        print(f"speed-up on a running cluster {speedup:.2f}x, best against best (target >= 1.7x)"
              f"{'  OK' if speedup >= 1.7 else '  BELOW target'}; round by round "
              f"{', '.join(f'{x / y:.2f}x' for x, y in zip(seq, warm))}; cold {s / cold:.2f}x; "
              f"outputs byte-identical: {same}")
        print(f"the machine's ceiling, {a.workers} plain processes without Dask: {ceiling:.2f} s, "
              f"{s / ceiling:.2f}x")
