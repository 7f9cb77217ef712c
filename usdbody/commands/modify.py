"""``usdbody modify``: one person, several body shapes, as animatable UsdSkel variants."""

from __future__ import annotations

NAME = "modify"
HELP = "make a person fatter/thinner, change hip-to-waist ratio or stature: animatable variants"
DESCRIPTION = """Modify a body with the model: for each --variant, b' = E(x_trg) + (b - E(x_src)) in
the model's body-vector space, so the residual that makes the person who they are is kept.
Parameters a variant does not name keep their source values (measured on the body unless --source
gives them). Each result is rebound: new rest skeleton (template orientations, joints where the
modified body vector puts them, no scale), new rest shape, skin weights carried over.

The output's defaultPrim is a SkelRoot with the variant set bodyShape: `original` (the input, the
default selection) plus every named variant, each self-contained. BlendShapes on the mesh hold the
rest-shape change per unit of each parameter (weight 0) for dialling in a DCC; the skeleton does
not follow those sliders.

BODY is a rigged asset (from `usdbody rig`), a correspondence set entry (--body NAME), or an
OBJ/PLY in template order; a body that is not rigged is rigged first.

example:
  usdbody modify female_model.usdc sample_assets/examples_female.usdc --body female_007 \\
      --variant heavy:fat_percent=38 --variant slim:fat_percent=22 \\
      --variant tall:stature_cm=175 --exact --out female_007_shapes.usdc"""


def add_arguments(p):
    p.add_argument("model", metavar="MODEL", help="model asset from `usdbody fit`")
    p.add_argument("body", metavar="BODY", help="rigged asset, correspondence set, OBJ or PLY")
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
    p.add_argument("--mesh-scale", type=float, default=1.0, metavar="S",
                   help="OBJ/PLY input: metres per file unit (default 1; 0.01 for cm)")
    p.add_argument("--mesh-up", choices=("y", "z"), default="y", help="OBJ/PLY input: the file's up axis (default y)")
    p.add_argument("--exact", action="store_true",
                   help="iterate until the measured result meets the targets (fat 0.2, hip/waist 0.002, 0.2 cm)")
    p.add_argument("--variant-set", default="bodyShape", metavar="NAME", help="variant set name (default bodyShape)")
    p.add_argument("--allow-extrapolation", action="store_true", help="accept targets beyond 3 sample SDs")
    p.add_argument("--template", metavar="T", help="template asset (default: the one the model references)")
    p.add_argument("--out", required=True, metavar="FILE", help="output .usda/.usdc")


def load_model_and_template(model_path, template_path=None):
    """(model, template, template path) with the template checked against the model's checksum."""
    from ..errors import InputError
    from ..types import template_checksum
    from ..usdio import skel as skel_io
    from ..usdio.model import read_model

    model, ref, checksum = read_model(model_path)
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
    from ..modifier import BodyModifier, parse_assignments, parse_variant_spec
    from ..usdio.bodies import load_bodies
    from ..atomic import refuse_overwriting_inputs
    from ..usdio.stage import check_output_path, valid_identifier
    from ..usdio.variants import ShapeVariant, write_variant_asset

    t0 = time.perf_counter()
    out = check_output_path(args.out)
    refuse_overwriting_inputs(out, args.model, args.body, args.template)
    specs = [parse_variant_spec(s) for s in args.variant]
    names = [n for n, _ in specs]
    if len(set(names)) != len(names):
        raise ParameterError(f"--variant names repeat: {', '.join(sorted({n for n in names if names.count(n) > 1}))}")
    if not valid_identifier(args.variant_set):
        raise ParameterError(f"--variant-set {args.variant_set!r} is not a valid USD identifier")
    model, template, template_path = load_model_and_template(args.model, args.template)
    refuse_overwriting_inputs(out, template_path)
    bodies = load_bodies(args.body, body=args.body_name, prim=args.prim, template=template, sex=args.sex,
                         mesh_scale=args.mesh_scale, mesh_up=args.mesh_up)
    if len(bodies) != 1:
        raise InputError(f"{args.body}: holds {len(bodies)} bodies; pick one with --body NAME")
    loaded = bodies[0]
    rigged = rigged_body(template, loaded)
    source = parse_assignments(args.source, "--source") if args.source else None
    modifier = BodyModifier(model, template, rigged, loaded.sex, source, allow_other_sex=args.allow_other_sex)
    targets = [model.parameter_vector(values, base=modifier.source, what=f"--variant {n}") for n, values in specs]
    for (n, _), x in zip(specs, targets):
        model.check_range(x, args.allow_extrapolation, what=f"--variant {n}:")
    params = model.parameter_names
    variants = [ShapeVariant("original", rigged, params, tuple(modifier.source), tuple(modifier.source),
                             tuple(modifier.source))]
    results = []
    for (n, _), x in zip(specs, targets):
        r = modifier.variant(n, x, exact=args.exact)
        results.append(r)
        variants.append(ShapeVariant(n, r.shape, params, tuple(r.target), tuple(modifier.source), tuple(r.measured),
                                     extra={"requested": [float(v) for v in r.requested], "iterations": r.iterations}))
    blend = {f"per_unit_{p}": d for p, d in model.shape_per_unit(template).items()}
    model_rel = os.path.relpath(os.path.abspath(args.model), os.path.dirname(os.path.abspath(out)))
    info = {**dict(rigged.info), "model": model_rel, "source_body": loaded.name}
    write_variant_asset(out, rigged, variants, default="original", variant_set=args.variant_set,
                        blend_shapes=blend, model_asset=model_rel, info=info)
    print(f"{out}: {rigged.name}, {len(variants)} variants in {args.variant_set!r} ({time.perf_counter() - t0:.2f} s)")
    print("  " + "  ".join(f"{p:>16}" for p in params) + "   variant")
    print("  " + "  ".join(f"{v:16.3f}" for v in modifier.source) + "   original (source)")
    for r in results:
        cells = "  ".join(f"{m:8.3f} ({t:6.2f})" for m, t in zip(r.measured, r.target))
        print(f"  {cells}   {r.name}" + (f"  [{r.iterations} iteration{'' if r.iterations == 1 else 's'}]" if args.exact else ""))
    print("  measured (target); blend shapes per_unit_<param> hold the rest-shape change per unit")
    return 0
