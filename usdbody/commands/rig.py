"""``usdbody rig``: turn a body in correspondence into an animatable UsdSkel asset like the template."""

from __future__ import annotations

NAME = "rig"
HELP = "rig a body in correspondence: fitted skeleton, its own rest shape, the template's skin weights"
DESCRIPTION = """Auto-rig a body that shares the template's topology (a correspondence-set entry, a
mesh prim, or an OBJ/PLY in template order): the body's own points in the dress pose, joints placed
by the template's joint regressor (or the skinning fit) with the template's orientations and no
scale, and the skin weights carried over (the rebinding of the paper's Appendix A).

example:
  usdbody rig examples_female --body female_007 --template template --out female_007.usdc"""


def add_arguments(p):
    from ..limits import positive_float
    from ..samples import input_path

    p.add_argument("body", metavar="BODY", type=input_path, help="correspondence set, USD asset, OBJ or PLY")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--body", dest="body_name", metavar="NAME", help="the body of a correspondence set")
    g.add_argument("--prim", metavar="PATH", help="the SkelRoot prim of a USD asset")
    p.add_argument("--template", required=True, metavar="T", type=input_path,
                   help="template asset (or the sample name template)")
    p.add_argument("--sex", choices=("female", "male"), help="the body's sex, when the file does not record it")
    p.add_argument("--mesh-scale", type=positive_float, default=1.0, metavar="S",
                   help="OBJ/PLY input: metres per file unit (default 1; 0.01 for cm)")
    p.add_argument("--mesh-up", choices=("y", "z"), default="y", help="OBJ/PLY input: the file's up axis (default y)")
    p.add_argument("--out", required=True, metavar="FILE", help="output .usda/.usdc")
    from ..jsonout import add_json_argument

    add_json_argument(p)


def rig_loaded(template, loaded, name=None):
    """A rigged Template for a LoadedBody, its provenance in ``info``."""
    from ..method.bodyvector import rig_body
    from ..types import topology_checksum
    from ..usdio.examples import identifier

    name = identifier(name or loaded.name)
    rigged = rig_body(template, loaded.points, name=name)
    info = {"sex": loaded.sex, "rig": dict(template.info).get("rig", ""), "source_body": loaded.name,
            "template_topology": topology_checksum(template),
            "joints": "regressor" if template.joint_regressor is not None else "skinning fit"}
    for key in ("landmarks", "joint_matches"):  # an adopted template's: the body measures and animates alone
        if key in dict(template.info):
            info[key] = dict(template.info)[key]
    return rigged.replace(info=info)


def run(args) -> int:
    import numpy as np

    from ..errors import InputError
    from ..method.skinning import skin_pose
    from ..usdio import skel as skel_io
    from ..usdio.bodies import load_bodies
    from ..usdio.stage import protect_inputs
    from ..usdio.stage import check_output_path

    out = check_output_path(args.out)
    protect_inputs(out, args.body, args.template)
    template = skel_io.read_template(args.template)
    bodies = load_bodies(args.body, body=args.body_name, prim=args.prim, template=template, sex=args.sex,
                         mesh_scale=args.mesh_scale, mesh_up=args.mesh_up)
    if len(bodies) != 1:
        raise InputError(f"{args.body}: holds {len(bodies)} bodies; pick one with --body NAME")
    rigged = rig_loaded(template, bodies[0])
    err = np.abs(skin_pose(rigged, rigged.rig.rest_transforms) - bodies[0].points).max()
    skel_io.write_template(rigged, out)
    moved = np.linalg.norm(rigged.rig.bind_positions - template.rig.bind_positions, axis=1)
    if args.json:
        from ..jsonout import print_json

        print_json("rig", out=str(out), name=rigged.name, sex=bodies[0].sex, source_body=bodies[0].name,
                   joints=rigged.n_joints, vertices=rigged.n_vertices, joints_by=rigged.info["joints"],
                   joint_moved_mean_m=float(moved.mean()), joint_moved_max_m=float(moved.max()),
                   rest_skinning_error_m=float(err))
        return 0
    print(f"{out}: {rigged.name} rigged ({rigged.n_joints} joints, joints by {rigged.info['joints']}); "
          f"joints moved {moved.mean() * 1000:.1f} mm on average from the template's; "
          f"rest-pose skinning error {err:.1e} m")
    return 0
