"""``usdbody preview``: a shaded front/side PNG of bodies or variants, side by side at one scale, headless."""

from __future__ import annotations

NAME = "preview"
HELP = "render bodies or every variant front and side, shaded, side by side, to a PNG (no GPU)"
DESCRIPTION = """Draw bodies front and side with a headless z-buffer renderer: every body or variant in
its own column at the same scale, feet on one ground line, labelled with its name and, for a
variant asset, the measured parameters recorded with each variant (BodyShapeAPI).

FILE is a template or rigged asset, a variant asset (by default EVERY variant of its bodyShape
variant set, the file's selected one first, then by name; --variant NAME for one), or a
correspondence set (every body, at most 12, or --body NAME).

--frame T poses a rigged body at time code T with its bound SkelAnimation, skinned by UsdSkel
itself; without it the rest (dress-pose) shape is drawn. --joints draws the skeleton on top:
the joints at that frame, or the bind pose (for a correspondence set, its reference joints, as
dots: the set records no joint hierarchy).

examples:
  usdbody preview female_007_shapes.usdc --out shapes.png
  usdbody preview female_007_walk.usdc --variant heavy --frame 12 --joints --out heavy_12.png
  usdbody preview examples_female --body female_007 --out female_007.png"""

MAX_SET_BODIES = 12  # of a correspondence set, so a preview of 60 bodies stays legible
SHORT_LABELS = {"fat_percent": ("fat", "%", 1), "hip_waist_ratio": ("hwr", "", 2), "stature_cm": ("", "cm", 1)}


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("file", metavar="FILE", type=input_path, help="rigged asset, variant asset or correspondence set (USD)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--body", metavar="NAME", help="one body of a correspondence set")
    g.add_argument("--prim", metavar="PATH", help="the SkelRoot prim to draw")
    v = p.add_mutually_exclusive_group()
    v.add_argument("--variant", metavar="NAME", help="only this variant (default: every variant)")
    v.add_argument("--all-variants", action="store_true", help="every variant (the default for a variant asset)")
    p.add_argument("--variant-set", default="bodyShape", metavar="NAME", help="variant set (default bodyShape)")
    p.add_argument("--frame", type=float, metavar="T", help="pose at this time code with the bound SkelAnimation")
    p.add_argument("--joints", action="store_true", help="draw the joints and bones")
    p.add_argument("--view", choices=("both", "front", "side"), default="both", help="views to draw (default both)")
    p.add_argument("--pixels-per-metre", type=float, default=250.0, metavar="PPM",
                   help="scale (default 250: a 1.7 m body is 425 px tall)")
    p.add_argument("--out", required=True, metavar="PNG", help="output .png")


def check_png_path(path):
    """``path`` as a writable .png path; OutputError naming it otherwise."""
    from ..atomic import check_output_path

    return check_output_path(path, (".png",))


def value_label(names, values) -> str:
    """``"fat 38.0 %  hwr 1.45  175.0 cm"`` from parallel parameter names and values."""
    cells = []
    for name, v in zip(names, values):
        cm = name.endswith("_cm")
        short, unit, digits = SHORT_LABELS.get(name, (name[:-3], "cm", 1) if cm else (name, "", 2))
        cells.append(" ".join(s for s in (short, f"{v:.{digits}f}", unit) if s))
    return "  ".join(cells)


def _set_bodies(stage, path, args):
    """PreviewBody list of a correspondence set, (face counts, indices), notes."""
    import numpy as np

    from ..errors import InputError
    from ..render.preview import PreviewBody
    from ..usdio import examples as examples_io

    if args.variant or args.all_variants:
        raise InputError(f"{path}: a correspondence set has no variants")
    if args.frame is not None:
        raise InputError(f"{path}: a correspondence set has no skeleton animation; --frame needs a rigged asset")
    if args.prim:
        raise InputError(f"{path}: --prim picks a SkelRoot; in a correspondence set pick a body with --body")
    bodies = examples_io.examples_from_stage(stage, None, [args.body] if args.body else None)
    notes = []
    count = len(bodies.names)
    if count > MAX_SET_BODIES:
        notes.append(f"showing the first {MAX_SET_BODIES} of {count} bodies; pick one with --body NAME")
        count = MAX_SET_BODIES
    joints = bodies.reference_joints
    if args.joints and joints is None:
        raise InputError(f"{path}: the correspondence set records no joints (usdbody:referenceJoints) to draw")
    out = [PreviewBody(f"{bodies.names[i]}\n{bodies.sexes[i]}", bodies.points[i],
                       joints[i] if args.joints else None) for i in range(count)]
    counts, indices = examples_io.topology_from_stage(stage)
    return out, (np.asarray(counts), np.asarray(indices)), notes


