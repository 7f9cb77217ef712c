"""``usdbody demo``: the whole pipeline on the sample assets, with an index that explains every output."""

from __future__ import annotations

NAME = "demo"
HELP = "run the whole pipeline on the bundled sample assets and write an explained index"
DESCRIPTION = """Run the pipeline end to end on the bundled sample assets: fit the calibrated female
model and write its report, rig two visibly different sample women (the shortest and lightest,
and the tallest and heaviest, with an ordinary hip-to-waist ratio), modify each (fat % and
hip-to-waist ratio one sample SD down and up, stature -8 / +8 cm, every target kept within 2 SD of
the sample mean, all --exact), animate them with the procedural walk, draw previews, validate
every USD file, and write index.md.

With --template, the same runs on another template: a studio rig adopted with adopt-template gets
the sample women moved onto its topology first, and every output carries the rig's joints.

examples:
  usdbody demo --out demo
  usdbody demo --template char_template.usda --out demo_char"""

STEP_SD = 1.0  # fat % and hip/waist variants: one weighted sample SD down and up
STATURE_STEP_CM = 8.0
LIMIT_SD = 1.95  # targets stay inside the 2 SD that modify warns beyond
HWR_ORDINARY_SD = 1.75  # the two women's own hip/waist stays within this, so both directions have room


def add_arguments(p):
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created; files in it are replaced)")
    p.add_argument("--samples", metavar="DIR", help="sample assets folder (default: the bundled samples; see `usdbody samples`)")
    p.add_argument("--template", metavar="T",
                   help="run on this template instead of the sample one: an adopted studio rig (usdbody "
                        "adopt-template; the sample women are moved onto it first with transfer) or a template "
                        "in the sample sets' topology")


def _sample_dir(arg):
    from pathlib import Path

    from ..errors import InputError

    if not arg:
        from ..samples import sample_dir

        return sample_dir()
    d = Path(arg)
    if not (d / "template.usda").is_file() or not (d / "examples_female.usdc").is_file():
        raise InputError(f"{d}: not a sample assets folder (expected template.usda and examples_female.usdc); "
                         f"pass --samples DIR")
    return d


def run(args) -> int:
    from ..atomic import output_folder_run
    from .report import output_folder

    samples = _sample_dir(args.samples)
    with output_folder_run(args.out):  # a failed demo leaves no partial (or empty) folder
        return _run(args, samples, output_folder(args.out))


def _run(args, samples, out) -> int:
    import contextlib
    import io
    import time
    from pathlib import Path

    from ..cli import main
    from ..errors import ComputationError, InputError
    from ..usdio.model import read_model

    t0 = time.perf_counter()
    log = io.StringIO()
    steps = []

    def step(label, argv):
        print(f"[{time.perf_counter() - t0:5.1f} s] {label}", flush=True)
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            rc = main(argv)
        log.write(f"$ usdbody {' '.join(argv)}\n{buf.getvalue()}\n")
        if rc != 0:
            said = [ln for ln in buf.getvalue().splitlines() if ln.startswith("usdbody ")]
            why = said[-1] if said else f"exit {rc}"
            # The step's own exit code: 2 when the input is at fault, 1 for other failures.
            raise (InputError if rc == 2 else ComputationError)(
                f"step failed: usdbody {' '.join(argv)}: {why}")
        steps.append((label, argv))
        return buf.getvalue()

    # The bundled template is text (.usda); the demo's files reference a crate copy beside them, so
    # every output passes validators that want large arrays in crate files, and the folder stands alone.
    from ..usdio import skel as skel_io

    try:
        template = str(skel_io.write_template(skel_io.read_template(samples / "template.usda"),
                                              out / "template.usdc"))
    except InputError as exc:
        raise InputError(f"step failed: copying the template to {out / 'template.usdc'}: {exc}") from None
    examples = str(samples / "examples_female.usdc")
    if args.template:
        from ..usdio.surface_map import read_surface_maps

        if read_surface_maps(args.template) is not None:
            moved = str(out / "examples_female_on_template.usdc")
            step("moving the sample women onto the template's topology",
                 ["transfer", examples, "--to", str(args.template), "--reference", template, "--out", moved])
            examples = moved
        template = str(args.template)
    model = out / "female_model.usdc"
    step("fitting the calibrated female model", ["fit", "--template", template, "--examples", examples,
                                                  "--calibrate", "--bounds", "0.1", "10", "--out", str(model)])
    step("writing the model report", ["report", str(model), "--out", str(out / "report")])
    m, _, _ = read_model(model)
    walk = sorted((samples / "motions").glob("*walk*.usd*"))
    outputs = []
    for role, body in zip(("short and light", "tall and heavy"), contrasting_bodies(m)):
        rigged = out / f"{body}_rigged.usdc"
        step(f"rigging {body} ({role})", ["rig", examples, "--body", body, "--template", template,
                                          "--out", str(rigged)])
        own = _measured(step, rigged)
        shapes = out / f"{body}_shapes.usdc"
        targets = variant_targets(m, own)
        step(f"modifying {body} (6 variants, --exact)", [
            "modify", str(model), str(rigged), "--exact",
            *[a for name, (p, v) in targets.items() for a in ("--variant", f"{name}:{p}={v:.4f}")],
            "--out", str(shapes)])
        step(f"previewing {body}'s variants", ["preview", str(shapes), "--all-variants", "--out",
                                               str(out / f"{body}_shapes.png")])
        entry = {"body": body, "role": role, "own": own, "targets": targets, "rigged": rigged, "shapes": shapes,
                 "preview": out / f"{body}_shapes.png"}
        if walk:
            walked = out / f"{body}_walk.usdc"
            step(f"animating {body} with {walk[0].name}", ["animate", str(shapes), "--animation", str(walk[0]),
                                                           "--out", str(walked)])
            step(f"previewing {body} mid-walk", ["preview", str(walked), "--all-variants", "--frame", "6", "--joints",
                                                "--out", str(out / f"{body}_walk.png")])
            entry.update(walk=walked, walk_preview=out / f"{body}_walk.png")
        outputs.append(entry)
    # Only what this run wrote: the folder may hold other files.
    usd_files = sorted({Path(a) for _, argv in steps for i, a in enumerate(argv)
                        if i and argv[i - 1] == "--out" and Path(a).suffix.startswith(".usd")})
    for p in usd_files:
        step(f"validating {p.name}", ["validate", str(p)])
    (out / "demo.log").write_text(log.getvalue())
    _write_index(out, model, m, outputs, walk, usd_files, time.perf_counter() - t0)
    print(f"[{time.perf_counter() - t0:5.1f} s] done: open {out / 'index.md'}")
    return 0


