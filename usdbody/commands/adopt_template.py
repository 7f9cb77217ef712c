"""``usdbody adopt-template``: a studio's own UsdSkel rig as a usdbody template."""

from __future__ import annotations

NAME = "adopt-template"
HELP = "make a usdbody template from any UsdSkel rig of a human (its own topology, joints and weights)"
DESCRIPTION = """Make a usdbody template from a studio's own UsdSkel rig of a human in a dress pose
close to the reference template's. The rig may have any topology (about 3k vertices and up), any
joint names and count, and any layout a DCC writes (transforms, Z up, centimetres).

The reference's surface is registered onto the rig's rest shape. Then the new template gets:
  - the reference's measuring landmarks, as weighted vertex sets on the rig's surface, so every
    measurement (stature, girths, fat %%) means the same on it;
  - a joint regressor for the rig's own joints: a rig joint that matches a reference joint (by
    position, within 3 cm, or through --joint-map) lands where the reference's would (its regressor
    is the reference's, read through the surface map and refined on the --examples bodies mapped
    onto the rig); any other follows from the surface around it;
  - the two surface maps (reference -> rig, rig -> reference), which `usdbody transfer` uses to move
    correspondence sets between the topologies.
The rig's points, faces, UVs, joint names, hierarchy and skin weights are kept as they are. The
output is in metres, Y up.

--joint-map FILE pairs rig joints with reference joints when their positions do not: JSON
{"rig_joint": "reference_joint", ...} or lines "rig_joint reference_joint" ('-' for none).

examples:
  usdbody adopt-template char_rig.usdc --sex female --out char_template.usda
  usdbody transfer examples_female --to char_template.usda --out char_female.usdc
  usdbody fit --template char_template.usda --examples char_female.usdc --out char_model.usdc"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("rig", type=input_path, help="the studio rig: a USD file with a SkelRoot, a Skeleton and a skinned Mesh")
    p.add_argument("--prim", metavar="PATH", help="the rig's SkelRoot (default: the defaultPrim or the only one)")
    p.add_argument("--reference", metavar="TEMPLATE", type=input_path,
                   help="reference template whose landmarks and joints are carried over "
                        "(default: the bundled MakeHuman template, the sample 'template')")
    p.add_argument("--joint-map", metavar="FILE", help="rig joint -> reference joint pairs (JSON or text)")
    p.add_argument("--examples", metavar="SET", action="append", type=input_path,
                   help="correspondence set in the reference's topology: its bodies refine the matched joints' "
                        "regressor and give the shape prior that registers a rig unlike the reference (repeatable; default: examples_female.usdc and examples_male.usdc "
                        "beside the reference, when they have its topology: for the bundled one, the sample sets)")
    p.add_argument("--components", type=int, default=40, metavar="K", help="shape prior components (default 40)")
    p.add_argument("--sex", choices=("female", "male"), help="the rig's sex (recorded on the template)")
    p.add_argument("--name", metavar="NAME", help="the template's prim name (default: from the rig's file name)")
    from ..jsonout import add_json_argument

    add_json_argument(p)
    p.add_argument("--out", required=True, metavar="TEMPLATE.usda", help="output template (.usda/.usdc)")


def default_reference():
    """The bundled MakeHuman template (the sample named 'template')."""
    from ..samples import sample_path

    return sample_path("template")


def example_bodies(reference, paths, explicit: bool):
    """(b, n_ref, 3) points of the sets at ``paths`` in the reference's topology, or None when the
    default sets (not ``explicit``) are in another topology."""
    import numpy as np

    from ..errors import TopologyError, UsdFormatError
    from ..usdio import examples as examples_io

    sets = []
    for p in paths:
        try:
            sets.append(examples_io.read_examples(p, reference).points)
        except (TopologyError, UsdFormatError):
            if explicit:
                raise
            return None  # the bundled sets are not in this reference's topology
    return np.concatenate(sets)


def prior_loader(points, components, source: str):
    """A function returning the ShapePrior (PCA) of ``points``, fitted only when called."""

    def load():
        from ..registration import fit_prior

        return fit_prior(points, components, source=source)

    return load


def run(args) -> int:
    from pathlib import Path

    from ..adopt.adopt import adopt
    from ..adopt.carry import read_joint_map
    from ..usdio import skel as skel_io
    from ..usdio.examples import identifier
    from ..usdio.stage import check_output_path, protect_inputs
    from ..usdio.surface_map import write_adopted

    out = check_output_path(args.out)
    ref_path = Path(args.reference) if args.reference else default_reference()
    protect_inputs(out, args.rig, ref_path, args.joint_map, *(args.examples or ()))
    rig = skel_io.read_template(args.rig, args.prim)
    reference = skel_io.read_template(ref_path)
    joint_map = (read_joint_map(args.joint_map, rig.rig.joint_paths, reference.rig.joint_paths)
                 if args.joint_map else None)
    name = identifier(args.name or Path(args.rig).stem)
    if args.examples:
        paths = [Path(p) for p in args.examples]
    else:
        paths = [p for p in (ref_path.parent / "examples_female.usdc", ref_path.parent / "examples_male.usdc")
                 if p.is_file()]
    bodies = example_bodies(reference, paths, bool(args.examples)) if paths else None
    prior = None if bodies is None else prior_loader(
        bodies, args.components, "PCA of " + ", ".join(Path(p).name for p in paths))
    adopted = adopt(rig, reference, joint_map=joint_map, sex=args.sex, name=name, what=str(args.rig),
                    reference_name=str(ref_path), prior=prior, bodies=bodies)
    write_adopted(adopted, out)
    rep = adopted.report
    if args.json:
        from ..jsonout import print_json

        print_json("adopt-template", out=str(out), name=name, vertices=rep["vertices"], joints=rep["joints"],
                   matched_joints=rep["matched_joints"], joint_matches=adopted.matches,
                   registration=rep["registration"], scale=rep["scale"],
                   surface_distance_mean_m=rep["surface_distance_mm"]["mean"] / 1e3,
                   surface_distance_max_m=rep["surface_distance_mm"]["max"] / 1e3,
                   rest_joint_offset_mean_m=rep["rest_joint_offset_mm"]["mean"] / 1e3,
                   rest_joint_offset_max_m=rep["rest_joint_offset_mm"]["max"] / 1e3)
        return 0
    from ..render.report import plural

    print(f"{out}: {name} adopted from {args.rig} ({rep['vertices']} vertices, {plural(rep['joints'], 'joint')}, "
          f"{rep['matched_joints']} matched to {ref_path.name}'s); reference on the rig's surface within "
          f"{rep['surface_distance_mm']['mean']:.2f} mm on average (by {rep['registration']}); regressed joints {rep['rest_joint_offset_mm']['mean']:.1f} mm from the rig's on average")
    return 0
