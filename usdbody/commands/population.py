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

--twins LO HI makes the same people at two weights (longitudinal training pairs for `fit
--pairs`): person i is drawn as without --twins, then built at a weight slider drawn uniform in LO
and at one in HI (each a value or a range A:B, e.g. 0.1:0.3 0.7:0.9), and --out takes two files,
state LO then state HI, with the same body names. The weights come from the seed too.

--source defaults to the MakeHuman subset bundled with usdbody (`usdbody samples makehuman`).

example:
  usdbody population --count 60 --sex female --seed 1001 --template template --out examples_female.usdc
  usdbody population --count 60 --sex male --seed 22 --skew 0 --twins 0.1:0.3 0.7:0.9 --template template \
      --out light_male.usdc heavy_male.usdc"""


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
    p.add_argument("--twins", nargs=2, metavar=("LO", "HI"),
                   help="the same people at two weight sliders (each a value or a range A:B); --out then takes "
                        "two files")
    p.add_argument("--out", required=True, metavar="FILE", nargs="+",
                   help="output .usda/.usdc (two with --twins: state LO, state HI)")


def _weight_range(text: str) -> tuple:
    """'0.7' or '0.7:0.9' -> (lo, hi) within [0, 1]; ParameterError otherwise."""
    from ..errors import ParameterError

    parts = text.split(":")
    try:
        lo, hi = (float(parts[0]), float(parts[-1])) if len(parts) <= 2 else (None, None)
    except ValueError:
        lo = hi = None
    if lo is None or not (0.0 <= lo <= hi <= 1.0):
        raise ParameterError(f"--twins {text!r}: expected a weight slider or a range A:B with 0 <= A <= B <= 1")
    return lo, hi


def run(args) -> int:
    from ..errors import ParameterError
    from ..makehuman.population import sample_population
    from ..makehuman.source import MakeHumanSource, build_template
    from ..usdio import examples as examples_io
    from ..usdio import skel as skel_io
    from ..usdio.stage import protect_inputs
    from ..usdio.stage import check_output_path

    outs = [check_output_path(o) for o in args.out]
    if len(outs) != (2 if args.twins else 1):
        raise ParameterError(f"--out: {len(outs)} files given, expected " + ("two (state LO, state HI) with --twins"
                                                                           if args.twins else "one (two need --twins)"))
    if len(outs) == 2 and outs[0].resolve() == outs[1].resolve():
        raise ParameterError(f"--out: {outs[0]} twice; the two states need two files")
    for out in outs:
        protect_inputs(out, args.template)
    weights = tuple(_weight_range(w) for w in args.twins) if args.twins else None
    if not 1 <= args.count <= MAX_COUNT:
        raise ParameterError(f"--count {args.count}: expected 1 to {MAX_COUNT} bodies (a set is held in memory; "
                             f"write several sets for more)")
    if not -1.0 < args.skew < 1.0:
        raise ParameterError(f"--skew {args.skew}: expected a correlation strictly between -1 and 1")
    t0 = time.perf_counter()
    source = MakeHumanSource(args.source)
    template = skel_io.read_template(args.template) if args.template else build_template(source)[0]
    if weights:
        from ..makehuman.population import twin_population

        sets = twin_population(source, args.count, args.sex, args.seed, weights, skew=args.skew, template=template)
    else:
        sets = (sample_population(source, args.count, args.sex, args.seed, skew=args.skew, template=template),)
    written = []
    try:
        for out, bodies in zip(outs, sets):
            new = not out.exists()
            path = examples_io.write_examples(template, bodies, out)
            if new:
                written.append(path)
    except BaseException:
        for path in written:  # a new first state without its second is half a result
            path.unlink(missing_ok=True)
        raise
    from ..render.report import plural

    for i, (out, bodies) in enumerate(zip(outs, sets)):
        stature = (bodies.points[..., 1].max(axis=1) - bodies.points[..., 1].min(axis=1)) * 100
        twins = f" at weight {args.twins[i]}" if weights else ""
        print(f"{out}: {plural(len(bodies), args.sex + ' body')}, seed {args.seed}, skew {args.skew:+.2f}{twins}; "
              f"stature {stature.min():.1f}-{stature.max():.1f} cm ({time.perf_counter() - t0:.1f} s)")
    return 0
