"""`usdbody register` on ~150k-vertex scans of held-back bodies (target <= 120 s per scan), with accuracy.

Scans as in tests/test_register.py, remeshed at 3.7 mm (about 150k vertices). Times register_surface
(in-process, one BLAS thread, the prior already built) and the whole command on the first scan.

Run: python benchmarks/bench_register.py [N_BODIES] [PITCH_M]
"""

import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from _common import SAMPLE, report  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from usdbody.method.anthropometry import measure  # noqa: E402
from usdbody.cli import main  # noqa: E402
from usdbody.makehuman.source import MakeHumanSource  # noqa: E402
from usdbody.makehuman.population import sample_population  # noqa: E402
from usdbody.registration import fit_prior, register_surface  # noqa: E402
from usdbody.registration.synthetic import make_scan, raise_arms  # noqa: E402
from usdbody.usdio import examples as examples_io  # noqa: E402
from usdbody.usdio import skel as skel_io  # noqa: E402

n = int(sys.argv[1]) if len(sys.argv) > 1 else 3
pitch = float(sys.argv[2]) if len(sys.argv) > 2 else 0.0037
template = skel_io.read_template(SAMPLE / "template.usda")
prior = fit_prior(examples_io.read_examples(SAMPLE / "examples_female.usdc", template).points, 40)
truth = sample_population(MakeHumanSource(SAMPLE / "makehuman"), n, "female", 9001, template=template).points


def kabsch(a, b):
    ac, bc = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ac).T @ (b - bc))
    r = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return np.linalg.norm((a - ac) @ r + bc - b, axis=1)


times = []
with threadpool_limits(1), tempfile.TemporaryDirectory() as d:
    for i, body in enumerate(truth):
        shaped = raise_arms(template, body, 8.0) if i == n - 1 else body
        v, f, _, _ = make_scan(shaped, template.face_vertex_counts, template.face_vertex_indices,
                               np.random.default_rng(9001 + i), pitch=pitch)
        t0 = time.perf_counter()
        res = register_surface(template, v, f, prior)
        dt = time.perf_counter() - t0
        times.append(dt)
        e = kabsch(res.points, body)
        m = measure(np.stack([res.points, body]), template.face_vertex_counts, template.face_vertex_indices, "female")
        report(f"register_surface, {len(v)} scan vertices{' (arms +8 deg)' if i == n - 1 else ''}", dt, 120.0)
        print(f"    vertex error {1000 * e.mean():.1f} mm mean, {1000 * np.percentile(e, 95):.1f} mm p95; "
              f"stature {m.stature_cm[0] - m.stature_cm[1]:+.2f} cm, waist {100 * (m.waist_cm[0] / m.waist_cm[1] - 1):+.2f} %, "
              f"hip {100 * (m.hip_cm[0] / m.hip_cm[1] - 1):+.2f} %")
        if i == 0:
            scan_path = Path(d) / "scan.ply"
            trimesh.Trimesh(v, f, process=False).export(str(scan_path))
    t0 = time.perf_counter()
    assert main(["register", "--template", str(SAMPLE / "template.usda"), str(scan_path), "--out",
                 str(Path(d) / "set.usdc")]) == 0
    report("usdbody register, one scan (in-process, incl. reading, prior, writing)", time.perf_counter() - t0, 120.0)
report("register_surface, slowest scan", max(times), 120.0)
