"""``usdbody evaluate``: how good a model is on your own bodies (cross-validation, parameter errors, identity test)."""

from __future__ import annotations

NAME = "evaluate"
HELP = "measure a model's errors on your data: cross-validated E(x) per region, parameter errors, identity test"
DESCRIPTION = """Tell how good a model from `usdbody fit` is on bodies of your own:

--examples SET   cross-validation: the model is refitted (same settings, same chosen method) without
                 each fold and the average body E(x) of every held-out body is compared with the body
                 (RMS vertex error per region: head, torso, arms, hands, legs, feet, by the skin joint
                 that carries each vertex most). Leave-one-out up to 120 bodies, else 10-fold
                 (--folds). Then the parameter test: the first --param-bodies bodies are modified by
                 +1 sample SD of each parameter alone, and the measured change is compared with the
                 requested one, once as the model decodes it and once with modify's holding of the
                 parameters a variant does not name.
--pairs A B      the identity test: the same people in two states (matched by body name, else by
                 order). Each A body is modified toward its B body's measured parameters and compared
                 with B: RMS to the truth for the modifier, for leaving it unchanged and for the
                 average body E(x) (as tools/heldback_check.py does on MakeHuman twins).

--out DIR writes evaluation.json, and error_map.png / pairs_error_map.png (where on the body the
error lives; needs matplotlib, the plots extra). --json prints the same JSON instead of the text.

example:
  usdbody evaluate female_model.usdc --examples examples_female --out female_eval
  usdbody evaluate female_model.usdc --pairs light.usdc heavy.usdc --json"""

LOO_MAX = 120


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("model", metavar="MODEL", help="model asset from `usdbody fit`")
    p.add_argument("--examples", metavar="SET", type=input_path,
                   help="correspondence set (or a sample's name) for cross-validation and the parameter test")
    p.add_argument("--pairs", nargs=2, metavar=("A_SET", "B_SET"), type=input_path,
                   help="the same people in two states")
    p.add_argument("--folds", type=int, metavar="K", help=f"k-fold instead of leave-one-out (default: LOO up to "
                                                          f"{LOO_MAX} bodies, else 10)")
    p.add_argument("--param-bodies", type=int, default=10, metavar="N",
                   help="bodies used in the parameter test (default 10; 0 skips it)")
    p.add_argument("--exact", action="store_true", help="identity test with modify --exact")
    p.add_argument("--template", metavar="T", type=input_path,
                   help="template asset (default: the one the model references)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--out", metavar="DIR", help="write evaluation.json and the error maps here")


def run(args) -> int:


    from ..errors import ParameterError
    from ..usdio import examples as examples_io
    from .modify import load_model_and_template

    if not args.examples and not args.pairs:
        raise ParameterError("evaluate needs --examples SET and/or --pairs A_SET B_SET")
    if args.folds is not None and args.folds < 2:
        raise ParameterError(f"--folds {args.folds}: expected at least 2")
    if args.param_bodies < 0:
        raise ParameterError(f"--param-bodies {args.param_bodies}: expected 0 or more")
    model, template, _ = load_model_and_template(args.model, args.template)
    examples = examples_io.read_examples(args.examples, template) if args.examples else None
    pairs = None
    if args.pairs:
        a, b = (examples_io.read_examples(p, template) for p in args.pairs)
        pairs = _match(a, b, args.pairs)
    if not args.out:
        return _evaluate(args, model, template, examples, pairs, None)
    from ..atomic import output_folder_run
    from .report import output_folder  # the report command's folder rules

    with output_folder_run(args.out):  # a failed run leaves no folder or file behind
        return _evaluate(args, model, template, examples, pairs, output_folder(args.out))