def _z(model, name):
    """(n,) each sample body's measured ``name`` in weighted SDs from the weighted mean."""
    p = next(p for p in model.parameters_ if p.name == name)
    return (model.measurements_[name] - p.mean) / p.std


def contrasting_bodies(model) -> tuple:
    """(short and light, tall and heavy): the sample women lowest and highest in BOTH stature and fat %.

    Ranked by the less extreme of their two z-scores, among women whose hip/waist ratio is within
    HWR_ORDINARY_SD of the mean (so its variants can go both ways). Ties break by name order.
    """
    import numpy as np

    zf, zs, zh = _z(model, "fat_percent"), _z(model, "stature_cm"), _z(model, "hip_waist_ratio")
    ok = np.abs(zh) <= HWR_ORDINARY_SD
    low = np.where(ok, np.maximum(zf, zs), np.inf)
    high = np.where(ok, np.minimum(zf, zs), -np.inf)
    return model.body_names_[int(np.argmin(low))], model.body_names_[int(np.argmax(high))]


def variant_targets(model, own) -> dict:
    """{variant: (parameter, target)} for one woman: fat % and hip/waist STEP_SD down and up, stature
    STATURE_STEP_CM down and up, each clipped to LIMIT_SD of the weighted sample mean."""
    import numpy as np

    info = {p.name: p for p in model.parameters_}

    def clip(name, v):
        p = info[name]
        return float(np.clip(v, p.mean - LIMIT_SD * p.std, p.mean + LIMIT_SD * p.std))

    fat, hwr = own["fat_percent"], own["hip_waist_ratio"]
    sd_f, sd_h = info["fat_percent"].std, info["hip_waist_ratio"].std
    return {"fat_low": ("fat_percent", clip("fat_percent", fat - STEP_SD * sd_f)),
            "fat_high": ("fat_percent", clip("fat_percent", fat + STEP_SD * sd_f)),
            "hwr_low": ("hip_waist_ratio", clip("hip_waist_ratio", hwr - STEP_SD * sd_h)),
            "hwr_high": ("hip_waist_ratio", clip("hip_waist_ratio", hwr + STEP_SD * sd_h)),
            "short": ("stature_cm", clip("stature_cm", own["stature_cm"] - STATURE_STEP_CM)),
            "tall": ("stature_cm", clip("stature_cm", own["stature_cm"] + STATURE_STEP_CM))}


def _info(model, name):
    return next(p for p in model.parameters_ if p.name == name)


def _measured(step, rigged):
    """The rigged body's measurements {field: value} (via `usdbody measure --json`)."""
    import json

    text = step(f"measuring {rigged.stem}", ["measure", str(rigged), "--json"])
    return {k: v for k, v in json.loads(text)["bodies"][0].items() if isinstance(v, float)}


