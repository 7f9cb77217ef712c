"""``usdbody import-meshes``: registered scans (OBJ/PLY in template vertex order) to a correspondence set."""

from __future__ import annotations

NAME = "import-meshes"
HELP = "import registered scans (OBJ/PLY in template vertex order) as a correspondence set"
DESCRIPTION = """Import bodies given as OBJ or PLY files that keep the template's vertex order (read
with trimesh, never merging or reordering vertices). Faces are checked against the template.
Each body is named after its file, without the extension. Mesh files do not record a sex, so
--sex is required (import each sex into its own set); the set records it per body.

example:
  usdbody import-meshes --template template scans/*.obj --sex female --out scans.usdc"""


def add_arguments(p):
    from ..limits import positive_float
    from ..samples import input_path

    p.add_argument("files", nargs="+", metavar="FILE", help="OBJ or PLY files")
    p.add_argument("--template", required=True, metavar="T", type=input_path,
                   help="template asset (or the sample name template)")
    p.add_argument("--sex", required=True, choices=("female", "male"),
                   help="sex of every body: mesh files do not record it, and it picks the body-fat equation")
    p.add_argument("--scale", type=positive_float, default=1.0, help="metres per file unit (default 1; 0.01 for cm)")
    p.add_argument("--up", choices=("y", "z"), default="y", help="the files' up axis (default y)")
    p.add_argument("--out", required=True, metavar="FILE", help="output .usda/.usdc")


def run(args) -> int:
    from pathlib import Path

    import numpy as np

    from ..method.anthropometry import measure
    from ..method.landmarks import template_landmarks
    from ..errors import ParameterError
    from ..plausibility import IMPORT_OPTIONS, check_body, check_measurements
    from ..meshfiles import read_mesh_points
    from ..types import BodySet
    from ..usdio import examples as examples_io
    from ..usdio import skel as skel_io
    from ..usdio.stage import protect_inputs
    from ..usdio.stage import check_output_path

    out = check_output_path(args.out)
    protect_inputs(out, args.template, *args.files)
    if not (np.isfinite(args.scale) and args.scale > 0):
        raise ParameterError(f"--scale {args.scale}: expected a positive number")
    template = skel_io.read_template(args.template)
    names, points, prov = [], [], []
    seen = {}
    for f in args.files:
        name = Path(f).stem
        ident = examples_io.identifier(name)
        if ident in seen:
            raise ParameterError(f"{f}: body name {name!r} repeats that of {seen[ident]}")
        seen[ident] = f
        pts = read_mesh_points(f, template, scale=args.scale, up=args.up)
        check_body(pts, f, hints=IMPORT_OPTIONS, reference=template.points)
        points.append(pts)
        names.append(name)
        prov.append({"source_file": str(Path(f).resolve().name)})
    bodies = BodySet(names=names, sexes=[args.sex] * len(names), points=np.stack(points), provenance=prov)
    check_measurements(measure(bodies.points, template.face_vertex_counts, template.face_vertex_indices,
                               list(bodies.sexes), landmarks=template_landmarks(template, what=str(args.template)),
                               names=names), list(args.files))
    examples_io.write_examples(template, bodies, out)
    from ..render.report import plural

    print(f"{out}: {plural(len(names), 'body')} imported")
    return 0
