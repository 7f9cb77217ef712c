"""Plain-text tables, CSV files and Markdown reports for measurements and models."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from ..atomic import write_text
from ..method.anthropometry import SHORT



def _fmt(v, column: str = "") -> str:
    """One precision per column: 3 decimals for ratios, 1 for lengths (cm) and percentages."""
    if isinstance(v, float):
        return f"{v:.3f}" if column.endswith("ratio") else f"{v:.1f}"
    return str(v)


def plural(n: int, noun: str, plural_form: str | None = None) -> str:
    """``"1 body"``, ``"2 bodies"``, ``"0 warnings"``: a count with its noun in the right number."""
    if n == 1:
        return f"1 {noun}"
    if plural_form is None:
        plural_form = noun[:-1] + "ies" if noun.endswith("y") and noun[-2:-1] not in "aeiou" else noun + "s"
    return f"{n} {plural_form}"


UNIT_SYMBOLS = {"percent": "%", "cm": "cm", "ratio": "ratio"}
ZERO_SLOPE = 1e-9  # below this a calibrated slope is rounding noise of an exact zero


def slope_unit(response: str, regressor: str) -> str:
    """``"cm/%"``: the unit of the slope of ``response`` on ``regressor`` (parameter names)."""
    from ..method.model import unit_of

    return f"{UNIT_SYMBOLS.get(unit_of(response), '1')}/{UNIT_SYMBOLS.get(unit_of(regressor), '1')}"


def format_slope(value: float, response: str, regressor: str, digits: int = 4) -> str:
    """A slope with its unit, ``"-0.4117 cm/%"``; near-zero values (|v| < 1e-9) as ``"0 cm/%"``."""
    v = float(value)
    text = "0" if abs(v) < ZERO_SLOPE else f"{v:+.{digits}g}"
    return f"{text} {slope_unit(response, regressor)}"


def format_table(records, columns) -> str:
    """A fixed-width text table of dict records; column headers shortened, numbers right-aligned."""
    columns = [c for c in columns if any(r.get(c) not in (None, "") for r in records)]
    head = [SHORT.get(c, c) for c in columns]
    rows = [[_fmt(r.get(c, ""), c) for c in columns] for r in records]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
    numeric = [all(isinstance(r.get(c), float) for r in records) for c in columns]

    def line(cells):
        return "  ".join(c.rjust(w) if n else c.ljust(w) for c, w, n in zip(cells, widths, numeric)).rstrip()

    return "\n".join([line(head), line(["-" * w for w in widths])] + [line(r) for r in rows])


def write_text_atomic(path, text: str) -> Path:
    """Write text to ``path`` through a temp file and a rename."""
    return write_text(path, text)


def write_csv(path, header, rows) -> Path:
    """CSV with floats at full precision (repr round-trips exactly)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([repr(float(v)) if isinstance(v, float) or hasattr(v, "dtype") and v.dtype.kind == "f" else v
                    for v in row])
    return write_text_atomic(path, buf.getvalue())


# --- model report (`usdbody report`): the paper's Tables 1-2 as CSV, plus a Markdown summary -------

SIGNIFICANCE = 0.05
TOP_TERMS = 15
SKELETON_KINDS = ("translations", "scales")  # the paper's Table 1; "displacements" is Table 2


def split_response(name: str) -> tuple:
    """``"scale_x:3"`` -> ``("scale_x", 3)``."""
    group, _, index = name.rpartition(":")
    return group, int(index)


def calibration_table(model) -> tuple:
    """(header, rows): ``name``, each regression parameter's measured value, ``weight``, one row per body.

    Calibration fields that are not regression parameters follow ``weight`` (they are what the
    calibration balanced).  Values are the model's float64 arrays, unrounded.
    """
    params = list(model.parameter_names)
    extra = []
    if model.calibration_ is not None:
        for con in model.calibration_.constraints:
            for f in (con.response, *con.regressors):
                if f not in params and f not in extra:
                    extra.append(f)
    header = ["name", *params, "weight", *extra]
    rows = [[name, *(model.measurements_[p][i] for p in params), model.weights_[i],
             *(model.measurements_[f][i] for f in extra)] for i, name in enumerate(model.body_names_)]
    return header, rows


def coefficients_table(model) -> tuple:
    """(header, rows): ``name`` then ``<group>:<index>`` per PCA component; coefficients_ (n, K) by row."""
    names = list(model.pca_.coefficient_names_)
    return ["name", *names], [[b, *model.coefficients_[i]] for i, b in enumerate(model.body_names_)]


