"""``usdbody fit``: measure, decompose, PCA, calibrate and regress: the body-shape model asset."""

from __future__ import annotations

NAME = "fit"
HELP = "fit the body-shape model (PCA + calibrated weighted regression, person-dependent terms) on example bodies"
DESCRIPTION = """Fit the paper's modifier model on a correspondence set: measure every body, decompose
it into a body vector (joint translation and scale through the skinning, plus displacements), fit
a PCA per component group, calibrate the sample weights (Deville-Sarndal) and regress every PCA
coefficient on the parameters by weighted least squares.

The model that `modify` uses (--method): `person` (the default) lets stature alone move the
joints, and lets the slopes depend on the person through parameter x identity interactions whose
rank is chosen by 10-fold cross-validation on the examples (rank 0, no interactions, when they do
not pay). `linear` is the paper's model, every coefficient linear in every parameter. The summary
prints the cross-validated error of both; on held-back MakeHuman twins the person model changes
one person with about 0.43-0.50 of the unchanged error against 0.60-0.77 for the paper's (README).

--calibrate reweights the sample first (the paper's section 4). Alone it uses the paper's constraint
'stature_cm~fat_percent=0' (stature and fat % uncorrelated in the weighted sample); it also takes
'RESPONSE~REGRESSOR=SLOPE' (optionally '@INTERCEPT'), and repeats for several constraints. Without
--calibrate every example weighs 1. On skewed samples the least-norm weights can be negative
(warned); --bounds keeps them in a range. Calibration matters most for single-parameter models,
whose slopes would otherwise absorb the sample's correlations; with several parameters the
regression separates them anyway, and strongly unequal weights add variance (see the README).

--pairs A_SET B_SET learns the change of shape from the same people in two states (a studio's
before/after scans of one actor): two correspondence sets with the same body names, person i in
state A and in state B. E(x) (synthesize, report) still comes from --examples; the change that
`modify` applies, Δc = S·Δx (PCA coefficients against the measured parameter change), is fitted
within people (first differences, no intercept: no change asked, no change made), optionally with
slopes that follow the person's identity coordinates. Only the directions of parameter change
that the pairs span are learned from them (an RMS change of at least 0.5 of the examples' SDs
along the direction; in weight-change pairs, fat % and hip/waist moving together); the rest of a
change (hip/waist alone, stature) keeps the slopes learned across people. Cross-validation over
folds of people (--folds) keeps the pairs' change or the one learned across people; the summary
prints both errors, the choice and the pairs' regression statistics (coefficient, SE, t, p per
term; F per response), and the model asset stores them. On held-back MakeHuman twins, 60 training
pairs per sex bring the change to about 0.38 (women) and 0.42 (men) of the unchanged error on
validation twins, against 0.45 and 0.50 without (README, Limits of the method). --pairs needs
--method person.

--chunk-size N reads, checks, measures and decomposes N bodies at a time and fits the PCA by
randomised subspace iteration over body vectors spilled to a temporary folder (--scratch), so
memory is bounded by the chunk, not by the sample; --examples then takes several files. The result
equals the in-memory fit to round-off (E(x) within 1e-9 relative on the sample sets; README).

example:
  usdbody fit --template template --examples examples_female --out female_model.usdc
  usdbody fit ... --calibrate --bounds 0.1 10 --out female_calibrated.usdc
  usdbody fit --template template --examples scans_a.usdc scans_b.usdc --chunk-size 250 --out big.usdc
  usdbody fit --template template --examples examples_male --pairs before.usdc after.usdc --out male_model.usdc"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("--template", required=True, metavar="T", type=input_path,
                   help="template asset (or the sample name template)")
    p.add_argument("--examples", required=True, metavar="E", type=input_path, nargs="+",
                   help="correspondence set (or a sample name: examples_female, examples_male); "
                        "several with --chunk-size")
    p.add_argument("--params", nargs="+", metavar="NAME", default=None,
                   help="regression parameters (default: fat_percent hip_waist_ratio stature_cm)")
    p.add_argument("--calibrate", action="append", nargs="?", const="stature_cm~fat_percent=0", metavar="SPEC",
                   help="calibrate the sample weights (alone: 'stature_cm~fat_percent=0'; repeatable)")
    p.add_argument("--bounds", nargs=2, type=float, metavar=("LO", "HI"),
                   help="keep calibration weights in [LO, HI] (bounded variant, e.g. 0.1 10)")
    p.add_argument("--variance", type=float, default=0.99, help="PCA explained variance per group (default 0.99)")
    p.add_argument("--max-components", type=int, default=25, help="PCA components per group cap (default 25)")
    p.add_argument("--method", choices=("person", "linear"), default="person",
                   help="person (default): joints follow stature alone, slopes follow the person (parameter x "
                        "identity terms, rank by cross-validation); linear: the paper's model")
    p.add_argument("--joint-params", nargs="+", metavar="NAME",
                   help="person model: the parameters that move the joints (default: stature_cm)")
    p.add_argument("--ranks", nargs="+", type=int, metavar="K", default=None,
                   help="identity ranks to cross-validate (default 0 1 2 3 4 6 8; 0 = no interactions)")
    p.add_argument("--folds", type=int, default=10, metavar="K", help="cross-validation folds (default 10)")
    p.add_argument("--pairs", nargs=2, metavar=("A_SET", "B_SET"), type=input_path,
                   help="learn the modifier's change from the same people in two states (sets with the same "
                        "body names); cross-validated against the change learned across people")
    p.add_argument("--prune", type=float, metavar="P", help="set slopes with p-value above P to 0")
    p.add_argument("--chunk-size", type=int, metavar="N",
                   help="large samples: N bodies in memory at a time, PCA on chunks (several --examples allowed)")
    p.add_argument("--scratch", metavar="DIR", help="--chunk-size: folder for the spilled body vectors (default: TMPDIR)")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    p.add_argument("--out", required=True, metavar="MODEL", help="output .usda/.usdc")
    from ..jsonout import add_json_argument

    add_json_argument(p)


def run(args) -> int:
    import time

    import numpy as np

    from ..errors import ParameterError
    from ..method.model import BodyShapeModel
    from ..method.regression import DEFAULT_PARAMETERS
    from ..usdio import examples as examples_io
    from ..usdio import skel as skel_io
    from ..usdio.model import write_model
    from ..usdio.stage import protect_inputs
    from ..usdio.stage import check_output_path

    out = check_output_path(args.out)
    protect_inputs(out, args.template, *args.examples, *(args.pairs or ()))
    if args.pairs and args.method != "person":
        raise ParameterError("--pairs needs --method person (--method linear is the paper's model, its change "
                             "learned across people)")
    if args.chunk_size is not None and args.chunk_size < 2:
        raise ParameterError(f"--chunk-size {args.chunk_size}: must be at least 2")
    if len(args.examples) > 1 and args.chunk_size is None:
        raise ParameterError(f"--examples: {len(args.examples)} files need --chunk-size (the chunked fit)")
    if args.scratch and args.chunk_size is None:
        raise ParameterError("--scratch needs --chunk-size")
    examples = args.examples[0]
    t0 = time.perf_counter()

    from ..progress import Steps

    cal = tuple(args.calibrate) if args.calibrate and [c.lower() for c in args.calibrate] != ["none"] else None
    if args.bounds and cal is None:
        raise ParameterError("--bounds needs --calibrate")
    model = BodyShapeModel(parameters=tuple(args.params or DEFAULT_PARAMETERS), variance=args.variance,
                           max_components=args.max_components, calibration=cal,
                           calibration_bounds=tuple(args.bounds) if args.bounds else None, prune_alpha=args.prune,
                           method=args.method, joint_params=args.joint_params, folds=args.folds,
                           **({"ranks": tuple(args.ranks)} if args.ranks else {}))
    with Steps(9 + 3 * bool(args.pairs), "fit", enabled=True if args.progress else None) as steps:
        steps.say("reading")
        template = skel_io.read_template(args.template)
        # Pairs are read and checked before anything is fitted: a mismatch costs no fit.
        pairs = _read_pairs(args.pairs, template, steps.say) if args.pairs else None
        if args.chunk_size:
            from ..bulk.largefit import fit_chunked
            from ..usdio.example_chunks import iter_chunks

            # the same guard and measurements, a chunk at a time (fit_chunked)
            fit_chunked(model, template, iter_chunks(args.examples, template, args.chunk_size), args.chunk_size,
                        progress=steps.say, folder=args.scratch)
        else:
            bodies = examples_io.read_examples(examples, template)
            # The plausibility guard, before anything is fitted: each body's shape in space, then its
            # measurements (measured once here and handed to the fit).
            from ..method.anthropometry import measure
            from ..method.landmarks import template_landmarks
            from ..plausibility import check_body, check_measurements

            steps.say("checking the bodies")
            for name, pts in zip(bodies.names, bodies.points):
                check_body(pts, f"{examples}:{name}", reference=template.points)
            measurements = measure(bodies.points, template.face_vertex_counts, template.face_vertex_indices,
                                   bodies.sexes, landmarks=template_landmarks(template, what=str(args.template)),
                                   names=bodies.names)
            check_measurements(measurements, [f"{examples}:{n}" for n in bodies.names])
            model.fit(template, bodies, measurements=measurements, progress=steps.say)
        if pairs is not None:
            sexes, a, b, ma, mb = pairs
            other = sorted(set(sexes) - set(model.sexes_))
            if other:
                raise ParameterError(f"{args.pairs[0]}: holds {other[0]} bodies, the examples are "
                                     f"{', '.join(sorted(set(model.sexes_)))}; pair the examples' sex")
            x_of = (lambda m: np.stack([np.asarray(m.column(q), float) for q in model.parameter_names], axis=1))
            model.fit_pairs(template, a, b, x_of(ma), x_of(mb), progress=steps.say)
        steps.say("writing")
        write_model(model, template, args.template, out)
    n_bodies = len(model.body_names_)
    seconds = time.perf_counter() - t0
    if args.json:
        from ..jsonout import print_json

        print_json("fit", **summary_record(model, n_bodies, out, seconds))
        return 0
    print(summary(model, n_bodies, out, seconds))
    if out.suffix.lower() == ".usda":
        print(f"  note: {out.name} is {out.stat().st_size / 2**20:.0f} MB of text; a .usdc model loads several "
              f"times faster in `modify`")
    return 0


def _read_pairs(paths, template, say) -> tuple:
    """(sexes (n,), a points (n, V, 3), b points, a measurements, b measurements), B in A's order.

    The sets must hold the same body names (InputError naming the file and the body otherwise),
    each pair one sex, every body plausible.
    """
    from ..errors import InputError
    from ..method.anthropometry import measure
    from ..method.landmarks import template_landmarks
    from ..plausibility import check_body, check_measurements
    from ..usdio import examples as examples_io

    say("reading the pairs")
    a, b = (examples_io.read_examples(p, template) for p in paths)
    for (x, px), (y, py) in (((a, paths[0]), (b, paths[1])), ((b, paths[1]), (a, paths[0]))):
        missing = [n for n in x.names if n not in set(y.names)]
        if missing:
            raise InputError(f"{py}: has no body {missing[0]!r}, the pair of {px}:{missing[0]} (--pairs sets must "
                             f"hold the same people under the same names)")
    order = [b.names.index(n) for n in a.names]
    for i, j in enumerate(order):
        if a.sexes[i] != b.sexes[j]:
            raise InputError(f"{paths[1]}: {b.names[j]} is {b.sexes[j]}, in {paths[0]} it is {a.sexes[i]}")
    say("checking the pairs")
    landmarks = template_landmarks(template)
    out = []
    for s, p in ((a, paths[0]), (b, paths[1])):
        pts = s.points if s is a else s.points[order]
        names = s.names if s is a else tuple(s.names[j] for j in order)
        for name, q in zip(names, pts):
            check_body(q, f"{p}:{name}", reference=template.points)
        m = measure(pts, template.face_vertex_counts, template.face_vertex_indices, list(a.sexes), landmarks,
                    names=names)
        check_measurements(m, [f"{p}:{n}" for n in names])
        out.append((pts, m))
    return a.sexes, out[0][0], out[1][0], out[0][1], out[1][1]


def summary_record(model, n, out, seconds) -> dict:
    """The --json document's fields (schema usdbody.fit/1, see the README)."""
    import numpy as np

    from ..method.guards import MIN_RESIDUAL_DOF, residual_dof

    pca, c, r = model.pca_, model.calibration_, model.regression_
    return {
        "out": str(out), "bodies": n, "sexes": sorted(set(model.sexes_)), "seconds": round(seconds, 2),
        "components": [{"group": g.name, "components": int(pca.n_components_[g.name]),
                        "explained_variance": float(np.sum(pca.explained_variance_ratio_[g.name]))}
                       for g in pca.groups_],
        "calibration": None if c is None else {
            "bounds": list(c.bounds) if c.bounds else None, "weights_min": float(c.weights.min()),
            "weights_max": float(c.weights.max()), "negative_weights": int(c.n_negative),
            "constraints": [{"constraint": str(con), "response": con.response, "regressor": con.regressors[0],
                             "slope_before": float(b[1]), "slope_after": float(a[1]),
                             "unit": _slope_unit(con.response, con.regressors[0])}
                            for con, b, a in zip(c.constraints, c.coefficients_before, c.coefficients_after)]},
        "parameters": [{"name": p.name, "unit": p.unit, "minimum": p.minimum, "maximum": p.maximum,
                        "mean": p.mean, "std": p.std} for p in model.parameters_],
        "regression": {"responses": int(r.n_responses), "residual_dof": residual_dof(n, len(model.parameters_)),
                       "min_residual_dof": MIN_RESIDUAL_DOF, "r2_median": float(np.median(r.r2)),
                       "significant_f": int(np.sum(r.f_p_value < 0.05))},
        "warnings": list(getattr(model, "fit_notes_", [])),
        "model": _model_record(model),
        "pairs": _pairs_record(model),
    }


