"""``usdbody animate``: bind a motion (USD SkelAnimation or BVH) to an asset so every body-shape variant plays it."""

from __future__ import annotations

NAME = "animate"
HELP = "bind a SkelAnimation or BVH motion to an asset's skeleton; every variant plays it"
DESCRIPTION = """Retarget a motion to the asset's skeleton and write a copy of the asset with the motion
bound. SRC is a USD file with a SkelAnimation (joints matched to the asset's by leaf name) or a BVH
file. Each bodyShape variant gets the motion retargeted to its own skeleton: joint rotations turn
as the source's do in the world frame, bone lengths stay the variant's, and root motion (travel,
pelvis bob) is scaled by the variant's hip height over the source's. The asset's blend shapes stay
bound (weights 0). The SkelRoot's and the mesh's extents (per variant) become bounds of the body
over the whole clip. The input asset is not changed. When the asset's SkelRoot has variant sets,
--variant-set must name the one holding the body shapes.

Shipped motions, by sample name (`usdbody samples` prints their paths): tpose (the rig's MPFB2
T-pose, one frame) and walk (a procedural walk loop, not motion capture).

examples:
  usdbody animate person.usda --animation walk --out person_walk.usda
  usdbody animate person.usda --animation clip.bvh --bvh-scale 0.01 \\
      --reference-pose "$(usdbody samples makehuman)/poses/game_engine_fk/t-pose.json" --out person_clip.usda"""


def add_arguments(p):
    from ..limits import positive_float
    from ..samples import input_path

    p.add_argument("asset", metavar="ASSET", type=input_path, help="rigged or variant asset (.usda/.usdc/.usd)")
    p.add_argument("--animation", required=True, metavar="SRC", type=input_path,
                   help="USD file with a SkelAnimation, a .bvh file, or a sample motion: walk, tpose")
    p.add_argument("--out", required=True, metavar="FILE", help="output .usda/.usdc (a new file)")
    p.add_argument("--name", metavar="NAME", help="SkelAnimation prim name (default: from SRC's file name)")
    p.add_argument("--prim", metavar="PATH", help="the asset's SkelRoot, when it has several")
    p.add_argument("--anim-prim", metavar="PATH", help="the SkelAnimation in SRC, when it has several")
    p.add_argument("--bvh-scale", type=positive_float, default=0.01, metavar="M",
                   help="metres per BVH unit (default 0.01: centimetres)")
    p.add_argument("--bvh-up", choices=("y", "z"), default="y", help="the BVH file's up axis (default y)")
    p.add_argument("--joint-map", metavar="JSON", help='JSON file {"source joint": "asset joint", ...} for other names')
    p.add_argument("--reference-pose", metavar="JSON",
                   help="MPFB2 pose file: the asset pose the source's rest pose corresponds to (e.g. a T-pose)")
    p.add_argument("--root-scale", type=positive_float, metavar="F",
                   help="scale of root motion (default: the variant's hip height over the source's)")
    p.add_argument("--variant-set", default="bodyShape", metavar="NAME", help="variant set (default bodyShape)")


def _json(path, what):
    import json
    from pathlib import Path

    from ..errors import InputError

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file ({what})")
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: not valid JSON ({what}): {str(exc).splitlines()[0]}") from None


def load_motion(args):
    """The source Motion from --animation (BVH or USD)."""
    from pathlib import Path

    from ..errors import InputError
    from ..motion import looks_like_bvh, read_bvh
    from ..usdio.motion_io import read_usd_motion

    src = Path(args.animation)
    if not src.is_file():
        raise InputError(f"{src}: no such file (--animation)")
    if looks_like_bvh(src):
        return read_bvh(src, scale=args.bvh_scale, up=args.bvh_up)
    return read_usd_motion(src, args.anim_prim)


def run(args) -> int:
    import time
    from pathlib import Path

    import numpy as np

    from ..errors import InputError, ParameterError
    from ..usdio.motion_io import animate_asset, animation_name, same_file
    from ..usdio.stage import check_output_path, protect_inputs

    t0 = time.perf_counter()
    out = check_output_path(args.out)
    if same_file(args.asset, out):
        raise InputError(f"{out}: --out must differ from the input asset (the input is never changed)")
    if same_file(args.animation, out):
        raise InputError(f"{out}: --out must differ from --animation (the motion file is never changed)")
    protect_inputs(out, args.asset, args.animation, args.joint_map, args.reference_pose)
    if args.root_scale is not None and not (np.isfinite(args.root_scale) and args.root_scale > 0):
        raise ParameterError(f"--root-scale must be positive, got {args.root_scale}")
    joint_map = None
    if args.joint_map:
        joint_map = _json(args.joint_map, "--joint-map")
        if not isinstance(joint_map, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                                      for k, v in joint_map.items()):
            raise InputError(f"{args.joint_map}: --joint-map must be a JSON object of joint names to joint names")
    pose = _json(args.reference_pose, "--reference-pose") if args.reference_pose else None
    motion = load_motion(args)
    name = args.name or animation_name(Path(args.animation).stem)
    result = animate_asset(args.asset, motion, out, name=name, prim=args.prim, variant_set=args.variant_set,
                           joint_map=joint_map, reference_pose=pose, root_scale=args.root_scale)
    scales = ", ".join(f"{v or 'asset'} {s:.3f}" for v, s in zip(result.variants, result.root_scales))
    n = len(result.times)
    frames = f"{n} frames ({result.times[0]:g}..{result.times[-1]:g})" if n > 1 else f"1 frame (at {result.times[0]:g})"
    print(f"{out}: {result.anim_path} bound, {frames}, {len(result.matched)} of "
          f"{result.local[0].shape[1]} joints driven by the source")
    print(f"  variants: {len(result.variants) if result.variants != [''] else 'none'}; root-motion scale: {scales}")
    print(f"  UsdSkel vs numpy skinning, max over variants and checked frames: {result.parity:.1e} m; "
          f"{time.perf_counter() - t0:.2f} s")
    return 0