def regression_table(model) -> tuple:
    """(header, rows): one row per PCA component of regression_ (K rows).

    Columns ``group, component, n, r2, f_ratio, f_p_value, intercept, intercept_se``, then
    ``<param>, <param>_se, <param>_t, <param>_p`` per parameter.
    """
    return _fit_table(model.regression_)


def _fit_table(r) -> tuple:
    """(header, rows) of a fitted WLS regression (usdbody.method.regression), one row per response."""
    header = ["group", "component", "n", "r2", "f_ratio", "f_p_value", "intercept", "intercept_se"]
    for p in r.param_names:
        header += [p, f"{p}_se", f"{p}_t", f"{p}_p"]
    rows = []
    for i, name in enumerate(r.response_names):
        group, index = split_response(name)
        row = [group, index, int(r.n), r.r2[i], r.f_ratio[i], r.f_p_value[i], r.coef[i, 0], r.se[i, 0]]
        for j in range(1, r.n_params + 1):
            row += [r.coef[i, j], r.se[i, j], r.t[i, j], r.p_values[i, j]]
        rows.append(row)
    return header, rows


def person_regression_table(model) -> tuple:
    """(header, rows) like regression_table for the person model's terms (None when the model is linear).

    Terms: the parameters, the identity coordinates ``id<j>`` and the interactions ``<param>*id<j>``.
    Slopes the model holds at 0 (joint translations on fat % and hip/waist) are 0 in the coefficient
    column; their standard error, t and p are those of the unrestricted fit.
    """
    if model.person_ is None:
        return None
    return _fit_table(model.person_.fit)


def person_markdown(model) -> list:
    """Markdown lines: which model modify uses, the cross-validation behind it, the new terms' tests."""
    import numpy as np

    lines = ["", "## The model `modify` uses", ""]
    sel = model.selection_
    if model.person_ is None:
        lines.append("The paper's linear model (`usdbody fit --method linear`): every PCA coefficient is linear "
                     "in every parameter, and a modification is the same for everyone, "
                     "b' = b + E(x_trg) − E(x_src).")
    else:
        k = model.person_.k
        lines.append(f"The person model (`usdbody fit`'s default). Only {', '.join(f'`{p}`' for p in model.joint_params_)} "
                     "moves the joints: in a sample of different people fat % and hip/waist correlate with where "
                     "the joints sit through other traits, which one person changing weight does not have. "
                     + (f"The slopes follow the person through {k} identity coordinate{'s' if k > 1 else ''} "
                        f"(the leading directions of what the linear model leaves unexplained) and their "
                        f"{k * model.person_.n_params} interactions with the parameters."
                        if k else "Cross-validation kept no parameter × identity interactions (rank 0)."))
        if k:
            r = model.person_.fit
            p = model.person_.n_params
            inter = r.p_values[:, 1 + p + k:]
            lines += ["", f"Of the {inter.size} interaction slopes, {int(np.sum(inter < SIGNIFICANCE))} have "
                      f"p < {SIGNIFICANCE:g} (`person_regression.csv` holds every term's coefficient, standard "
                      "error, t and p, and each component's F and R²)."]
    if sel is not None:
        lines += ["", f"{sel.folds}-fold cross-validated RMS vertex error of a held-out example given its identity "
                  "coordinates (how well the model predicts other people, not how it changes one person):", ""]
        rows = [["linear (paper)", f"{1000 * sel.paper_rms_m:.3f}", "", "yes" if model.person_ is None else ""]]
        for k, e in zip(sel.ranks, sel.rms_m):
            kept = model.person_ is not None and model.person_.k == k
            rows.append([f"person, rank {k}", f"{1000 * e:.3f}", f"{100 * (e / sel.paper_rms_m - 1):+.1f} %",
                         "yes" if kept else ""])
        lines.append(markdown_table(["model", "CV error (mm)", "vs linear", "kept"], rows, [False, True, True, False]))
    return lines


def pairs_regression_table(model) -> tuple:
    """(header, rows) like regression_table for the change learned from pairs (``fit --pairs``),
    None without pairs. Terms: the learned coordinates of a parameter change and their
    interactions with the identity coordinates; no intercept (its columns are 0 and NaN)."""
    if getattr(model, "pairs_", None) is None:
        return None
    return _fit_table(model.pairs_.fit)


