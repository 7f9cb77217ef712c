"""``usdbody fit``: measure, decompose, PCA, calibrate and regress: the body-shape model asset."""

from __future__ import annotations

NAME = "fit"
HELP = "fit the body-shape model (PCA + calibrated weighted regression) on example bodies"
DESCRIPTION = """Fit the paper's modifier model on a correspondence set: measure every body, decompose
it into a body vector (joint translation and scale through the skinning, plus displacements), fit
a PCA per component group, calibrate the sample weights (Deville-Sarndal) and regress every PCA
coefficient on the parameters by weighted least squares.

--calibrate reweights the sample first (the paper's section 4). Alone it uses the paper's constraint
'stature_cm~fat_percent=0' (stature and fat % uncorrelated in the weighted sample); it also takes
'RESPONSE~REGRESSOR=SLOPE' (optionally '@INTERCEPT'), and repeats for several constraints. Without
--calibrate every example weighs 1. On skewed samples the least-norm weights can be negative
(warned); --bounds keeps them in a range. Calibration matters most for single-parameter models,
whose slopes would otherwise absorb the sample's correlations; with several parameters the
regression separates them anyway, and strongly unequal weights add variance (see the README).

example:
  usdbody fit --template sample_assets/template.usda --examples sample_assets/examples_female.usdc \\
      --out female_model.usdc
  usdbody fit ... --calibrate --bounds 0.1 10 --out female_calibrated.usdc"""


def add_arguments(p):
    p.add_argument("--template", required=True, metavar="T", help="template asset")
    p.add_argument("--examples", required=True, metavar="E", help="correspondence set")
    p.add_argument("--params", nargs="+", metavar="NAME", default=None,
                   help="regression parameters (default: fat_percent hip_waist_ratio stature_cm)")
    p.add_argument("--calibrate", action="append", nargs="?", const="stature_cm~fat_percent=0", metavar="SPEC",
                   help="calibrate the sample weights (alone: 'stature_cm~fat_percent=0'; repeatable)")
    p.add_argument("--bounds", nargs=2, type=float, metavar=("LO", "HI"),
                   help="keep calibration weights in [LO, HI] (bounded variant, e.g. 0.1 10)")
    p.add_argument("--variance", type=float, default=0.99, help="PCA explained variance per group (default 0.99)")
    p.add_argument("--max-components", type=int, default=25, help="PCA components per group cap (default 25)")
    p.add_argument("--prune", type=float, metavar="P", help="set slopes with p-value above P to 0")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    p.add_argument("--out", required=True, metavar="MODEL", help="output .usda/.usdc")


def run(args) -> int:
    import sys
    import time

    from ..errors import ParameterError
    from ..model import BodyShapeModel
    from ..regression import DEFAULT_PARAMETERS
    from ..usdio import examples as examples_io
    from ..usdio import skel as skel_io
    from ..usdio.model import write_model
    from ..atomic import refuse_overwriting_inputs
    from ..usdio.stage import check_output_path

    out = check_output_path(args.out)
    refuse_overwriting_inputs(out, args.template, args.examples)
    t0 = time.perf_counter()

    show = args.progress or sys.stderr.isatty()

    def progress(step):
        if show:
            print(f"  [{time.perf_counter() - t0:5.1f} s] {step}", file=sys.stderr, flush=True)

    progress("reading")
    template = skel_io.read_template(args.template)
    bodies = examples_io.read_examples(args.examples, template)
    # The plausibility guard, before anything is fitted: each body's shape in space, then its
    # measurements (measured once here and handed to the fit).
    from ..anthropometry import measure, template_landmarks
    from ..plausibility import check_body, check_measurements

    for name, pts in zip(bodies.names, bodies.points):
        check_body(pts, f"{args.examples}:{name}", reference=template.points)
    measurements = measure(bodies.points, template.face_vertex_counts, template.face_vertex_indices,
                           bodies.sexes, landmarks=template_landmarks(template, what=str(args.template)),
                           names=bodies.names)
    check_measurements(measurements, [f"{args.examples}:{n}" for n in bodies.names])
    cal = tuple(args.calibrate) if args.calibrate and [c.lower() for c in args.calibrate] != ["none"] else None
    if args.bounds and cal is None:
        raise ParameterError("--bounds needs --calibrate")
    model = BodyShapeModel(parameters=tuple(args.params or DEFAULT_PARAMETERS), variance=args.variance,
                           max_components=args.max_components, calibration=cal,
                           calibration_bounds=tuple(args.bounds) if args.bounds else None, prune_alpha=args.prune)
    model.fit(template, bodies, measurements=measurements, progress=progress)
    progress("writing")
    write_model(model, template, args.template, out)
    print(summary(model, len(bodies), out, time.perf_counter() - t0))
    if out.suffix.lower() == ".usda":
        print(f"  note: {out.name} is {out.stat().st_size / 2**20:.0f} MB of text; a .usdc model loads several "
              f"times faster in `modify`")
    return 0


def summary(model, n, out, seconds) -> str:
    import numpy as np

    pca = model.pca_
    lines = [f"{out}: model of {n} bodies ({', '.join(sorted(set(model.sexes_)))}) in {seconds:.1f} s",
             "  components per group (explained variance):"]
    for g in pca.groups_:
        lines.append(f"    {g.name:<15} {pca.n_components_[g.name]:3d}  "
                     f"({100 * float(np.sum(pca.explained_variance_ratio_[g.name])):.2f} %)")
    c = model.calibration_
    if c is not None:
        for con, b, a in zip(c.constraints, c.coefficients_before, c.coefficients_after):
            lines.append(f"  calibration {con}: slope {b[1]:+.4g} -> {a[1]:+.3g} "
                         f"(weights {c.weights.min():.3f}..{c.weights.max():.3f}, {c.n_negative} negative)")
    else:
        lines.append("  no calibration (uniform weights)")
    lines.append("  parameters (sample range; mean +- SD with the fit's weights):")
    for p in model.parameters_:
        lines.append(f"    {p.name:<16} {p.minimum:8.3f} .. {p.maximum:8.3f}  mean {p.mean:8.3f} +- {p.std:.3f} {p.unit}")
    r2 = model.regression_.r2
    lines.append(f"  regression: {len(r2)} coefficients, R^2 median {np.median(r2):.3f}, "
                 f"{int(np.sum(model.regression_.f_p_value < 0.05))} with F p < 0.05")
    return "\n".join(lines)
