"""``usdbody transfer``: a correspondence set moved onto another template's topology."""

from __future__ import annotations

NAME = "transfer"
HELP = "move a correspondence set onto an adopted template's topology (or back) through its surface map"
DESCRIPTION = """Move every body of a correspondence set from one template's topology onto
another's, through the surface map an adopted template stores (usdbody adopt-template). A set in
the reference's topology (the bundled sample sets: MakeHuman's) goes onto the adopted rig's; a set in
the rig's topology goes back onto the reference's. Names, sexes and provenance are kept. Reference
joint centres are kept for the joints the two skeletons share, under the target's joint names.

examples:
  usdbody transfer examples_female --to char_template.usda --out char_female.usdc
  usdbody transfer scans_on_rig.usdc --to char_template.usda --out scans_makehuman.usdc"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("set", type=input_path, help="correspondence set (.usdc/.usda, or a sample's name)")
    p.add_argument("--to", required=True, metavar="TEMPLATE", type=input_path,
                   help="adopted template (with a surface map)")
    p.add_argument("--reference", metavar="TEMPLATE", type=input_path,
                   help="to move a set back onto the reference's topology: the reference template (its faces; "
                        "default: the bundled MakeHuman template)")
    p.add_argument("--out", required=True, metavar="SET2.usdc", help="output correspondence set")
    from ..jsonout import add_json_argument

    add_json_argument(p)


def run(args) -> int:
    from pathlib import Path

    from ..adopt.transfer import transfer_set
    from ..errors import InputError
    from ..usdio import examples as examples_io
    from ..usdio import skel as skel_io
    from ..usdio.stage import check_output_path, open_stage, protect_inputs
    from ..usdio.surface_map import read_surface_maps
    from .adopt_template import default_reference

    out = check_output_path(args.out)
    ref_path = Path(args.reference) if args.reference else default_reference()
    protect_inputs(out, args.set, args.to, ref_path)
    target = skel_io.read_template(args.to, check=False)
    maps = read_surface_maps(args.to)
    if maps is None:
        raise InputError(f"{args.to}: has no surface map; expected a template made by usdbody adopt-template")
    stage = open_stage(args.set)
    if not examples_io.is_example_set(stage):
        raise InputError(f"{args.set}: not a correspondence set (expected /Examples with body meshes)")
    bodies = examples_io.examples_from_stage(stage)
    counts, indices = examples_io.topology_from_stage(stage)
    joint_names = examples_io.reference_joint_names(args.set)
    ref = skel_io.read_template(ref_path, check=False)
    moved, faces_from, names, direction = transfer_set(bodies, counts, indices, joint_names, target, maps, ref,
                                                       what=str(args.set))
    examples_io.write_examples(faces_from, moved, out, joint_names=names)
    if args.json:
        from ..jsonout import print_json

        print_json("transfer", out=str(out), bodies=len(moved), vertices=int(moved.points.shape[1]),
                   direction="to_reference" if faces_from is ref else "from_reference",
                   reference_joints=list(names))
        return 0
    from ..render.report import plural

    print(f"{out}: {plural(len(moved), 'body')} moved {direction} ({moved.points.shape[1]} vertices"
          f"{', reference joints for ' + plural(len(names), 'joint') if names else ''})")
    return 0