def pairs_markdown(model) -> list:
    """Markdown lines on the change learned from pairs: which change modify uses and the
    cross-validation over people behind the choice; [] for a model fitted without pairs."""
    cv = getattr(model, "pair_selection_", None)
    if getattr(model, "pairs_", None) is None or cv is None:
        return []
    used = model.change_ == "pairs"
    lines = ["", "## The change learned from pairs", "",
             f"`fit --pairs` gave {cv.n_pairs} people in two states. {cv.folds}-fold cross-validated (over people) "
             "RMS vertex error of each candidate's predicted change of one person against the true change; "
             + ("`modify` uses the pairs' change." if used else
                "`modify` keeps the change learned across people, which cross-validated better."), ""]
    best = cv.best
    rows = [["learned across people (examples)", f"{1000 * cv.cross_sectional_rms_m:.3f}", "",
             "" if used else "yes"]]
    for k, e in zip(cv.ranks, cv.rms_m):
        rows.append([f"pairs, rank {k}", f"{1000 * e:.3f}",
                     f"{100 * (e / cv.cross_sectional_rms_m - 1):+.1f} %", "yes" if used and best == k else ""])
    lines.append(markdown_table(["change", "CV error (mm)", "vs across people", "kept"], rows,
                                [False, True, True, False]))
    r = model.pairs_.fit
    lines += ["", f"The kept fit has {r.n_params} terms on {r.n} pairs ({r.df_resid} residual d.o.f.); "
              f"{int((r.p_values[:, 1:] < SIGNIFICANCE).sum())} of its {r.p_values[:, 1:].size} slopes have "
              f"p < {SIGNIFICANCE:g} (`pairs_regression.csv`: every term's coefficient, standard error, t and p, "
              "and each component's F and R²)."]
    return lines


def significant_terms(model, kinds, alpha: float = SIGNIFICANCE, top: int = TOP_TERMS) -> tuple:
    """The slopes with p < alpha of components whose group is of one of ``kinds``, by p then name.

    Returns (records, n_significant): at most ``top`` dicts (response, parameter, coef, se,
    f = t² (the term's partial F on 1 and df_resid d.o.f.), p, r2) and how many passed in all.
    """
    r = model.regression_
    kind = {g.name: g.component for g in model.pca_.groups_}
    out = []
    for i, name in enumerate(r.response_names):
        if kind.get(split_response(name)[0]) not in kinds:
            continue
        for j, p in enumerate(r.param_names, start=1):
            if r.p_values[i, j] < alpha:
                out.append({"response": name, "parameter": p, "coef": float(r.coef[i, j]),
                            "se": float(r.se[i, j]), "f": float(r.t[i, j] ** 2), "p": float(r.p_values[i, j]),
                            "r2": float(r.r2[i]), "pruned": bool(r.pruned[i, j - 1])})
    out.sort(key=lambda d: (d["p"], d["response"], d["parameter"]))
    return out[:top], len(out)


def markdown_table(header, rows, numeric=None) -> str:
    """A GitHub Markdown table of already formatted cells; ``numeric`` (per column) right-aligns."""
    numeric = numeric or [False] * len(header)
    esc = lambda s: str(s).replace("|", "\\|")  # noqa: E731 - a cell must not end the row
    lines = ["| " + " | ".join(esc(h) for h in header) + " |",
             "|" + "|".join("---:" if n else ":---" for n in numeric) + "|"]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _g(v, digits=4) -> str:
    return f"{v:.{digits}g}"


