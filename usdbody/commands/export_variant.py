"""``usdbody export-variant``: flatten one body-shape variant into a plain rigged asset."""

from __future__ import annotations

NAME = "export-variant"
HELP = "flatten one bodyShape variant into a plain rigged asset (for tools without variant support)"
DESCRIPTION = """Write one variant of a variant asset as a self-contained rigged asset with no variant set:
its skeleton, skin, blend shapes and any animation bound by `usdbody animate`, composed and
flattened. For tools that do not switch variants (Blender imports only the authored selection).

example:
  usdbody export-variant person_variants.usda --variant fat_plus10 --out person_fat_plus10.usda"""


def add_arguments(p):
    p.add_argument("file", metavar="FILE", help="variant asset (.usda/.usdc/.usd)")
    p.add_argument("--variant", required=True, metavar="NAME", help="the variant to export")
    p.add_argument("--variant-set", default="bodyShape", metavar="NAME", help="variant set (default bodyShape)")
    p.add_argument("--out", required=True, metavar="FLAT", help="output .usda/.usdc")


def run(args) -> int:
    from pathlib import Path

    import numpy as np

    from ..errors import ComputationError, InputError
    from ..usdio import skel as skel_io
    from ..usdio.bodies import read_variant
    from ..usdio.stage import check_output_path, open_stage
    from ..usdio.variants import export_variant

    out = check_output_path(args.out)
    if Path(args.file).resolve() == out.resolve():
        raise InputError(f"{out}: --out must differ from the input (the input keeps its variants)")
    src = open_stage(args.file)
    root = skel_io.find_skel_root(src)
    expected = read_variant(src, root, args.variant, args.variant_set) if root.GetVariantSets().HasVariantSet(
        args.variant_set) else None
    if expected is None:
        raise InputError(f"{args.file}: {root.GetPath()} has no variant set {args.variant_set!r}; "
                         f"it is already a plain asset")
    export_variant(args.file, args.variant, out, variant_set=args.variant_set)
    flat = open_stage(out)
    flat_root = skel_io.find_skel_root(flat)
    left = list(flat_root.GetVariantSets().GetNames())
    back = skel_io.template_from_prim(flat, flat_root)
    err = float(np.abs(back.points - expected.points).max())
    joints_err = float(np.abs(back.rig.bind_transforms - expected.rig.bind_transforms).max())
    if left or err > 1e-6 or joints_err > 1e-9:
        out.unlink()
        raise ComputationError(f"{out}: the flattened asset does not reproduce variant {args.variant} "
                               f"(variant sets left {left}, points off by {err:.1e} m); nothing written")
    print(f"{out}: variant {args.variant} of {args.file} as a plain asset ({back.n_vertices} vertices, "
          f"{back.n_joints} joints); rest shape matches the variant to {err:.1e} m")
    return 0
