"""``usdbody report``: a fitted model's summary, the paper's Tables 1-2 as CSV and Figs. 2-3 as PNG."""

from __future__ import annotations

NAME = "report"
HELP = "write a Markdown report, full-precision CSV tables and figures of a fitted model"
DESCRIPTION = """Describe a model asset from `usdbody fit` in the folder DIR (created if missing):

  report.md         bodies, parameters (units, ranges), PCA components per group, calibration
                    (slopes before/after, weight range, negative weights), the significant
                    regressions like the paper's Tables 1 (skeleton) and 2 (displacements)
  calibration.csv   name, each parameter's measured value, weight; one row per body
  coefficients.csv  name, one column <group>:<index> per PCA component
  regression.csv    one row per component: group, component, n, r2, f_ratio, f_p_value,
                    intercept, intercept_se, then <param>, <param>_se, <param>_t, <param>_p
  person_regression.csv  the same for the person model's terms (parameters, identity
                    coordinates, interactions), when the model has them
  pairs_regression.csv   the same for the change learned from pairs (fit --pairs)
  fig_component_<param>.png  the component with the largest partial F for the parameter,
                    against it, with the weighted regression line and one residual (Figs. 2-3)
  fig_calibration.png        stature against fat % before and after calibration

Floats in the CSV files are written at full precision. The figures need matplotlib (an optional
extra); without it they are skipped and report.md says so. Existing files of these names in DIR
are replaced.

example:
  usdbody report female_model.usdc --out female_report"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("model", metavar="MODEL", type=input_path, help="model asset (.usda/.usdc) from `usdbody fit`")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    p.add_argument("--no-plots", action="store_true", help="write only the Markdown and CSV files")


def output_folder(path):
    """``path`` as a writable folder, created if missing; OutputError naming it otherwise."""
    import os
    from pathlib import Path

    from ..errors import OutputError

    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: --out exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create the output folder ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: output folder is not writable")
    return out


def run(args) -> int:
    from pathlib import Path

    from ..render.report import group_skipped, plural, write_model_report
    from ..usdio.model import read_model

    from ..atomic import output_folder_run

    model, _, _ = read_model(args.model)  # before creating DIR: a bad MODEL leaves nothing behind
    with output_folder_run(args.out):  # a failure part way removes what this run added
        out = output_folder(args.out)
        result = write_model_report(model, out, Path(args.model).name, plots=not args.no_plots)
    print(f"{out}: report of {args.model} ({plural(len(model.body_names_), 'body')}, "
          f"{plural(model.regression_.n_responses, 'component')})")
    for name in result["files"]:
        print(f"  wrote {out / name}")
    for reason, names in group_skipped(result["skipped"]):
        print(f"  skipped {', '.join(names)}: {reason}")
    return 0