def model_summary_markdown(model, model_label: str) -> list:
    """Markdown lines: bodies, parameters, PCA groups, calibration, regression overview."""
    import numpy as np

    r, pca, cal = model.regression_, model.pca_, model.calibration_
    sexes = sorted(set(model.sexes_))
    counts = ", ".join(f"{model.sexes_.count(s)} {s}" for s in sexes)
    lines = [f"# Body-shape model report: {model_label}", "",
             f"Fitted on **{len(model.body_names_)} bodies** ({counts}); regression parameters "
             f"{', '.join(f'`{p}`' for p in model.parameter_names)}; template checksum "
             f"`{model.template_checksum_}`.", "", "## Parameters", "",
             "Sample range of the measured values; mean and SD weighted by the calibration weights.", ""]
    lines.append(markdown_table(
        ["parameter", "unit", "minimum", "maximum", "weighted mean", "weighted SD"],
        [[f"`{p.name}`", p.unit, _g(p.minimum, 5), _g(p.maximum, 5), _g(p.mean, 5), _g(p.std, 4)]
         for p in model.parameters_], [False, False, True, True, True, True]))
    total = sum(pca.n_components_.values())
    lines += ["", "## PCA components", "",
              f"{total} components in {len(pca.groups_)} groups, chosen for {100 * model.variance:g} % explained "
              f"variance per group" + (f" (at most {model.max_components})" if model.max_components else "") + ".", ""]
    lines.append(markdown_table(
        ["group", "body-vector part", "axis", "features", "components", "explained variance"],
        [[f"`{g.name}`", g.component, "xyz"[g.axis] if g.axis is not None else "all", pca.n_features_[g.name],
          pca.n_components_[g.name], f"{100 * float(np.sum(pca.explained_variance_ratio_[g.name])):.2f} %"]
         for g in pca.groups_], [False, False, False, True, True, True]))
    lines += ["", "## Calibration", ""]
    if cal is None:
        lines.append("No calibration: every body has weight 1 (the regressions are ordinary least squares).")
    else:
        w = cal.weights
        lines.append(f"Deville-Särndal calibration (quadratic distance) of {w.size} weights"
                     + (f", bounded to [{cal.bounds[0]:g}, {cal.bounds[1]:g}]" if cal.bounds else ", unbounded")
                     + f": weights {w.min():.4f} to {w.max():.4f} (mean {w.mean():.6f}), "
                     f"**{cal.n_negative} negative**."
                     + (" With negative weights the estimates still solve the weighted normal equations, but "
                        "the standard errors, F and p-values below lose their distributional meaning; a "
                        "bounded calibration (`usdbody fit --bounds 0.1 10`) avoids them." if cal.n_negative else ""))
        lines.append("")
        rows = []
        for con, a, before, after in zip(cal.constraints, cal.intercepts, cal.coefficients_before,
                                         cal.coefficients_after):
            for j, name in enumerate(con.regressors):
                rows.append([f"`{con}`", f"`{con.response}` on `{name}`",
                             format_slope(con.coefficients[j], con.response, name),
                             format_slope(before[j + 1], con.response, name, 6),
                             format_slope(after[j + 1], con.response, name, 3), _g(a, 6)])
        lines.append(markdown_table(["constraint", "regression", "target slope", "slope before (uniform)",
                                     "slope after (calibrated)", "intercept"], rows,
                                    [False, False, True, True, True, True]))
    n_sig = int(np.sum(r.f_p_value < SIGNIFICANCE))
    lines += ["", "## Regression", "",
              f"Weighted least squares of each of the {r.n_responses} PCA coefficients on "
              f"{', '.join(f'`{p}`' for p in r.param_names)} with an intercept: n = {r.n}, "
              f"{r.df_resid} residual degrees of freedom. R² median {np.median(r.r2):.3f} "
              f"(max {np.max(r.r2):.3f}); {n_sig} of {r.n_responses} components have an overall F test "
              f"p < {SIGNIFICANCE:g}."
              + (f" Slopes with p > {r.alpha:g} are set to 0 in the model (pruned: {int(r.pruned.sum())})."
                 if r.alpha is not None else "")]
    return lines


def significant_markdown(model) -> list:
    """Markdown lines: the paper's Tables 1 (skeleton) and 2 (displacements) from the model."""
    lines = []
    for title, kinds in (("Table 1: skeleton components (joint translations and scales)", SKELETON_KINDS),
                         ("Table 2: displacement components", ("displacements",))):
        recs, n_all = significant_terms(model, kinds)
        lines += ["", f"### {title}", ""]
        if not recs:
            lines.append(f"No slope has p < {SIGNIFICANCE:g}.")
            continue
        lines.append(f"{n_all} slopes have p < {SIGNIFICANCE:g}" +
                     (f"; the {len(recs)} smallest p are shown." if n_all > len(recs) else "; all are shown."))
        lines.append("")
        lines.append(markdown_table(
            ["component", "parameter", "coefficient", "standard error", "F = t²", "p-value", "R² (all parameters)"],
            [[f"`{d['response']}`", f"`{d['parameter']}`", _g(d["coef"], 6) + (" (pruned)" if d["pruned"] else ""),
              _g(d["se"], 5), _g(d["f"], 6), _g(d["p"], 3), f"{d['r2']:.3f}"] for d in recs],
            [False, False, True, True, True, True, True]))
    return lines