def _pairs_record(model) -> dict | None:
    """The pair-learned change: its cross-validation, the choice and the regression's summary."""
    import numpy as np

    cv, terms = getattr(model, "pair_selection_", None), getattr(model, "pairs_", None)
    if cv is None:
        return None
    r = terms.fit
    return {"n_pairs": cv.n_pairs, "change": model.change_, "identity_rank": terms.k,
            "directions": [dict(zip(model.parameter_names, map(float, row))) for row in terms.back],
            "spread": [float(v) for v in cv.spread],
            "cross_validation": {"folds": cv.folds, "cross_sectional_rms_mm": 1000 * cv.cross_sectional_rms_m,
                                 "pairs": [{"rank": int(k), "rms_mm": 1000 * float(e)}
                                           for k, e in zip(cv.ranks, cv.rms_m)]},
            "regression": {"terms": list(r.param_names), "responses": int(r.n_responses),
                           "residual_dof": int(r.df_resid), "r2_median": float(np.median(r.r2)),
                           "significant_f": int(np.sum(r.f_p_value < 0.05))}}


def _model_record(model) -> dict:
    """Which model modify uses and the cross-validation behind it."""
    sel = model.selection_
    return {"method": model.method_, "joint_params": list(model.joint_params_),
            "identity_rank": model.person_.k if model.person_ is not None else None,
            "cross_validation": None if sel is None else {
                "folds": sel.folds, "linear_rms_mm": 1000 * sel.paper_rms_m,
                "person": [{"rank": int(k), "rms_mm": 1000 * float(e)} for k, e in zip(sel.ranks, sel.rms_m)]}}


