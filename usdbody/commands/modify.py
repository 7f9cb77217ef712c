"""``usdbody modify``: one person, several body shapes, as animatable UsdSkel variants."""

from __future__ import annotations

NAME = "modify"
HELP = "make a person fatter/thinner, change hip-to-waist ratio or stature: animatable variants"
DESCRIPTION = """Modify a body with the model: for each --variant, b' = b + (E(x_trg) - E(x_src)) in
the model's body-vector space (the paper's modifier), so the residual that makes the person who
they are is kept.
Parameters a variant does not name keep their source values (measured on the body unless --source
gives them), and are held there within the --exact tolerances even without --exact. The body keeps
its ground contact (its lowest point stays at the same height). With a person model (fit's
default) the change depends on the person as well as on the parameters, and only stature moves
the joints. Each result is rebound: new rest skeleton (template orientations, joints where the
modified body vector puts them, no scale), new rest shape, skin weights carried over.

The output's defaultPrim is a SkelRoot with the variant set bodyShape: `original` (the input, the
default selection) plus every named variant, each self-contained. BlendShapes on the mesh hold the
rest-shape change of one weighted sample SD of each parameter, up (<param>_plus_1sd) and down
(<param>_minus_1sd), at weight 0, so a DCC's 0..1 shape-key sliders (Blender's) dial 0..1 SD
either way; the skeleton does not follow those sliders.

BODY is a rigged asset (from `usdbody rig`), a correspondence set entry (--body NAME), or an
OBJ/PLY in template order; a body that is not rigged is rigged first.

example:
  usdbody modify female_model.usdc examples_female --body female_007 \\
      --variant heavy:fat_percent=38 --variant slim:fat_percent=22 \\
      --variant tall:stature_cm=175 --exact --out female_007_shapes.usdc"""


def add_arguments(p):
    from ..limits import positive_float
    from ..samples import input_path

    p.add_argument("model", metavar="MODEL", type=input_path, help="model asset from `usdbody fit`")
    p.add_argument("body", metavar="BODY", type=input_path, help="rigged asset, correspondence set, OBJ or PLY")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--body", dest="body_name", metavar="NAME", help="the body of a correspondence set")
    g.add_argument("--prim", metavar="PATH", help="the SkelRoot prim of a USD asset")
    p.add_argument("--variant", action="append", required=True, metavar="NAME:param=value[,...]",
                   help="a variant and its target parameters (repeatable)")
    p.add_argument("--source", metavar="param=value[,...]",
                   help="the body's parameters; those not given are measured on the body")
    p.add_argument("--allow-other-sex", action="store_true",
                   help="modify a body whose sex differs from the model's examples")
    p.add_argument("--sex", choices=("female", "male"), help="the body's sex when the file does not record it")
    p.add_argument("--mesh-scale", type=positive_float, default=1.0, metavar="S",
                   help="OBJ/PLY input: metres per file unit (default 1; 0.01 for cm)")
    p.add_argument("--mesh-up", choices=("y", "z"), default="y", help="OBJ/PLY input: the file's up axis (default y)")
    p.add_argument("--exact", action="store_true",
                   help="iterate until the measured result meets the targets (fat 0.2, hip/waist 0.002, 0.2 cm)")
    p.add_argument("--variant-set", default="bodyShape", metavar="NAME", help="variant set name (default bodyShape)")
    p.add_argument("--allow-extrapolation", action="store_true", help="accept targets beyond 3 sample SDs")
    p.add_argument("--template", metavar="T", type=input_path, help="template asset (default: the one the model references)")
    p.add_argument("--out", required=True, metavar="FILE", help="output .usda/.usdc")
    from ..jsonout import add_json_argument

    add_json_argument(p)


def load_model_and_template(model_path, template_path=None, read=None):
    """(model, template, template path) with the template checked against the model's checksum;
    ``read``: read_model(model_path)'s result when the caller has it already."""
    from ..errors import InputError
    from ..types import template_checksum
    from ..usdio import skel as skel_io
    from ..usdio.model import read_model
    from ..bulk.cache import lookup

    hit = lookup(model_path, template_path)  # a batch job's model, sent to its worker once
    if hit is not None:
        return hit
    model, ref, checksum = read if read is not None else read_model(model_path)
    path = template_path or ref
    if path is None or not __import__("os").path.exists(path):
        raise InputError(f"{model_path}: its template {path} is missing; pass --template")
    template = skel_io.read_template(path)
    if template_checksum(template) != checksum:
        raise InputError(f"{path}: is not the template {model_path} was fitted on (checksum differs)")
    return model, template, path


def rigged_body(template, loaded):
    """The input as a rigged Template: as read when rigged, else rigged now."""
    from .rig import rig_loaded

    if loaded.rigged is not None:
        return loaded.rigged.replace(info={**dict(loaded.rigged.info), "sex": loaded.sex})
    return rig_loaded(template, loaded)