FILE_DESCRIPTIONS = {
    "calibration.csv": "One row per example body: its name, its measured value of each regression parameter and "
                       "its calibration weight (the sample weights of every regression).",
    "coefficients.csv": "One row per example body: its PCA coefficient for every component, column "
                        "`<group>:<index>` (the regressions' responses).",
    "regression.csv": "One row per PCA component: the weighted fit's n, R², overall F and its p-value, then "
                      "the intercept and each parameter's coefficient with standard error, t and p-value "
                      "(the paper's Tables 1-2, unabridged).",
    "person_regression.csv": "The person model's terms, laid out like regression.csv: parameters, identity "
                             "coordinates id<j> and interactions <param>*id<j>. Slopes held at 0 (joints on fat "
                             "% and hip/waist) are 0 in the coefficient column; their standard error, t and p are "
                             "those of the unrestricted fit.",
    "pairs_regression.csv": "The change learned from pairs (`fit --pairs`), laid out like regression.csv: "
                            "the learned coordinates of a parameter change and their interactions with the "
                            "identity coordinates, fitted on the same people's changes without intercept.",
}


def write_model_report(model, out_dir, model_label: str, plots: bool = True) -> dict:
    """Write report.md, calibration.csv, coefficients.csv, regression.csv and the figures into ``out_dir``.

    out_dir must be an existing folder.  report.md is written last, so it only exists once every
    file it names does.  Returns {"files": [names written], "figures": [(name, description)],
    "skipped": [(name, reason)]}.
    """
    out_dir = Path(out_dir)
    write_csv(out_dir / "calibration.csv", *calibration_table(model))
    write_csv(out_dir / "coefficients.csv", *coefficients_table(model))
    write_csv(out_dir / "regression.csv", *regression_table(model))
    tables = ["calibration.csv", "coefficients.csv", "regression.csv"]
    if model.person_ is not None:
        write_csv(out_dir / "person_regression.csv", *person_regression_table(model))
        tables.append("person_regression.csv")
    if getattr(model, "pairs_", None) is not None:
        write_csv(out_dir / "pairs_regression.csv", *pairs_regression_table(model))
        tables.append("pairs_regression.csv")
    from .plots import figure_names, write_figures

    if plots:
        figures, skipped = write_figures(model, out_dir)
    else:
        figures = []
        skipped = [(n, "figures were not asked for (--no-plots)") for names in figure_names(model) for n in names]
    lines = model_summary_markdown(model, model_label) + significant_markdown(model)
    lines += ["", "In both tables F = t² is the term's partial F test (1 and "
              f"{model.regression_.df_resid} d.o.f.), which for a one-parameter regression, as in the paper, is "
              "the regression's F-ratio; R² is that of the component's fit on all parameters."]
    lines += person_markdown(model)
    lines += pairs_markdown(model)
    lines += ["", "## Figures", ""]
    for name, text in figures:
        lines += [f"![{name}]({name})", "", f"`{name}`: {text}", ""]
    if not figures:
        lines += ["No figures were drawn.", ""]
    for reason, names in group_skipped(skipped):
        lines.append(f"- skipped {', '.join(f'`{n}`' for n in names)}: {reason}.")
    if skipped:
        lines.append("")
    lines += ["## Files", ""]
    for name in tables:
        lines.append(f"- [`{name}`]({name}): {FILE_DESCRIPTIONS[name]}")
    if model.regression_.alpha is not None:
        lines.append(f"  Pruned slopes (p > {model.regression_.alpha:g}) are 0 there, while their standard error, "
                     f"t and p stay those of the full fit.")
    for name, _ in figures:
        lines.append(f"- [`{name}`]({name}): PNG of the figure of that name above.")
    lines += ["", "Floats in the CSV files are written at full precision (Python `repr`, which reads back to "
              "the same float64)."]
    write_text_atomic(out_dir / "report.md", "\n".join(lines) + "\n")
    files = [*tables, *(n for n, _ in figures), "report.md"]
    # Figures left by an earlier report in the same folder would contradict this one.
    drawn = {n for n, _ in figures}
    for stale in sorted(Path(out_dir).glob("fig_*.png")):
        if stale.name not in drawn and (stale.name == "fig_calibration.png" or stale.name.startswith("fig_component_")):
            stale.unlink()
    return {"files": files, "figures": figures, "skipped": skipped}


def group_skipped(skipped) -> list:
    """[(reason, [names])] in first-seen order from [(name, reason)]: one line per reason."""
    groups = {}
    for name, reason in skipped:
        groups.setdefault(reason, []).append(name)
    return list(groups.items())