def _slope_unit(response, regressor):
    from ..render.report import slope_unit

    return slope_unit(response, regressor)


def summary(model, n, out, seconds) -> str:
    import numpy as np

    from ..render.report import format_slope, plural

    pca = model.pca_
    lines = [f"{out}: model of {plural(n, 'body')} ({', '.join(sorted(set(model.sexes_)))}) in {seconds:.1f} s",
             "  components per group (explained variance):"]
    for g in pca.groups_:
        lines.append(f"    {g.name:<15} {pca.n_components_[g.name]:3d}  "
                     f"({100 * float(np.sum(pca.explained_variance_ratio_[g.name])):.2f} %)")
    c = model.calibration_
    if c is not None:
        for con, b, a in zip(c.constraints, c.coefficients_before, c.coefficients_after):
            r, x = con.response, con.regressors[0]
            lines.append(f"  calibration {con}: slope {format_slope(b[1], r, x)} -> {format_slope(a[1], r, x, 3)} "
                         f"(weights {c.weights.min():.3f}..{c.weights.max():.3f}, {c.n_negative} negative)")
    else:
        lines.append("  no calibration (uniform weights)")
    lines.append("  parameters (sample range; mean +- SD with the fit's weights):")
    for p in model.parameters_:
        lines.append(f"    {p.name:<16} {p.minimum:8.3f} .. {p.maximum:8.3f}  mean {p.mean:8.3f} +- {p.std:.3f} {p.unit}")
    r2 = model.regression_.r2
    dof = n - len(model.parameters_) - 1
    lines.append(f"  regression: {plural(len(r2), 'coefficient')}, {plural(dof, 'residual degree')} of freedom, "
                 f"R^2 median {np.median(r2):.3f}, {int(np.sum(model.regression_.f_p_value < 0.05))} with F p < 0.05")
    lines.extend(selection_lines(model))
    lines.extend(pair_lines(model))
    return "\n".join(lines)