def _evaluate(args, model, template, examples, pairs, out) -> int:
    import json
    import sys

    import numpy as np

    from ..errors import InputError

    result = {"model": str(args.model), "method": model.method_,
              "identity_rank": model.person_.k if model.person_ is not None else 0}
    maps = []
    if examples is not None:
        if len(examples) < len(model.parameter_names) + 3:
            raise InputError(f"{args.examples}: {len(examples)} bodies are too few to cross-validate "
                             f"{len(model.parameter_names)} parameters")
        result["cross_validation"], per_vertex = _cross_validation(model, template, examples, args.folds)
        maps.append(("error_map.png", examples.points.mean(axis=0), per_vertex,
                     f"cross-validated E(x) error ({result['cross_validation']['folds']}), "
                     f"{len(examples)} bodies"))
        if args.param_bodies:
            result["parameters"] = _parameters(model, template, examples, args.param_bodies)
    if pairs is not None:
        result["pairs"], per_vertex = _pairs(model, template, pairs, args.exact)
        maps.append(("pairs_error_map.png", np.mean([q for _, _, q, _ in pairs], axis=0),
                     per_vertex, f"identity test: modifier error, {len(pairs)} pairs"))
    if out is not None:
        from ..atomic import write_text
        from ..render import plots

        why = plots.unavailable()
        result["maps"] = []
        for name, pts, err, title in maps:
            if why is None:
                plots.plot_error_map(pts, err, out / name, title)
                result["maps"].append(name)
        if why is not None:
            result["maps_skipped"] = why
        write_text(out / "evaluation.json", json.dumps(result, indent=2, sort_keys=True) + "\n")
    if args.json:
        json.dump(result, sys.stdout, indent=2, sort_keys=True)
        print()
    else:
        print(text(result))
        if out is not None:
            print(f"  wrote {out / 'evaluation.json'}" + "".join(f", {out / n}" for n in result["maps"]))
            if "maps_skipped" in result:
                print(f"  skipped the error maps: {result['maps_skipped']}")
    return 0


def _match(a, b, paths):
    """[(name, sex, a_points, b_points)] pairing A and B by name, else by order."""
    from ..errors import InputError

    if set(a.names) == set(b.names):
        order = [b.names.index(n) for n in a.names]
    elif len(a) == len(b):
        order = list(range(len(b)))
    else:
        raise InputError(f"{paths[1]}: {len(b)} bodies with other names than the {len(a)} of {paths[0]}; "
                         f"pairs need the same names or the same count")
    out = []
    for i, j in enumerate(order):
        if a.sexes[i] != b.sexes[j]:
            raise InputError(f"{paths[1]}: {b.names[j]} is {b.sexes[j]}, its pair {a.names[i]} is {a.sexes[i]}")
        out.append((a.names[i], a.sexes[i], a.points[i], b.points[j]))
    return out


def _cross_validation(model, template, examples, folds):
    import numpy as np

    from ..method.anthropometry import MEASUREMENT_FIELDS, measure
    from ..method.bodyvector import decompose
    from ..method.evaluation import cross_validated_average, region_rms, vertex_regions

    n = len(examples)
    folds = folds if folds is not None else (None if n <= LOO_MAX else 10)
    m = measure(examples.points, template.face_vertex_counts, template.face_vertex_indices, examples.sexes,
                model.landmarks_, names=examples.names)
    meas = {f: np.array(m.column(f), dtype=np.float64) for f in MEASUREMENT_FIELDS}
    bv = decompose(template, examples.points)
    sq = cross_validated_average(model, template, examples.points, bv, meas, examples.names, examples.sexes, folds)
    names, labels = vertex_regions(template)
    per_body = region_rms(sq, labels, len(names))  # (n, r + 1)
    pooled = region_rms(sq.mean(axis=0), labels, len(names))
    return ({"folds": "leave-one-out" if folds is None or folds >= n else f"{folds}-fold", "n_bodies": n,
             "regions_mm": {r: 1000 * float(v) for r, v in zip(names + ("body",), pooled)},
             "per_body_mm": {b: 1000 * float(v) for b, v in zip(examples.names, per_body[:, -1])}},
            np.sqrt(sq.mean(axis=0)))


