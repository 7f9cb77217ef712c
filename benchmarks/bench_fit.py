"""`usdbody fit` on the 60-body female set (target <= 10 s), decomposition + PCA (target <= 5 s).

Run: python benchmarks/bench_fit.py
"""

import tempfile
import time
from pathlib import Path

from _common import SAMPLE, report
from usdbody.bodyvector import decompose
from usdbody.cli import main
from usdbody.pca import GroupedPCA
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io

template = skel_io.read_template(SAMPLE / "template.usda")
bodies = examples_io.read_examples(SAMPLE / "examples_female.usdc", template)
t0 = time.perf_counter()
bv = decompose(template, bodies.points)
t1 = time.perf_counter()
GroupedPCA().fit(bv)
t2 = time.perf_counter()
report("decompose 60 bodies", t1 - t0)
report("grouped PCA of 60 body vectors", t2 - t1)
report("decompose + PCA", t2 - t0, 5.0)
with tempfile.TemporaryDirectory() as d:
    t0 = time.perf_counter()
    assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples", str(SAMPLE / "examples_female.usdc"),
                 "--out", str(Path(d) / "m.usdc")]) == 0
    report("usdbody fit (in-process, incl. reading and writing)", time.perf_counter() - t0, 10.0)
