"""``usdbody import-makehuman``: build the UsdSkel body template from MakeHuman/MPFB2 assets."""

from __future__ import annotations

import time
import warnings

NAME = "import-makehuman"
HELP = "build the body template (skin, skeleton, skin weights) from MakeHuman assets"
DESCRIPTION = """Build the template asset from a MakeHuman/MPFB2 asset folder (3dobjs/base.obj,
mesh_metadata/, rigs/standard/, targets/macrodetails/): the `body` group of the base mesh shaped
as MakeHuman's default human (metres, Y up), every bone of the rig as a joint (bind transforms as
Blender builds bone matrices), skin weights pruned to --max-influences and renormalised.

--source defaults to the MakeHuman subset bundled with usdbody (`usdbody samples makehuman`
prints where it is); point it at a full MakeHuman/MPFB2 asset folder for other rigs or targets.

examples:
  usdbody import-makehuman --out template.usdc
  usdbody import-makehuman --source path/to/makehuman --rig default --out template_default.usdc"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("--source", default="makehuman", type=input_path, metavar="DIR",
                   help="MakeHuman asset folder (default: the bundled CC0 subset, sample name makehuman)")
    p.add_argument("--rig", default="game_engine", help="rig name: rigs/standard/rig.<name>.json (default: game_engine)")
    p.add_argument("--max-influences", type=int, default=4, metavar="N", help="joint influences per vertex (default 4)")
    p.add_argument("--no-regressor", action="store_true",
                   help="do not learn the surface-to-joint regressor (needs the full MakeHuman targets)")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    p.add_argument("--out", required=True, metavar="FILE", help="output .usda/.usdc")


def run(args) -> int:
    from ..makehuman.source import MakeHumanSource, build_template
    from ..usdio import skel as skel_io
    from ..usdio.stage import check_output_path

    from ..method.jointregressor import TRAINING_STEPS
    from ..progress import Steps

    out = check_output_path(args.out)
    t0 = time.perf_counter()
    with Steps(2 + (0 if args.no_regressor else TRAINING_STEPS) + 1, "import-makehuman",
               enabled=True if args.progress else None) as steps:
        steps.say("reading the MakeHuman assets")
        source = MakeHumanSource(args.source)
        steps.say(f"building the template (rig {args.rig})")
        template, report = build_template(source, rig=args.rig, max_influences=args.max_influences)
        regressor_note = "no joint regressor (--no-regressor)"
        if not args.no_regressor:
            template, regressor_note = _with_regressor(source, template, steps.say)
        steps.say(f"writing {out.name}")
        skel_io.write_template(template, out)
    for w in report.warnings:
        warnings.warn(w)
    print(f"{out}: {report.n_vertices} vertices, {report.n_joints} joints (rig {report.rig}), "
          f"<= {args.max_influences} influences per vertex")
    print(f"  pruning dropped {100 * report.dropped_weight_share:.3f} % of the skin weight; "
          f"{report.n_unweighted} unweighted vertices bound to the nearest joint")
    print(f"  {regressor_note}")
    print(f"  {time.perf_counter() - t0:.2f} s")
    return 0


def _with_regressor(source, template, progress=None):
    """Learn the joint regressor when the source has the targets it needs; say what happened."""
    from ..method.jointregressor import attach_regressor, train_for_template

    regressor, note = train_for_template(source, template, progress=progress)
    if regressor is None:
        warnings.warn(f"{source.root}: {note}; joints will follow the skinning fit only")
        return template, f"no joint regressor ({note})"
    return attach_regressor(template, regressor), note
