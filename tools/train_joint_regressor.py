"""Train the MakeHuman joint regressor and report its accuracy per joint on held-out bodies.

Usage: python tools/train_joint_regressor.py [--source sample_assets/makehuman] [--support 1000]
       [--ridge-mm 0.5] [--noise-mm 1.0]

Trains exactly as the importer does (``jointregressor.train_for_template``, or with
other --support / --ridge-mm values) and evaluates on bodies it never saw: the sample
sets (population generator, female seed 1 and male seed 2, 60 each, as in
sample_assets/), 120 more population bodies (seeds 1001, 2002) and 60 wide-range bodies
(seed 9700). Prints mean / p95 / worst per joint (mm) and the same
statistics with independent Gaussian vertex noise of --noise-mm added, which shows how
much the regressor amplifies surface noise.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from usdbody.method import jointregressor as jr
from usdbody.method.bodyvector import weighted_joints
from usdbody.makehuman.source import MakeHumanSource, build_template
from usdbody.makehuman.population import sample_population
from usdbody.types import BodySet

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", default=str(REPO / "sample_assets" / "makehuman"))
    ap.add_argument("--support", type=int, default=jr.DEFAULT_SUPPORT, help="vertices per joint")
    ap.add_argument("--ridge-mm", type=float, default=1e3 * np.sqrt(jr.DEFAULT_RIDGE),
                    help="vertex noise (mm) the fit should tolerate; ridge = noise^2")
    ap.add_argument("--noise-mm", type=float, default=1.0, help="noise added in the robustness check")
    args = ap.parse_args()

    source = MakeHumanSource(args.source)
    template, _ = build_template(source)
    t0 = time.perf_counter()
    if args.support == jr.DEFAULT_SUPPORT and np.isclose((1e-3 * args.ridge_mm) ** 2, jr.DEFAULT_RIDGE):
        reg, note = jr.train_for_template(source, template)
        print(note)
    else:
        train = jr.training_bodies(source, template)
        reg = jr.fit_joint_regressor(template, train, n_support=args.support, ridge=(1e-3 * args.ridge_mm) ** 2)
        print(f"trained on {len(train)} bodies, {args.support} vertices per joint, ridge {args.ridge_mm} mm")
    print(f"training time {time.perf_counter() - t0:.1f} s")

    sets = {
        "sample sets (F seed 1 + M seed 2)": [sample_population(source, 60, "female", 1, template=template),
                                              sample_population(source, 60, "male", 2, template=template)],
        "population (F seed 1001 + M seed 2002)": [sample_population(source, 60, "female", 1001, template=template),
                                                   sample_population(source, 60, "male", 2002, template=template)],
        "wide-range (seed 9700)": [jr.wide_bodies(source, template, 60, seed=9700)],
    }
    names = template.rig.joint_names
    weighted = weighted_joints(template)
    rng = np.random.default_rng(0)
    for label, parts in sets.items():
        bodies = jr._concat(parts)
        err = jr.joint_errors(reg, bodies)
        noisy = BodySet(bodies.names, bodies.sexes,
                        bodies.points + rng.normal(scale=1e-3 * args.noise_mm, size=bodies.points.shape),
                        (), bodies.reference_joints)
        err_n = jr.joint_errors(reg, noisy)
        acc, acc_n = jr.accuracy(template, err), jr.accuracy(template, err_n)
        print(f"\n{label}, {len(bodies)} bodies, {int(weighted.sum())} weighted joints:")
        print(f"  clean:            {jr.format_accuracy(acc)}")
        print(f"  + {args.noise_mm:g} mm noise:    {jr.format_accuracy(acc_n)}")
        print(f"  {'joint':<14}{'mean':>8}{'p95':>8}{'worst':>8}   (mm, clean){'':6}noisy worst")
        for j in np.argsort(-err.max(axis=0)):
            e = 1e3 * err[:, j]
            flag = "" if weighted[j] else "   (unweighted, not in the statistics)"
            print(f"  {names[j]:<14}{e.mean():8.2f}{np.percentile(e, 95):8.2f}{e.max():8.2f}"
                  f"{'':20}{1e3 * err_n[:, j].max():8.2f}{flag}")


if __name__ == "__main__":
    main()