def _parameters(model, template, examples, count):
    import numpy as np

    from ..method.bodyvector import rig_body
    from ..method.evaluation import parameter_errors
    from ..method.modifier import BodyModifier

    step = np.array([p.std for p in model.parameters_])
    one, held = [], []
    for i in range(min(count, len(examples))):
        rigged = rig_body(template, examples.points[i], name="body").replace(info={"sex": examples.sexes[i]})
        mod = BodyModifier(model, template, rigged, examples.sexes[i], allow_other_sex=True)
        e = parameter_errors(mod, step)
        one.append(e["one_shot"])
        held.append(e["held"])
    one, held = np.array(one), np.array(held)
    names = model.parameter_names
    out = {}
    for i, p in enumerate(names):
        others = [j for j in range(len(names)) if j != i]
        out[p] = {"step": float(step[i]), "bodies": len(one),
                  "error_mean_abs": float(np.mean(np.abs(one[:, i, i]))),
                  "error_mean": float(np.mean(one[:, i, i])),
                  "drift_of_others_mean_abs": {names[j]: float(np.mean(np.abs(one[:, i, j]))) for j in others},
                  "held_drift_of_others_mean_abs": {names[j]: float(np.mean(np.abs(held[:, i, j]))) for j in others}}
    return out


def _pairs(model, template, pairs, exact):
    import numpy as np

    from ..method.evaluation import identity_test

    rows = [identity_test(model, template, a, b, sex, name, exact=exact) for name, sex, a, b in pairs]
    arr = np.array([[r.unchanged, r.modifier, r.average] for r in rows]) * 1000
    sq = [r.sq_error for r in rows]
    return ({"n_pairs": len(rows), "unchanged_mm": float(arr[:, 0].mean()), "modifier_mm": float(arr[:, 1].mean()),
             "average_mm": float(arr[:, 2].mean()), "ratio": float(arr[:, 1].mean() / arr[:, 0].mean()),
             "ratio_per_pair_sd": float(np.std(arr[:, 1] / arr[:, 0])),
             "better_than_unchanged": int(np.sum(arr[:, 1] < arr[:, 0])),
             "ground_offset_mm_mean": 1000 * float(np.mean([r.ground_offset for r in rows])),
             "measured_error_mean": {p: float(np.mean([r.measured_error[i] for r in rows]))
                                     for i, p in enumerate(model.parameter_names)},
             "rows": [{"name": r.name, "unchanged_mm": 1000 * r.unchanged, "modifier_mm": 1000 * r.modifier,
                       "average_mm": 1000 * r.average, "ground_offset_mm": 1000 * r.ground_offset} for r in rows]},
            np.sqrt(np.mean(sq, axis=0)))


def text(result) -> str:
    lines = [f"{result['model']}: {result['method']} model"
             + (f" (identity rank {result['identity_rank']})" if result["identity_rank"] else "")]
    cv = result.get("cross_validation")
    if cv:
        lines.append(f"  {cv['folds']} error of the average body E(x) over {cv['n_bodies']} bodies (RMS, mm):")
        lines.append("    " + "  ".join(f"{r} {v:.2f}" for r, v in cv["regions_mm"].items()))
    ps = result.get("parameters")
    if ps:
        lines.append("  asking for +1 SD of one parameter (measured minus requested, mean |error|):")
        for p, e in ps.items():
            drift = ", ".join(f"{q} {v:.3g}" for q, v in e["drift_of_others_mean_abs"].items())
            held = ", ".join(f"{q} {v:.3g}" for q, v in e["held_drift_of_others_mean_abs"].items())
            lines.append(f"    {p:<16} +{e['step']:.3g}: error {e['error_mean_abs']:.3g} (mean {e['error_mean']:+.3g}); "
                         f"others drift {drift}; held by modify {held}  [{e['bodies']} bodies]")
    pr = result.get("pairs")
    if pr:
        lines.append(f"  identity test on {pr['n_pairs']} pairs (RMS to the true second state, mean over pairs):")
        lines.append(f"    unchanged {pr['unchanged_mm']:.2f} mm, modifier {pr['modifier_mm']:.2f} mm "
                     f"({pr['ratio']:.2f} x unchanged, per-pair SD {pr['ratio_per_pair_sd']:.2f}; better on "
                     f"{pr['better_than_unchanged']}/{pr['n_pairs']}), average body {pr['average_mm']:.2f} mm")
        lines.append(f"    ground offset {pr['ground_offset_mm_mean']:+.2f} mm; measured minus target "
                     + ", ".join(f"{p} {v:+.3g}" for p, v in pr["measured_error_mean"].items()))
    return "\n".join(lines)
