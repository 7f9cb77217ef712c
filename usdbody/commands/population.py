"""``usdbody population``: a correspondence set of MakeHuman bodies with random, skewed sliders."""

from __future__ import annotations

import time

MAX_COUNT = 10_000  # bodies held in memory at once (13,380 vertices: about 3.2 GB of float64 points)

NAME = "population"
HELP = "generate a correspondence set of adult MakeHuman bodies (skewed like the paper's sample)"
DESCRIPTION = """Generate --count adult bodies of one sex from the MakeHuman targets: random muscle,
weight, height, proportions and ethnicity, plus moderate random local modifiers (torso, hip,
stomach, buttocks, breast, legs, arms, neck, pelvis). --skew sets the correlation of the height
and weight sliders (default -0.6: tall-slim and short-heavy bodies overrepresented, as in the
paper's sample; 0 for none). At most 10,000 bodies per set (they are held in memory: about 3 GB;
make several sets for more). Each body stores its generator parameters and the reference joint
positions that the template rig's placement rules give on the full MakeHuman mesh.

--source defaults to the MakeHuman subset bundled with usdbody (`usdbody samples makehuman`).

example:
  usdbody population --count 60 --sex female --seed 1001 --template template --out examples_female.usdc"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("--source", default="makehuman", type=input_path, metavar="DIR",
                   help="MakeHuman asset folder with targets/ (default: the bundled subset, sample name makehuman)")
    p.add_argument("--count", required=True, type=int, metavar="N", help="number of bodies")
    p.add_argument("--sex", required=True, choices=("female", "male"))
    p.add_argument("--seed", required=True, type=int, metavar="S", help="random seed (same seed, same bytes)")
    p.add_argument("--skew", type=float, default=-0.6, metavar="R",
                   help="correlation of height and weight sliders, in (-1, 1) (default -0.6)")
    p.add_argument("--template", metavar="T", type=input_path, help="template asset whose topology and rig the set uses "
                                                   "(default: built from --source with the game_engine rig)")
    p.add_argument("--out", required=True, metavar="FILE", help="output .usda/.usdc")


def run(args) -> int:
    from ..errors import ParameterError
    from ..makehuman.population import sample_population
    from ..makehuman.source import MakeHumanSource, build_template
    from ..usdio import examples as examples_io
    from ..usdio import skel as skel_io
    from ..usdio.stage import protect_inputs
    from ..usdio.stage import check_output_path

    out = check_output_path(args.out)
    protect_inputs(out, args.template)
    if not 1 <= args.count <= MAX_COUNT:
        raise ParameterError(f"--count {args.count}: expected 1 to {MAX_COUNT} bodies (a set is held in memory; "
                             f"write several sets for more)")
    if not -1.0 < args.skew < 1.0:
        raise ParameterError(f"--skew {args.skew}: expected a correlation strictly between -1 and 1")
    t0 = time.perf_counter()
    source = MakeHumanSource(args.source)
    template = skel_io.read_template(args.template) if args.template else build_template(source)[0]
    bodies = sample_population(source, args.count, args.sex, args.seed, skew=args.skew, template=template)
    examples_io.write_examples(template, bodies, out)
    stature = (bodies.points[..., 1].max(axis=1) - bodies.points[..., 1].min(axis=1)) * 100
    from ..render.report import plural

    print(f"{out}: {plural(len(bodies), args.sex + ' body')}, seed {args.seed}, skew {args.skew:+.2f}; "
          f"stature {stature.min():.1f}-{stature.max():.1f} cm ({time.perf_counter() - t0:.1f} s)")
    return 0
