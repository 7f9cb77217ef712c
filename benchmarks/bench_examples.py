"""Reading a 60-body correspondence set (target <= 1 s) and its size (target <= 15 MB).

Run: python benchmarks/bench_examples.py
"""

from _common import SAMPLE, best_of, report
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io

template = skel_io.read_template(SAMPLE / "template.usda")
for sex in ("female", "male"):
    path = SAMPLE / f"examples_{sex}.usdc"
    print(f"{path.name}: {path.stat().st_size / 2**20:.2f} MB (target <= 15 MB)")
    report(f"read {path.name} with topology checks", best_of(lambda: examples_io.read_examples(path, template), 3), 1.0)
