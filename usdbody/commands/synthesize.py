"""``usdbody synthesize``: the average body for given parameters, rigged (the paper's reference [10])."""

from __future__ import annotations

NAME = "synthesize"
HELP = "write the average body for given parameters (e.g. fat %%, hip/waist, stature), rigged"
DESCRIPTION = """Synthesize the model's average body E(x) for parameter values x: no individual
residual, so this is "a typical person" with those measurements (the sizing-parameter synthesizer
of Seo & Magnenat-Thalmann 2003). Parameters not given take the model's calibrated sample mean.
The result is rigged like the template (joints where the body vector puts them).

example:
  usdbody synthesize female_model.usdc --set fat_percent=30 stature_cm=170 --out average.usdc"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("model", metavar="MODEL", type=input_path, help="model asset from `usdbody fit`")
    p.add_argument("--set", nargs="+", required=True, metavar="param=value", help="parameter values")
    p.add_argument("--name", default="Synthesized", help="SkelRoot name (default Synthesized)")
    p.add_argument("--allow-extrapolation", action="store_true", help="accept values beyond 3 sample SDs")
    p.add_argument("--sex", choices=("female", "male"),
                   help="the body's sex when the model's examples are of both sexes (it picks the body-fat equation)")
    p.add_argument("--template", metavar="T", type=input_path, help="template asset (default: the one the model references)")
    p.add_argument("--out", required=True, metavar="FILE", help="output .usda/.usdc")
    from ..jsonout import add_json_argument

    add_json_argument(p)


def run(args) -> int:
    import numpy as np

    from ..method.bodyvector import rebind
    from ..method.modifier import measure_params, parse_assignments
    from ..usdio import skel as skel_io
    from ..usdio.stage import protect_inputs
    from ..usdio.stage import check_output_path, valid_identifier
    from ..errors import ParameterError
    from ..limits import check_parameters
    from ..method.guards import warn_missed
    from .modify import load_model_and_template, DIGITS

    out = check_output_path(args.out)
    protect_inputs(out, args.model, args.template)
    if not valid_identifier(args.name):
        raise ParameterError(f"--name {args.name!r} is not a valid USD identifier")
    model, template, template_path = load_model_and_template(args.model, args.template)
    protect_inputs(out, template_path)
    values = {}
    for item in args.set:
        for k, v in parse_assignments(item, "--set").items():
            if k in values:
                raise ParameterError(f"--set: {k} is given twice")
            values[k] = v
    base = np.array([p.mean for p in model.parameters_])
    x = model.parameter_vector(values, base=base, what="--set")
    check_parameters(model, x, args.allow_extrapolation, "--set")
    shape = model.synthesize(template, x)
    sexes = sorted(set(model.sexes_))
    body = rebind(template, shape.points, shape.joints, name=args.name)
    if len(sexes) == 1 and args.sex and args.sex != sexes[0]:
        raise ParameterError(f"--sex {args.sex}: {args.model} was fitted on {sexes[0]} bodies only")
    if len(sexes) != 1 and not args.sex:
        raise ParameterError(f"{args.model}: was fitted on {' and '.join(sexes)} bodies; pass --sex female or --sex male")
    sex = args.sex or sexes[0]
    measured = measure_params(model, template, shape.points, sex)
    missed = warn_missed(args.name, model.parameter_names, x, measured, model.parameters_,
                         hint="the average body E(x) meets its parameters only approximately")
    body = body.replace(info={"sex": sex, "synthesized": {p: float(v) for p, v in zip(model.parameter_names, x)},
                              "measured": {p: float(v) for p, v in zip(model.parameter_names, measured)},
                              # an adopted template's: the body measures and animates without it
                              **{k: dict(template.info)[k] for k in ("landmarks", "joint_matches")
                                 if k in dict(template.info)}})
    skel_io.write_template(body, out)
    if args.json:
        from ..jsonout import print_json

        print_json("synthesize", out=str(out), name=args.name, sex=sex,
                   parameters=[{"name": p, "unit": info.unit, "asked": float(t), "measured": float(v)}
                               for p, info, v, t in zip(model.parameter_names, model.parameters_, measured, x)],
                   warnings=missed)
        return 0
    cells = ", ".join(f"{p.name}={v:.{DIGITS.get(p.unit, 3)}f} (asked {t:.{DIGITS.get(p.unit, 3)}f})"
                      for p, v, t in zip(model.parameters_, measured, x))
    print(f"{out}: average {sex} body: {cells}")
    return 0