def pair_lines(model, responses: int = 3) -> list:
    """The pairs' cross-validation, the change kept, and the first-difference regression's statistics."""
    import numpy as np

    from ..method.pairs import MIN_SPREAD

    cv, terms = getattr(model, "pair_selection_", None), getattr(model, "pairs_", None)
    if cv is None:
        return []
    lines = [f"  change of shape on {cv.n_pairs} pairs (the same people in two states), {cv.folds}-fold "
             f"cross-validated over people, RMS vertex error of the predicted change:",
             f"    {'learned across people (examples)':<36} {1000 * cv.cross_sectional_rms_m:7.3f} mm"
             + ("  <- kept" if model.change_ != "pairs" else "")]
    for k, e in zip(cv.ranks, cv.rms_m):
        mark = "  <- kept" if model.change_ == "pairs" and k == terms.k else ""
        lines.append(f"    {f'learned within pairs, rank {k}':<36} {1000 * e:7.3f} mm  "
                     f"{100 * (e / cv.cross_sectional_rms_m - 1):+5.1f} %{mark}")
    r = terms.fit
    q = terms.basis.shape[1]
    lines.append(f"  the pairs span {q} of {len(cv.spread)} directions of parameter change (RMS change along each: "
                 + ", ".join(f"{v:.3f}" for v in cv.spread) + " examples' SDs; learned from "
                 f"{MIN_SPREAD}); the rest of a change keeps the slopes learned across people. One unit of each:")
    lines.extend(f"    {name}" for name in r.param_names[:q])
    lines.append(f"  pairs' regression (first differences, no intercept): {r.n_responses} coefficients, "
                 f"{r.df_resid} residual degrees of freedom, R^2 median {np.median(r.r2):.3f}, "
                 f"{int(np.sum(r.f_p_value < 0.05))} with F p < 0.05; largest F:")
    order = np.argsort(-np.nan_to_num(r.f_ratio))[:responses]
    for i in order:
        terms_text = "; ".join(f"{n.split(' = ')[0]} {r.coef[i, j + 1]:.4g} (SE {r.se[i, j + 1]:.2g}, "
                               f"t {r.t[i, j + 1]:.3g}, p {r.p_values[i, j + 1]:.2g})"
                               for j, n in enumerate(r.param_names))
        lines.append(f"    {r.response_names[i]:<16} F {r.f_ratio[i]:.4g} (p {r.f_p_value[i]:.2g}): {terms_text}")
    lines.append("  model: modify applies the change " + ("learned within the pairs" if model.change_ == "pairs"
                                                         else "learned across people (the pairs' did not do better)"))
    return lines