def _rigged_bodies(stage, path, args):
    """PreviewBody list of a rigged or variant asset, (face counts, indices), notes."""
    import numpy as np

    from ..errors import InputError
    from ..render.preview import PreviewBody
    from ..usdio import skel as skel_io
    from ..usdio.animation import posed_points
    from ..usdio.bodies import variant_names, variant_selected

    if args.body:
        raise InputError(f"{path}: --body names a body of a correspondence set; this file is a rigged asset "
                         f"(use --prim for a SkelRoot path)")
    root = skel_io.find_skel_root(stage, args.prim)
    names = variant_names(stage, root, args.variant_set)
    if (args.variant or args.all_variants) and not names:
        raise InputError(f"{path}: {root.GetPath()} has no variant set {args.variant_set!r}")
    if args.variant and args.variant not in names:
        raise InputError(f"{path}: {root.GetPath()} has no variant {args.variant!r} in {args.variant_set!r} "
                         f"(variants: {', '.join(names)})")
    if names and not args.variant:
        # In the order they were made (usdBody:variantOrder, `original` first); else the selection leads.
        selected = root.GetVariantSets().GetVariantSet(args.variant_set).GetVariantSelection()
        if not root.GetAttribute("usdBody:variantOrder"):
            names = sorted(names, key=lambda n: (n != selected, n))
    chosen = [args.variant] if args.variant else (names or [None])
    param_attr = root.GetAttribute("usdBody:parameterNames")
    params = [str(p) for p in param_attr.Get()] if param_attr and param_attr.HasAuthoredValue() else []
    out, topology = [], None
    for v in chosen:
        with variant_selected(stage, root, v, args.variant_set):
            t = skel_io.template_from_prim(stage, root)
            if args.frame is not None:
                pts, joints = posed_points(stage, root, float(args.frame), "--frame", joints=True)
            else:
                # Rest shape where the skinning puts it: the mesh through its geomBindTransform.
                gb = t.geom_bind_transform
                pts = t.points @ gb[:3, :3] + gb[3, :3]
                joints = t.rig.bind_transforms[:, 3, :3]
            measured = root.GetAttribute("usdBody:measuredValues")
            values = list(measured.Get()) if measured and measured.HasAuthoredValue() else []
        label = v if v is not None else root.GetName()
        if args.frame is not None:
            label += f"  t={args.frame:g}"
        if params and len(values) == len(params):
            label += "\n" + value_label(params, values)
        if topology is None:
            topology = (t.face_vertex_counts, t.face_vertex_indices)
        elif not (np.array_equal(topology[0], t.face_vertex_counts)
                  and np.array_equal(topology[1], t.face_vertex_indices)):
            raise InputError(f"{path}: variant {v!r} has faces that differ from variant {chosen[0]!r}")
        drawn = None
        if args.joints:
            # An unweighted joint (MakeHuman's Root, at the floor) deforms nothing: no dot, no bone to it.
            drawn = np.zeros(t.n_joints, dtype=bool)
            drawn[np.unique(t.joint_indices[t.joint_weights > 0])] = True
        out.append(PreviewBody(label, pts, joints if args.joints else None,
                               t.rig.parents if args.joints else None, drawn))
    return out, topology, []


def load_preview_bodies(args):
    """(PreviewBody list, (face_vertex_counts, face_vertex_indices), notes) for the command's FILE."""
    from ..usdio import examples as examples_io
    from ..usdio import stage as stage_io

    stage = stage_io.open_stage(args.file)
    if examples_io.is_example_set(stage):
        return _set_bodies(stage, args.file, args)
    return _rigged_bodies(stage, args.file, args)


def run(args) -> int:
    import sys
    import time

    from ..render.preview import render_views, write_png

    import math

    from ..errors import ParameterError

    t0 = time.perf_counter()
    out = check_png_path(args.out)
    if args.frame is not None and not math.isfinite(args.frame):
        raise ParameterError(f"--frame {args.frame} is not a finite time code")
    bodies, (counts, indices), notes = load_preview_bodies(args)
    for note in notes:
        print(f"usdbody preview: note: {note}", file=sys.stderr)
    views = ("front", "side") if args.view == "both" else (args.view,)
    image = render_views(bodies, counts, indices, views=views, pixels_per_metre=args.pixels_per_metre)
    write_png(out, image)
    from ..render.report import plural

    print(f"{out}: {plural(len(bodies), 'body')} x {plural(len(views), 'view')}, {image.shape[1]} x {image.shape[0]} px "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0
