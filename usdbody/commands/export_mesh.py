"""``usdbody export-mesh``: any body (set entry, rigged asset, variant, posed frame) as an OBJ or PLY file."""

from __future__ import annotations

NAME = "export-mesh"
HELP = "write a body (set entry, rigged asset, one variant, or posed at a frame) as an OBJ or PLY mesh"
DESCRIPTION = """Write one body as a mesh file in template vertex order, metres, Y up: the files that
`import-meshes` and `register` take. FILE is a correspondence set (pick the body with --body), a
rigged asset, or a variant asset (its selected variant, or --variant NAME). The rest (dress-pose)
shape is written, or with --posed FRAME the body posed at that time code by its bound
SkelAnimation, skinned by UsdSkel itself (blend shapes applied first). OBJ keeps the polygons as
authored; PLY holds triangles (the template's polygons fanned). The file is written atomically.

examples:
  usdbody export-mesh examples_female --body female_007 --out female_007.obj
  usdbody export-mesh person_shapes.usda --variant heavy --out heavy.ply
  usdbody export-mesh person_walk.usda --variant heavy --posed 12 --out heavy_12.obj"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("file", metavar="FILE", type=input_path, help="correspondence set, rigged or variant asset")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--body", metavar="NAME", help="the body of a correspondence set")
    g.add_argument("--prim", metavar="PATH", help="the SkelRoot (or set entry) prim")
    p.add_argument("--variant", metavar="NAME", help="this variant of the bodyShape variant set")
    p.add_argument("--variant-set", default="bodyShape", metavar="NAME", help="variant set (default bodyShape)")
    p.add_argument("--posed", type=float, metavar="FRAME",
                   help="pose at this time code with the bound SkelAnimation (UsdSkel's skinning)")
    p.add_argument("--out", required=True, metavar="MESH", help="output .obj or .ply")


def _posed(args):
    """(name, points (n, 3) metres Y-up, counts, indices) of the posed body."""
    import math

    from ..errors import InputError, ParameterError
    from ..usdio import examples as examples_io
    from ..usdio import skel as skel_io
    from ..usdio import stage as stage_io
    from ..usdio.animation import posed_points
    from ..usdio.bodies import variant_names, variant_selected

    if not math.isfinite(args.posed):
        raise ParameterError(f"--posed {args.posed}: expected a finite time code")
    stage = stage_io.open_stage(args.file)
    if examples_io.is_example_set(stage) or args.body:
        raise InputError(f"{args.file}: a correspondence set has no skeleton animation; --posed needs an "
                         f"animated asset (from `usdbody animate`)")
    root = skel_io.find_skel_root(stage, args.prim)
    if args.variant:
        names = variant_names(stage, root, args.variant_set)
        if args.variant not in names:
            raise InputError(f"{args.file}: {root.GetPath()} has no variant {args.variant!r} in "
                             f"{args.variant_set!r} (variants: {', '.join(names) or 'none'})")
    with variant_selected(stage, root, args.variant or None, args.variant_set):
        t = skel_io.template_from_prim(stage, root)
        pts = posed_points(stage, root, float(args.posed))
    return root.GetName(), pts, t.face_vertex_counts, t.face_vertex_indices


def _rest(args):
    from ..errors import InputError
    from ..usdio.bodies import load_bodies

    # Geometry only: sex picks nothing here, so a placeholder lets a body that records none export too.
    bodies = load_bodies(args.file, body=args.body, prim=args.prim, sex="female",
                         variant=args.variant, variant_set=args.variant_set)
    if len(bodies) != 1:
        raise InputError(f"{args.file}: holds {len(bodies)} bodies; pick one with --body NAME")
    b = bodies[0]
    return b.name, b.points, b.face_vertex_counts, b.face_vertex_indices


def write_mesh(path, points, counts, indices, name):
    """Write an OBJ (polygons as authored) or PLY (fanned triangles) atomically; returns the path."""
    import io

    import numpy as np
    import trimesh

    from ..atomic import write_bytes
    from ..meshfiles import fan_triangles, write_obj

    if path.suffix.lower() == ".obj":
        return write_obj(path, points, counts, indices, name=name)
    mesh = trimesh.Trimesh(vertices=np.asarray(points, dtype=np.float64), faces=fan_triangles(counts, indices),
                           process=False, maintain_order=True)
    buf = io.BytesIO()
    mesh.export(buf, file_type="ply", encoding="binary")
    return write_bytes(path, buf.getvalue())


def run(args) -> int:
    import numpy as np

    from ..atomic import check_output_path
    from ..usdio.stage import protect_inputs
    from ..errors import InputError

    out = check_output_path(args.out, (".obj", ".ply"))
    protect_inputs(out, args.file)
    if args.variant and args.body:
        raise InputError(f"{args.file}: --variant picks a variant of an asset; --body a body of a set")
    name, pts, counts, indices = _posed(args) if args.posed is not None else _rest(args)
    if not np.isfinite(pts).all():
        raise InputError(f"{args.file}: the body has non-finite points; nothing written")
    write_mesh(out, pts, counts, indices, name)
    what = f"posed at frame {args.posed:g}" if args.posed is not None else "rest shape"
    print(f"{out}: {name}{' variant ' + args.variant if args.variant else ''}, {what}, {len(pts)} vertices, "
          f"{len(counts)} faces, metres, Y up")
    return 0