def selection_lines(model) -> list:
    """The cross-validation table and which model is kept."""
    sel = model.selection_
    if sel is None:
        return ["  model: linear (the paper's; an asset from before cross-validation)"]
    lines = [f"  {sel.folds}-fold cross-validated RMS vertex error of a held-out body given its identity:",
             f"    {'linear (paper)':<36} {1000 * sel.paper_rms_m:7.3f} mm"
             + ("  <- kept" if model.method_ == "linear" else "")]
    joints = ", ".join(model.joint_params_)
    for k, e in zip(sel.ranks, sel.rms_m):
        label = f"person, rank {k}" + (" (no interactions)" if k == 0 else "")
        mark = "  <- kept" if model.person_ is not None and k == model.person_.k else ""
        lines.append(f"    {label:<36} {1000 * e:7.3f} mm  {100 * (e / sel.paper_rms_m - 1):+5.1f} %{mark}")
    if model.person_ is not None:
        lines.append(f"  model: person (joints follow {joints}; identity rank {model.person_.k}, chosen by "
                     f"cross-validation)")
        lines.append("    the errors above are for predicting other people; the person model is the default "
                     "because it changes one person better (README, Limits of the method)")
    else:
        lines.append("  model: linear (the paper's b' = E(x_trg) + (b - E(x_src)), --method linear)")
    return lines
