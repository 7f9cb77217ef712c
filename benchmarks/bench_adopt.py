"""Times adopt-template's library steps on the Blender studio rig (targets: adopt 8 s, transfer of
60 bodies 0.5 s, measuring 60 bodies on the rig's topology 2 s). Plain script.

Rig: tests/fixtures/rig/char_rig.usdc (7,359 vertices, 53 joints); reference: the sample template.
Run: python benchmarks/bench_adopt.py [--repeat 3]
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import ROOT, SAMPLE, best_of, report

from usdbody.adopt.adopt import adopt
from usdbody.method.anthropometry import measure
from usdbody.method.landmarks import template_landmarks
from usdbody.usdio import skel as skel_io
from usdbody.usdio.examples import read_examples


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    rig = skel_io.read_template(ROOT / "tests" / "fixtures" / "rig" / "char_rig.usdc")
    ref = skel_io.read_template(SAMPLE / "template.usda")
    women = read_examples(SAMPLE / "examples_female.usdc")
    bodies = np.concatenate([women.points, read_examples(SAMPLE / "examples_male.usdc").points])
    result = {}

    def run_adopt():
        result["a"] = adopt(rig, ref, sex="female", bodies=bodies)

    report("adopt (registration, maps, landmarks, regressor refined on 120 bodies)", best_of(run_adopt, args.repeat),
           8.0)
    a = result["a"]
    report(f"transfer {len(women)} bodies onto the rig", best_of(lambda: a.from_reference(women.points), args.repeat),
           0.5)
    on_rig = a.from_reference(women.points)
    lm = template_landmarks(a.template)
    t = a.template
    report(f"measure {len(women)} bodies on the rig's topology",
           best_of(lambda: measure(on_rig, t.face_vertex_counts, t.face_vertex_indices, women.sexes, lm),
                   args.repeat), 2.0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