def run(args) -> int:
    import os
    import time

    from ..errors import InputError, ParameterError
    from ..limits import check_parameters
    from ..method.guards import target_sds, warn_missed
    from ..method.modifier import BodyModifier, parse_assignments, parse_variant_spec
    from ..usdio.bodies import load_bodies
    from ..usdio.stage import protect_inputs
    from ..usdio.stage import check_output_path, valid_identifier
    from ..usdio.variants import ShapeVariant, sd_sliders, write_variant_asset

    t0 = time.perf_counter()
    out = check_output_path(args.out)
    protect_inputs(out, args.model, args.body, args.template)
    specs = [parse_variant_spec(s) for s in args.variant]
    names = [n for n, _ in specs]
    if len(set(names)) != len(names):
        raise ParameterError(f"--variant names repeat: {', '.join(sorted({n for n in names if names.count(n) > 1}))}")
    if not valid_identifier(args.variant_set):
        raise ParameterError(f"--variant-set {args.variant_set!r} is not a valid USD identifier")
    model, template, template_path = load_model_and_template(args.model, args.template)
    protect_inputs(out, template_path)
    bodies = load_bodies(args.body, body=args.body_name, prim=args.prim, template=template, sex=args.sex,
                         mesh_scale=args.mesh_scale, mesh_up=args.mesh_up)
    if len(bodies) != 1:
        raise InputError(f"{args.body}: holds {len(bodies)} bodies; pick one with --body NAME")
    loaded = bodies[0]
    rigged = rigged_body(template, loaded)
    source = parse_assignments(args.source, "--source") if args.source else None
    modifier = BodyModifier(model, template, rigged, loaded.sex, source, allow_other_sex=args.allow_other_sex)
    targets = [model.parameter_vector(values, base=modifier.source, what=f"--variant {n}") for n, values in specs]
    # Given source values take the targets' checks; measured ones only the physical limits.
    check_parameters(model, modifier.source, args.allow_extrapolation, "--source" if source else
                     f"{args.body}: measured", checked=source or ())
    for (n, _), x in zip(specs, targets):
        check_parameters(model, x, args.allow_extrapolation, f"--variant {n}:")
    params = model.parameter_names
    variants = [ShapeVariant("original", rigged, params, tuple(modifier.source), tuple(modifier.source),
                             tuple(modifier.source))]
    results, missed = [], {}
    for (n, values), x in zip(specs, targets):
        r = modifier.variant(n, x, exact=args.exact, named=set(values))
        missed[n] = warn_missed(f"variant {n}", params, r.target, r.measured, model.parameters_)
        results.append(r)
        variants.append(ShapeVariant(n, r.shape, params, tuple(r.target), tuple(modifier.source), tuple(r.measured),
                                     extra={"requested": [float(v) for v in r.requested], "iterations": r.iterations}))
    blend, blend_info = sd_sliders(model.parameters_, model.shape_per_unit(template))
    model_rel = os.path.relpath(os.path.abspath(args.model), os.path.dirname(os.path.abspath(out)))
    info = {**dict(rigged.info), "model": model_rel, "source_body": loaded.name}
    write_variant_asset(out, rigged, variants, default="original", variant_set=args.variant_set,
                        blend_shapes=blend, blend_info=blend_info, model_asset=model_rel, info=info)
    if args.json:
        from ..jsonout import print_json

        print_json("modify", out=str(out), name=rigged.name, sex=loaded.sex, source_body=loaded.name,
                   variant_set=args.variant_set, default_variant="original", exact=bool(args.exact),
                   parameters=[{"name": p.name, "unit": p.unit, "mean": p.mean, "std": p.std,
                                "minimum": p.minimum, "maximum": p.maximum} for p in model.parameters_],
                   source=dict(zip(params, modifier.source)),
                   variants=[{"name": r.name, "target": dict(zip(params, r.target)),
                              "measured": dict(zip(params, r.measured)),
                              "requested": dict(zip(params, r.requested)),
                              "target_sd": dict(zip(params, target_sds(r.target, model.parameters_))),
                              "iterations": r.iterations, "warnings": missed[r.name]} for r in results],
                   blend_shapes=sorted(blend), seconds=round(time.perf_counter() - t0, 2))
        return 0
    print(f"{out}: {rigged.name}, {len(variants)} variants in {args.variant_set!r} ({time.perf_counter() - t0:.2f} s)")
    print(variant_table(model.parameters_, modifier.source, results, args.exact))
    print("  measured (target); blend shapes <param>_plus_1sd / _minus_1sd: weight 1 = one sample SD ("
          + ", ".join(f"{p.name} {p.std:.{DIGITS.get(p.unit, 3)}f}" for p in model.parameters_) + ")")
    return 0


DIGITS = {"percent": 2, "ratio": 3, "cm": 1}


def variant_table(parameters, source, results, exact) -> str:
    """The measured (target) table of a modify run: one precision per unit, units in the header."""
    digits = [DIGITS.get(p.unit, 3) for p in parameters]
    cells = [[f"{v:.{d}f}" for v, d in zip(source, digits)]]
    for r in results:
        cells.append([f"{m:.{d}f} ({t:.{d}f})" for m, t, d in zip(r.measured, r.target, digits)])
    heads = [p.name + (" (%)" if p.unit == "percent" else "") for p in parameters]
    widths = [max(len(h), *(len(row[i]) for row in cells)) for i, h in enumerate(heads)]
    lines = ["  " + "  ".join(h.rjust(w) for h, w in zip(heads, widths)) + "   variant"]
    labels = ["original (source)"] + [r.name + (f"  [{r.iterations} iteration{'' if r.iterations == 1 else 's'}]"
                                               if exact else "") for r in results]
    for row, label in zip(cells, labels):
        lines.append("  " + "  ".join(c.rjust(w) for c, w in zip(row, widths)) + "   " + label)
    return "\n".join(lines)
