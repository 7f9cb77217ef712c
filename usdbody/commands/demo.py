"""``usdbody demo``: the whole pipeline on the sample assets, with an index that explains every output."""

from __future__ import annotations

NAME = "demo"
HELP = "run the whole pipeline on the bundled sample assets and write an explained index"
DESCRIPTION = """Run the pipeline end to end on sample_assets/: fit the calibrated female model and
write its report, rig two sample women, modify each (fat % at the sample's 5th and 95th
percentiles, a lower and a higher hip-to-waist ratio, stature -8 / +8 cm, all --exact), animate
them with the procedural walk, draw previews, validate every USD file, and write index.md.

With --template, the same runs on another template: a studio rig adopted with adopt-template gets
the sample women moved onto its topology first, and every output carries the rig's joints.

examples:
  usdbody demo --out demo
  usdbody demo --template char_template.usda --out demo_char"""

N_BODIES = 2


def add_arguments(p):
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created; files in it are replaced)")
    p.add_argument("--samples", metavar="DIR", help="sample assets folder (default: the repository's sample_assets)")
    p.add_argument("--template", metavar="T",
                   help="run on this template instead of the sample one: an adopted studio rig (usdbody "
                        "adopt-template; the sample women are moved onto it first with transfer) or a template "
                        "in the sample sets' topology")


def _sample_dir(arg):
    from pathlib import Path

    from ..errors import InputError

    if arg:
        d = Path(arg)
    else:
        d = Path(__file__).resolve().parents[2] / "sample_assets"
    if not (d / "template.usda").is_file() or not (d / "examples_female.usdc").is_file():
        raise InputError(f"{d}: not a sample assets folder (expected template.usda and examples_female.usdc); "
                         f"pass --samples DIR")
    return d


def run(args) -> int:
    import contextlib
    import io
    import sys
    import time
    from pathlib import Path

    from ..cli import main
    from ..errors import ComputationError
    from ..usdio.model import read_model
    from .report import output_folder

    samples = _sample_dir(args.samples)
    out = output_folder(args.out)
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
            sys.stderr.write(buf.getvalue())
            raise ComputationError(f"demo step failed (exit {rc}): usdbody {' '.join(argv)}")
        steps.append((label, argv))
        return buf.getvalue()

    template = str(samples / "template.usda")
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
    fat, hwr = m.measurements_["fat_percent"], m.measurements_["hip_waist_ratio"]
    w = m.weights_ / m.weights_.sum()
    fat_lo, fat_hi = _weighted_percentile(fat, w, 5), _weighted_percentile(fat, w, 95)
    hwr_lo, hwr_hi = _weighted_percentile(hwr, w, 10), _weighted_percentile(hwr, w, 90)
    walk = sorted((samples / "motions").glob("*walk*.usd*"))
    outputs = []
    for body in _typical_bodies(m, fat_lo, fat_hi):
        rigged = out / f"{body}_rigged.usda"
        step(f"rigging {body}", ["rig", examples, "--body", body, "--template", template, "--out", str(rigged)])
        stature = _measured(step, rigged)
        shapes = out / f"{body}_shapes.usda"
        step(f"modifying {body} (6 variants, --exact)", [
            "modify", str(model), str(rigged), "--exact",
            "--variant", f"fat_low:fat_percent={fat_lo:.2f}", "--variant", f"fat_high:fat_percent={fat_hi:.2f}",
            "--variant", f"hwr_low:hip_waist_ratio={hwr_lo:.4f}", "--variant", f"hwr_high:hip_waist_ratio={hwr_hi:.4f}",
            "--variant", f"short:stature_cm={stature - 8:.2f}", "--variant", f"tall:stature_cm={stature + 8:.2f}",
            "--out", str(shapes)])
        step(f"previewing {body}'s variants", ["preview", str(shapes), "--all-variants", "--out",
                                               str(out / f"{body}_shapes.png")])
        entry = {"body": body, "rigged": rigged, "shapes": shapes, "preview": out / f"{body}_shapes.png"}
        if walk:
            walked = out / f"{body}_walk.usda"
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
    _write_index(out, model, outputs, (fat_lo, fat_hi, hwr_lo, hwr_hi), walk, usd_files, time.perf_counter() - t0)
    print(f"[{time.perf_counter() - t0:5.1f} s] done: open {out / 'index.md'}")
    return 0


def _typical_bodies(model, fat_lo, fat_hi):
    """The N_BODIES sample bodies nearest the middle of the fat range, so both directions show."""
    import numpy as np

    fat = model.measurements_["fat_percent"]
    order = np.argsort(np.abs(fat - 0.5 * (fat_lo + fat_hi)), kind="stable")
    return [model.body_names_[i] for i in order[:N_BODIES]]


def _weighted_percentile(x, w, q):
    import numpy as np

    order = np.argsort(x, kind="stable")
    cw = np.cumsum(np.clip(w[order], 0, None))
    return float(np.interp(q / 100 * cw[-1], cw, x[order]))


def _measured(step, rigged):
    import json

    text = step(f"measuring {rigged.stem}", ["measure", str(rigged), "--json"])
    return float(json.loads(text)["bodies"][0]["stature_cm"])


def _write_index(out, model, outputs, targets, walk, usd_files, seconds):
    from ..report import write_text_atomic

    fat_lo, fat_hi, hwr_lo, hwr_hi = targets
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
        "every PCA coefficient on fat %, hip-to-waist ratio and stature. Its `/Preview` prim shows the "
        "displacement bases as blend shapes in usdview or Blender.",
        "- [`report/report.md`](report/report.md): the model's tables and plots in the style of the paper "
        "(calibration weights, coefficients, regression statistics as CSV at full precision).",
        "",
        "## Two women, seven shapes each",
        "",
        f"Each `*_shapes.usda` holds one SkelRoot with a `bodyShape` variant set: `original`, then fat % at the "
        f"sample's 5th and 95th percentiles (`fat_low` {fat_lo:.1f} %, `fat_high` {fat_hi:.1f} %), a lower and a "
        f"higher hip-to-waist ratio (`hwr_low` {hwr_lo:.3f}, `hwr_high` {hwr_hi:.3f}), and stature "
        "8 cm lower and higher (`short`, `tall`). Parameters a variant does not name keep the woman's own "
        "values; `--exact` iterated until the measured results met the targets.",
        "",
    ]
    for e in outputs:
        lines += [f"### {e['body']}", "",
                  f"- [`{rel(e['rigged'])}`]({rel(e['rigged'])}): the sample body rigged: its own rest shape, "
                  "the template skeleton moved to its joints, the template's skin weights.",
                  f"- [`{rel(e['shapes'])}`]({rel(e['shapes'])}): the seven shapes as variants; each variant "
                  "carries its own skeleton, points and skin weights, and its target and measured parameters "
                  "(BodyShapeAPI). Blend shapes `per_unit_*` dial the rest shape per unit of each parameter.",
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
              "`usdbody export-variant " + rel(outputs[0]["shapes"]) + " --variant fat_high --out fat_high.usda` "
              "and import that (File > Import > Universal Scene Description).",
              "", "## Every USD file written", ""]
    lines += [f"- `{p.name}`" for p in usd_files]
    write_text_atomic(out / "index.md", "\n".join(lines) + "\n")
