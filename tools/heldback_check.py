"""Held-back check of the modifier on the same person at two weights (not part of the test suite).

For each of N new MakeHuman women (a seed the sample sets and tests never use), make the same
person at a low weight slider (0.1-0.3) and at a high one (0.7-0.9). Modify the low one toward the
high one's measured parameters and compare, by RMS vertex distance to the true high body:
  - leaving the body unchanged,
  - the paper's modifier (b' = E(x_trg) + (b - E(x_src))),
  - the average body E(x_trg) (synthesize).
The reported "explained" share is 1 - modifier error / unchanged error.

Run from the repository root:  python tools/heldback_check.py [N] [--exact]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from usdbody.cli import main
from usdbody.makehuman import MakeHumanSource
from usdbody.makehuman_population import body_from_provenance, sample_population
from usdbody.modifier import BodyModifier, measure_params
from usdbody.commands.rig import rig_loaded
from usdbody.usdio import skel as skel_io
from usdbody.usdio.bodies import LoadedBody
from usdbody.usdio.model import read_model

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_assets"
SEED = 4242


def rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


CONFIGS = {"default (uniform weights)": [], "calibrated, weights in [0.1, 10]": ["--calibrate", "--bounds", "0.1", "10"],
           "calibrated, least-norm (paper)": ["--calibrate"]}


def run(n: int = 20, exact: bool = False) -> dict:
    out = {}
    for label, extra in CONFIGS.items():
        out[label] = run_config(label, extra, n, exact)
    return out


def run_config(label, extra, n, exact) -> dict:
    import contextlib
    import io

    source = MakeHumanSource(SAMPLE / "makehuman")
    template = skel_io.read_template(SAMPLE / "template.usda")
    with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()), \
            contextlib.redirect_stderr(io.StringIO()):
        model_path = Path(d) / "female.usdc"
        assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples",
                     str(SAMPLE / "examples_female.usdc"), *extra, "--out", str(model_path)]) == 0
        model = read_model(model_path)[0]
    people = sample_population(source, n, "female", SEED, skew=0.0, template=template)
    rng = np.random.default_rng(SEED)
    rows = []
    for i, prov in enumerate(people.provenance):
        lo, hi = rng.uniform(0.1, 0.3), rng.uniform(0.7, 0.9)
        a = body_from_provenance(source, prov, weight=lo)
        b = body_from_provenance(source, prov, weight=hi)
        x_b = measure_params(model, template, b, "female")
        rigged = rig_loaded(template, LoadedBody(f"p{i}", "female", a))
        mod = BodyModifier(model, template, rigged, "female")
        if exact:
            shape_pts = mod.variant("t", x_b, exact=True).shape.points
        else:
            shape_pts = mod.shape_for(x_b).points
        avg = model.synthesize(template, x_b).points
        rows.append((rms(a, b), rms(shape_pts, b), rms(avg, b)))
    r = np.array(rows) * 1000
    out = {"unchanged_mm": r[:, 0].mean(), "modifier_mm": r[:, 1].mean(), "average_mm": r[:, 2].mean(),
           "explained": 1 - r[:, 1].mean() / r[:, 0].mean(), "n": n}
    print(f"{label}: held-back pairs: {n} women (seed {SEED}), weight slider 0.1-0.3 -> 0.7-0.9"
          f"{', --exact' if exact else ''}")
    print("  RMS vertex error to the true heavier body, mean over pairs:")
    print(f"    unchanged                {out['unchanged_mm']:6.2f} mm")
    print(f"    modifier                 {out['modifier_mm']:6.2f} mm   ({100 * out['explained']:.0f} % of the change explained)")
    print(f"    average body E(x_trg)    {out['average_mm']:6.2f} mm")
    print(f"  modifier better than unchanged on {int(np.sum(r[:, 1] < r[:, 0]))}/{n} pairs, "
          f"better than the average body on {int(np.sum(r[:, 1] < r[:, 2]))}/{n}")
    return out


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    run(int(args[0]) if args else 20, exact="--exact" in sys.argv)
