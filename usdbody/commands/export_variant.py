"""``usdbody export-variant``: flatten one body-shape variant into a plain rigged asset."""

from __future__ import annotations

NAME = "export-variant"
HELP = "flatten one bodyShape variant into a plain rigged asset (for tools without variant support)"
DESCRIPTION = """Write one variant of a variant asset as a self-contained rigged asset with no variant set:
its skeleton, skin, blend shapes and any animation bound by `usdbody animate`, composed and
flattened. For tools that do not switch variants (Blender imports only the authored selection).
Asset paths (such as usdBody:model) are written relative to the output's folder, so the same
export from another copy of the files is the same file.

example:
  usdbody export-variant person_variants.usda --variant fat_plus10 --out person_fat_plus10.usda"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("file", metavar="FILE", type=input_path, help="variant asset (.usda/.usdc/.usd)")
    p.add_argument("--variant", required=True, metavar="NAME", help="the variant to export")
    p.add_argument("--variant-set", default="bodyShape", metavar="NAME", help="variant set (default bodyShape)")
    p.add_argument("--out", required=True, metavar="FLAT", help="output .usda/.usdc")


def run(args) -> int:
    import numpy as np

    from ..usdio import skel as skel_io
    from ..usdio.bodies import read_variant
    from ..usdio.stage import check_output_path, open_stage, protect_inputs
    from ..usdio.variants import export_variant

    out = check_output_path(args.out)
    protect_inputs(out, args.file)
    # Checks the input (--out differs from FILE, the variant exists) and that the flattened result
    # reproduces the variant before anything is written.
    export_variant(args.file, args.variant, out, variant_set=args.variant_set)
    src = open_stage(args.file)
    expected = read_variant(src, skel_io.find_skel_root(src), args.variant, args.variant_set)
    back = skel_io.read_template(out)
    err = float(np.abs(back.points - expected.points).max())
    print(f"{out}: variant {args.variant} of {args.file} as a plain asset ({back.n_vertices} vertices, "
          f"{back.n_joints} joints); rest shape matches the variant to {err:.1e} m")
    return 0
