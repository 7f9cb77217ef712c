"""``usdbody measure``: stature, girths, hip-to-waist ratio and body-fat % of bodies in a file."""

from __future__ import annotations

NAME = "measure"
HELP = "measure stature, girths, hip-to-waist ratio and body-fat %% (Hodgdon-Friedl)"
DESCRIPTION = """Measure bodies in the template's topology and dress pose: stature; neck, natural
waist, abdomen, hip, chest, thigh, upper-arm and calf girths (tape-style: convex hull of the part's
cross-section); hip-to-waist ratio; body-fat % by the Hodgdon-Friedl DoD equations (the body's sex
picks the equation). Lengths in cm.

FILE is a template or rigged body, a correspondence set (every body, or --body NAME), an asset
with variants (its selected variant, --variant NAME, or --all-variants), or an OBJ/PLY in
template order (with --template).

examples:
  usdbody measure examples_female --body female_000
  usdbody measure person_variants.usdc --all-variants --json"""


def add_arguments(p):
    from ..limits import positive_float
    from ..samples import input_path

    p.add_argument("file", type=input_path, help="USD, OBJ or PLY file, or a sample name")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--body", metavar="NAME", help="one body of a correspondence set")
    g.add_argument("--prim", metavar="PATH", help="the SkelRoot prim to measure")
    p.add_argument("--sex", choices=("female", "male"), help="override (or supply) the body's sex")
    v = p.add_mutually_exclusive_group()
    v.add_argument("--variant", metavar="NAME", help="measure this variant of the bodyShape variant set")
    v.add_argument("--all-variants", action="store_true", help="measure every variant")
    p.add_argument("--variant-set", default="bodyShape", metavar="NAME", help="variant set name (default bodyShape)")
    p.add_argument("--template", metavar="T", type=input_path, help="template asset (needed for OBJ/PLY; checks topology)")
    p.add_argument("--mesh-scale", type=positive_float, default=1.0, metavar="S",
                   help="OBJ/PLY input: metres per file unit (default 1; 0.01 for cm)")
    p.add_argument("--mesh-up", choices=("y", "z"), default="y", help="OBJ/PLY input: the file's up axis (default y)")
    from ..jsonout import add_json_argument

    add_json_argument(p)


def measure_loaded(bodies, template=None):
    """Measurements of LoadedBody records (grouped by topology, in input order).

    The landmarks are the template's (an adopted template carries its own), else the first body's
    own asset's, else the package's (MakeHuman's topology)."""
    import numpy as np

    from ..method.anthropometry import measure
    from ..method.landmarks import template_landmarks

    first = bodies[0]
    lm = template_landmarks(template if template is not None else first.rigged, n_vertices=len(first.points),
                            what=first.what or first.name)
    return measure(np.stack([b.points for b in bodies]), first.face_vertex_counts, first.face_vertex_indices,
                   [b.sex for b in bodies], landmarks=lm, names=[b.name for b in bodies])


def run(args) -> int:
    from ..method.anthropometry import MEASUREMENT_FIELDS
    from ..usdio import skel as skel_io
    from ..usdio.bodies import load_bodies

    template = skel_io.read_template(args.template) if args.template else None
    bodies = load_bodies(args.file, body=args.body, prim=args.prim, template=template, sex=args.sex,
                         variant=args.variant, all_variants=args.all_variants, variant_set=args.variant_set,
                         mesh_scale=args.mesh_scale, mesh_up=args.mesh_up, check="geometry")
    m = measure_loaded(bodies, template)
    from ..plausibility import check_measurements

    check_measurements(m, [b.what for b in bodies])
    records = m.as_records()
    for r, b in zip(records, bodies):
        r["variant"] = b.variant
    if args.json:
        keys = ("name", "sex", "variant") + MEASUREMENT_FIELDS
        from ..jsonout import print_json

        print_json("measure", bodies=[{k: r[k] for k in keys} for r in records])
        return 0
    from ..render.report import format_table

    cols = ["name", "variant", "sex"] + list(MEASUREMENT_FIELDS)
    print(format_table(records, cols))
    return 0
