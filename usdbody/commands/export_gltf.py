"""``usdbody export-gltf``: one body-shape variant as a glTF 2.0 binary (.glb) for game engines."""

from __future__ import annotations

NAME = "export-gltf"
HELP = "write one variant (and its animation) as a skinned glTF 2.0 .glb for game engines"
DESCRIPTION = """Write one variant of a rigged or variant asset as a self-contained glTF 2.0 binary: the
skinned mesh (positions in metres, Y up; area-weighted vertex normals of the rest cage; UVs),
the skeleton as a node hierarchy with inverse bind matrices, the blend shapes as morph targets
(weights 0, names in the mesh's extras.targetNames) and, with --animation, the clip bound by
`usdbody animate` (every time code as a LINEAR key). Without --variant the file's own variant
selection is exported. glTF has one vertex per (position, UV) pair, so vertices are split
along UV seams. The input is not changed.

examples:
  usdbody export-gltf person_shapes.usdc --variant tall --out person_tall.glb
  usdbody export-gltf person_walk.usdc --variant tall --animation --out person_tall_walk.glb"""


def add_arguments(p):
    p.add_argument("file", metavar="FILE", help="rigged or variant asset (.usda/.usdc/.usd)")
    p.add_argument("--variant", metavar="NAME", help="the variant to export (default: the file's selection)")
    p.add_argument("--variant-set", default="bodyShape", metavar="NAME", help="variant set (default bodyShape)")
    p.add_argument("--prim", metavar="PATH", help="the SkelRoot, when the file has several")
    p.add_argument("--animation", action="store_true", help="include the skeleton's bound animation")
    p.add_argument("--out", required=True, metavar="X.glb", help="output .glb (a new file)")


def run(args) -> int:
    from pathlib import Path

    from .. import __version__
    from ..atomic import check_output_path, refuse_overwriting_inputs, write_bytes
    from ..gltf import build_glb
    from ..usdio.gltf_io import read_gltf_source

    out = check_output_path(args.out, (".glb",))
    refuse_overwriting_inputs(out, args.file)
    src = read_gltf_source(args.file, args.variant, args.variant_set, args.animation, args.prim)
    name = src.body.name
    extras = {"usdbody": {"source": Path(args.file).name, "variant": src.variant, "variantSet": args.variant_set}}
    data = build_glb(src.body, name=name, blend_shapes=src.blend_shapes, local=src.local, seconds=src.seconds,
                     generator=f"usdbody {__version__}", extras=extras)
    write_bytes(out, data)
    what = f"variant {src.variant} of {args.file}" if src.variant else str(args.file)
    clip = (f", {len(src.times)} frames ({src.seconds[0]:g}..{src.seconds[-1]:g} s)" if src.local is not None
            else ", rest pose only")
    print(f"{out}: {what}: {src.body.n_vertices} vertices, {len(src.body.rig.joint_paths)} joints, "
          f"{len(src.blend_shapes)} morph targets{clip}; {len(data) / 2**20:.1f} MB")
    return 0
