"""`usdbody modify` writing 3 variants with a .usdc person model (target <= 1.0 s wall, interpreter start
included) and the compute per variant (decode + ground + rebind, target <= 5 ms in-process).

Run: python benchmarks/bench_modify.py
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import SAMPLE, best_of, report
from usdbody.bodyvector import rebind
from usdbody.cli import main
from usdbody.modifier import BodyModifier
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io
from usdbody.usdio.model import read_model

with tempfile.TemporaryDirectory() as d:
    d = Path(d)
    model_path = d / "female.usdc"
    assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples",
                 str(SAMPLE / "examples_female.usdc"), "--out", str(model_path)]) == 0
    model, _, _ = read_model(model_path)
    template = skel_io.read_template(SAMPLE / "template.usda")
    bodies = examples_io.read_examples(SAMPLE / "examples_female.usdc", template, names=["female_007"])
    from usdbody.commands.rig import rig_loaded
    from usdbody.usdio.bodies import LoadedBody

    rigged = rig_loaded(template, LoadedBody("female_007", "female", bodies.points[0]))
    mod = BodyModifier(model, template, rigged, "female")
    target = mod.source + np.array([6.0, 0.0, 0.0])

    def one_variant():
        shape = mod.shape_for(target)
        rebind(rigged, shape.points, shape.joints)

    report("modify + rebind one variant (compute)", best_of(one_variant, repeat=20, number=5), 0.005)
    report("  ... plus measuring the result", best_of(lambda: mod.variant("v", target), repeat=5))
    report("  ... measuring and holding the unnamed parameters",
           best_of(lambda: mod.variant("v", target, named={"fat_percent"}), repeat=5))
    cmd = [sys.executable, "-m", "usdbody", "modify", str(model_path), str(SAMPLE / "examples_female.usdc"),
           "--body", "female_007", "--variant", "heavy:fat_percent=35", "--variant", "slim:fat_percent=20",
           "--variant", "tall:stature_cm=175", "--out", str(d / "out.usda")]
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        walls.append(time.perf_counter() - t0)
    report("usdbody modify, 3 variants, new process (wall)", min(walls), 1.0)