def _write_index(out, model, fitted, outputs, walk, usd_files, seconds):
    from ..render.report import write_text_atomic

    rel = lambda p: p.relative_to(out).as_posix()  # noqa: E731
    lines = [
        "# usdbody demo",
        "",
        f"The whole pipeline ran on the bundled sample assets in {seconds:.0f} s. Every USD file below passed "
        "`usdbody validate`. `demo.log` holds each command and what it printed.",
        "",
        "## The model",
        "",
        f"- [`{rel(model)}`]({rel(model)}): the body-shape model fitted on 60 sample women. It measures each "
        "woman, splits her into a skeleton part and a displacement part, runs a PCA per component group, "
        "reweights the sample so stature and fat % are uncorrelated (weights kept in [0.1, 10]), and regresses "
        "every PCA coefficient on fat %, hip-to-waist ratio and stature. Its `/BodyModel/Preview` prim shows "
        "the displacement bases as blend shapes in usdview or Blender.",
        "- [`template.usdc`](template.usdc): the bundled template as a crate file; the model and the rigged "
        "bodies are built on it, so this folder stands on its own.",
        "- [`report/report.md`](report/report.md): the model's tables and plots in the style of the paper "
        "(calibration weights, coefficients, regression statistics as CSV at full precision).",
        "",
        "## Two women, seven shapes each",
        "",
        "Two sample women as different as the sample allows: the one lowest in both stature and fat %, and the "
        "one highest in both (among those with an ordinary hip-to-waist ratio). Each keeps who she is through "
        "every change: the model moves her along the parameters and keeps her own residual.",
        "",
        "Each `*_shapes.usdc` holds one SkelRoot with a `bodyShape` variant set, in this order: `original`, then "
        f"fat % one sample SD ({_info(fitted, 'fat_percent').std:.1f} %) lower and higher (`fat_low`, `fat_high`), "
        f"the hip-to-waist ratio one SD ({_info(fitted, 'hip_waist_ratio').std:.3f}) lower and higher (`hwr_low`, "
        f"`hwr_high`), and stature {STATURE_STEP_CM:g} cm lower and higher (`short`, `tall`). Targets stay within "
        f"{LIMIT_SD:g} SD of the sample mean, so a woman near the sample's edge moves less that way. Parameters a "
        "variant does not name keep the woman's own values; `--exact` iterated until the measured results met "
        "the targets.",
        "",
    ]
    for e in outputs:
        own = e["own"]
        cells = ", ".join(f"`{n}` {v:.{3 if p == 'hip_waist_ratio' else 1}f}" for n, (p, v) in e["targets"].items())
        lines += [f"### {e['body']}: {e['role']}", "",
                  f"She measures {own['stature_cm']:.1f} cm, {own['fat_percent']:.1f} % fat, hip-to-waist ratio "
                  f"{own['hip_waist_ratio']:.3f}. Targets: {cells}.", "",
                  f"- [`{rel(e['rigged'])}`]({rel(e['rigged'])}): the sample body rigged: its own rest shape, "
                  "the template skeleton moved to its joints, the template's skin weights.",
                  f"- [`{rel(e['shapes'])}`]({rel(e['shapes'])}): the seven shapes as variants; each variant "
                  "carries its own skeleton, points and skin weights, and its target and measured parameters "
                  "(BodyShapeAPI). Blend shapes `<param>_plus_1sd` and `<param>_minus_1sd` dial the rest shape by "
                  "up to one sample SD either way on a 0..1 slider.",
                  f"- [`{rel(e['preview'])}`]({rel(e['preview'])}): every variant, front and side, at one scale.",
                  "", f"![{e['body']} variants]({rel(e['preview'])})", ""]
        if "walk" in e:
            lines += [f"- [`{rel(e['walk'])}`]({rel(e['walk'])}): the same asset with the procedural walk "
                      f"(`{walk[0].name}`) bound, so every variant walks with its own proportions.",
                      f"- [`{rel(e['walk_preview'])}`]({rel(e['walk_preview'])}): frame 6 of the walk for every "
                      "variant, joints drawn.", "", f"![{e['body']} walking]({rel(e['walk_preview'])})", ""]
    lines += ["## Looking at the results", "",
              "- usdview: `usdview " + rel(outputs[0]["shapes"]) + "`, then pick a variant in the "
              "Variants section of the prim's Metadata tab (`bodyShape`).",
              "- Blender imports only the authored variant selection: flatten the one you want with "
              "`usdbody export-variant " + rel(outputs[0]["shapes"]) + " --variant fat_high --out fat_high.usdc` "
              "and import that (File > Import > Universal Scene Description).",
              "", "## Every USD file written", ""]
    lines += [f"- `{p.name}`" for p in usd_files]
    write_text_atomic(out / "index.md", "\n".join(lines) + "\n")
