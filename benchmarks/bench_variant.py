"""One variant of one body: decode + measure + rebind at most 3 ms, with --exact at most 6 ms. Plain script.

The body is sample woman female_007 on a model fitted to the bundled 60 women; the variant asks
for fat % + 6. Anchors, measured in the same run: the base commit's code (``_anchor.BASE_COMMIT``)
doing the same, so the ratio cancels the machine's load; the issue's figures for the base on an
idle machine (13.2 ms, of which measuring 10.6 ms) turn that ratio into an idle-machine estimate.
Anny's forward pass (5.0 ms per body, the issue's outside reference) is not installed here.
Run: python benchmarks/bench_variant.py [--rounds 2] [--no-base]
"""

from __future__ import annotations

import argparse
import json
import sys

GOAL_MS = 3.0
GOAL_EXACT_MS = 6.0
ISSUE_BASE_MS = 13.2  # the issue's figure for the base commit, idle machine


def worker() -> None:
    import numpy as np

    from _anchor import module
    from _common import SAMPLE, best_of
    import usdbody
    from usdbody.commands.rig import rig_loaded

    rebind = module("usdbody.method.bodyvector").rebind
    BodyShapeModel = module("usdbody.method.model").BodyShapeModel
    BodyModifier = module("usdbody.method.modifier").BodyModifier
    measure_params = module("usdbody.method.modifier").measure_params
    from usdbody.usdio import examples as examples_io
    from usdbody.usdio import skel as skel_io
    from usdbody.usdio.bodies import LoadedBody

    template = skel_io.read_template(SAMPLE / "template.usda")
    examples = examples_io.read_examples(SAMPLE / "examples_female.usdc", template)
    model = BodyShapeModel().fit(template, examples)
    i = examples.names.index("female_007")
    rigged = rig_loaded(template, LoadedBody("female_007", "female", examples.points[i]))
    mod = BodyModifier(model, template, rigged, "female")
    target = mod.source + np.array([6.0 if p == "fat_percent" else 0.0 for p in model.parameter_names])
    shape = mod.shape_for(target)
    exact = mod.variant("v", target, exact=True)
    out = {
        "usdbody": usdbody.__file__,
        "variant_ms": 1e3 * best_of(lambda: mod.variant("v", target), repeat=10, number=10),
        "exact_ms": 1e3 * best_of(lambda: mod.variant("v", target, exact=True), repeat=10, number=5),
        "exact_iterations": exact.iterations,
        "decode_ms": 1e3 * best_of(lambda: mod.shape_for(target), repeat=10, number=10),
        "measure_ms": 1e3 * best_of(lambda: measure_params(model, template, shape.points, "female"), repeat=10,
                                    number=10),
        "rebind_ms": 1e3 * best_of(lambda: rebind(rigged, shape.points, shape.joints), repeat=10, number=10),
    }
    try:  # since issue 16, modify holds the parameters a variant does not name (more measuring)
        held = mod.variant("v", target, named={"fat_percent"})
        out["held_ms"] = 1e3 * best_of(lambda: mod.variant("v", target, named={"fat_percent"}), repeat=10, number=5)
        out["held_iterations"] = held.iterations
    except TypeError:
        pass
    print(json.dumps(out))


def main() -> None:
    from _anchor import base_tree, run_worker

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2, help="alternating runs of each side (best kept)")
    ap.add_argument("--no-base", action="store_true", help="skip the base commit's run")
    args = ap.parse_args()
    tree = None if args.no_base else base_tree()
    runs = {"now": [], "base": []}
    for _ in range(args.rounds):
        runs["now"].append(run_worker(__file__, None))
        if tree is not None:
            runs["base"].append(run_worker(__file__, tree))
    keys = ("variant_ms", "exact_ms", "decode_ms", "measure_ms", "rebind_ms")
    best = {side: {k: min(r[k] for r in rs) for k in keys} for side, rs in runs.items() if rs}
    iters = runs["now"][0]["exact_iterations"]
    print(f"one variant of female_007 (fat % + 6), best of {args.rounds} runs per side")
    print(f"{'':24s} {'now':>9s}" + (f" {'base':>9s} {'now/base':>9s}" if "base" in best else ""))
    for k in keys:
        line = f"{k[:-3]:24s} {best['now'][k]:7.2f} ms"
        if "base" in best:
            line += f" {best['base'][k]:7.2f} ms {best['now'][k] / best['base'][k]:8.3f}x"
        print(line)
    print(f"(--exact took {iters} iteration(s) after the first try)")
    if "held_ms" in runs["now"][0]:
        held = min(r["held_ms"] for r in runs["now"])
        print(f"as modify runs it, holding the parameters the variant does not name: {held:.2f} ms "
              f"({runs['now'][0]['held_iterations']} iteration(s))")
    v, e = best["now"]["variant_ms"], best["now"]["exact_ms"]
    print(f"decode + measure + rebind: {v:.2f} ms (goal <= {GOAL_MS:g} ms: {'OK' if v <= GOAL_MS else 'OVER'}); "
          f"--exact {e:.2f} ms (goal <= {GOAL_EXACT_MS:g} ms: {'OK' if e <= GOAL_EXACT_MS else 'OVER'})")
    if "base" in best:
        r = v / best["base"]["variant_ms"]
        re = e / best["base"]["variant_ms"]
        print(f"on an idle machine (ratio x the issue's {ISSUE_BASE_MS:g} ms for the base): {r * ISSUE_BASE_MS:.2f} ms, "
              f"--exact {re * ISSUE_BASE_MS:.2f} ms (goals: ratio <= {GOAL_MS / ISSUE_BASE_MS:.3f}, "
              f"--exact <= {GOAL_EXACT_MS / ISSUE_BASE_MS:.3f}: "
              f"{'OK' if r <= GOAL_MS / ISSUE_BASE_MS and re <= GOAL_EXACT_MS / ISSUE_BASE_MS else 'OVER'})")


if __name__ == "__main__":
    if "--worker" in sys.argv:
        worker()
    else:
        main()
