"""Figures of a fitted model like the paper's Figs. 2-3 (matplotlib, an optional extra), as deterministic PNGs."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..atomic import write_bytes
from ..method.anthropometry import SHORT

FIGURE_DPI = 110
COMPONENT_SIZE = (6.4, 4.6)      # inches
CALIBRATION_SIZE = (10.4, 4.4)
MARKER_AREA = 36.0               # points² of a body with weight 1
POINT_COLOUR = "#2f6db3"
NEGATIVE_COLOUR = "#c0392b"
LINE_COLOUR = "#1a1a1a"
BEFORE_COLOUR = "#8a8a8a"
RESIDUAL_COLOUR = "#d35400"
# Fixed over the user's matplotlibrc, so a rerun anywhere gives the same bytes.
RC = {"font.family": "DejaVu Sans", "font.size": 9.0, "axes.titlesize": 10.0, "svg.hashsalt": "usdbody",
      "path.simplify": False, "figure.dpi": FIGURE_DPI, "savefig.dpi": FIGURE_DPI,
      "axes.grid": True, "grid.alpha": 0.3}


def unavailable() -> str | None:
    """Why figures cannot be drawn (matplotlib missing or broken), or None when they can."""
    try:
        _mpl()
    except ImportError as exc:
        return f"matplotlib is not installed ({exc}); install the plots extra: pip install 'usdbody[plots]'"
    return None


def _mpl():
    """(matplotlib, Figure, FigureCanvasAgg), imported late so the package works without it."""
    import matplotlib
    import matplotlib.style
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return matplotlib, Figure, FigureCanvasAgg


AXIS_LABELS = {"fat_percent": "body fat (%)", "hip_waist_ratio": "hip/waist ratio"}


def _label(name: str) -> str:
    """Axis label of a measured field, with its unit."""
    if name in AXIS_LABELS:
        return AXIS_LABELS[name]
    return f"{SHORT.get(name, name)} (cm)" if name.endswith("_cm") else SHORT.get(name, name)


def _save(draw, size, path) -> Path:
    """Draw into a fresh Agg figure with ``draw(fig)`` and write its PNG atomically."""
    matplotlib, Figure, FigureCanvasAgg = _mpl()
    with matplotlib.style.context("default"), matplotlib.rc_context(RC):
        fig = Figure(figsize=size, dpi=FIGURE_DPI)
        FigureCanvasAgg(fig)
        draw(fig)
        buf = io.BytesIO()
        # No Software/date metadata: the bytes depend only on the data and matplotlib's version.
        fig.savefig(buf, format="png", dpi=FIGURE_DPI, metadata={"Software": None})
    return write_bytes(path, buf.getvalue())


def _scatter(ax, x, y, w, label):
    """Bodies as markers of area ∝ |weight|; negative weights hollow and red. x, y, w : (n,)."""
    area = MARKER_AREA * np.abs(w)
    neg = w < 0
    ax.scatter(x[~neg], y[~neg], s=area[~neg], c=POINT_COLOUR, alpha=0.6, edgecolors="white",
               linewidths=0.5, label=label, zorder=2)
    if neg.any():
        ax.scatter(x[neg], y[neg], s=area[neg], facecolors="none", edgecolors=NEGATIVE_COLOUR,
                   linewidths=1.0, label=f"negative weight ({int(neg.sum())})", zorder=2)


def strongest_component(model, param: str) -> int:
    """Index into regression_.response_names of the component with the largest partial F (t²) for ``param``."""
    r = model.regression_
    j = r.param_names.index(param) + 1
    f = np.where(np.isfinite(r.t[:, j]), r.t[:, j] ** 2, -np.inf)
    return int(np.argmax(f))  # first of equals: deterministic


def partial_effect(model, param: str, i: int) -> dict:
    """The data of the component plot for response ``i`` against ``param``.

    The other parameters are held at their weighted means (regression_.x_mean): the plotted value
    of body k is ``b_k - Σ_{l≠j} β_l (x_kl - x̄_l)``, the line is ``E(x)`` along parameter j, and the
    vertical distance of each point from the line is the model's own residual ``b_k - E(x_k)``.
    Returns x, y, residual, weights (each (n,)), and the line's intercept and slope.
    """
    r = model.regression_
    j = r.param_names.index(param)
    x_all = np.stack([model.measurements_[p] for p in r.param_names], axis=1)  # (n, p)
    coef = r.coef[i]
    b = model.coefficients_[:, i]
    others = np.arange(r.n_params) != j
    adjust = (x_all[:, others] - r.x_mean[others]) @ coef[1:][others]
    intercept = coef[0] + r.x_mean[others] @ coef[1:][others]
    residual = b - coef[0] - x_all @ coef[1:]
    return {"x": x_all[:, j], "y": b - adjust, "residual": residual, "weights": model.weights_,
            "intercept": float(intercept), "slope": float(coef[1 + j])}


def plot_component(model, param: str, path) -> dict:
    """Fig. 2/3-like PNG: the strongest component for ``param`` with the model's line and one residual.

    Returns {"response", "body", "residual"} describing what was drawn.
    """
    r = model.regression_
    i = strongest_component(model, param)
    name = r.response_names[i]
    j = r.param_names.index(param) + 1
    d = partial_effect(model, param, i)
    # Mark the body farthest from the line among those that count in the fit (weight > 0).
    eligible = np.where(d["weights"] > 0, np.abs(d["residual"]), -np.inf)
    k = int(np.argmax(eligible))
    body = model.body_names_[k]
    others = [SHORT.get(p, p) for p in r.param_names if p != param]

    def draw(fig):
        ax = fig.add_subplot(1, 1, 1)
        _scatter(ax, d["x"], d["y"], d["weights"], "example body (area ∝ weight)")
        lo, hi = float(d["x"].min()), float(d["x"].max())
        pad = 0.04 * (hi - lo)
        xs = np.array([lo - pad, hi + pad])
        ax.plot(xs, d["intercept"] + d["slope"] * xs, color=LINE_COLOUR, linewidth=1.6, zorder=3,
                label=f"weighted regression E(x): slope {d['slope']:.4g} ± {r.se[i, j]:.2g}")
        xk, yk = d["x"][k], d["y"][k]
        on_line = d["intercept"] + d["slope"] * xk
        ax.plot([xk, xk], [on_line, yk], color=RESIDUAL_COLOUR, linewidth=2.2, zorder=4,
                label=f"residual e = b − E(x) of {body}: {d['residual'][k]:+.3g}")
        ax.scatter([xk], [yk], s=MARKER_AREA, facecolors="none", edgecolors=RESIDUAL_COLOUR, linewidths=1.5,
                   zorder=5)
        # Offset the name away from the line: up-left of a point above a rising line, and so on.
        side = 1.0 if yk >= on_line else -1.0
        dx = -side * (1.0 if d["slope"] >= 0 else -1.0) * 7
        ax.annotate(body, (xk, yk), textcoords="offset points", xytext=(dx, side * 7), color=RESIDUAL_COLOUR,
                    fontsize=8, ha="right" if dx < 0 else "left", va="bottom" if side > 0 else "top")
        ax.margins(y=0.1)  # room for the marked body's name at the top or bottom
        ax.set_xlabel(_label(param))
        ylabel = f"PCA coefficient {name}"
        if others:
            ylabel += f"\n(other parameters held at their weighted means: {', '.join(others)})"
        ax.set_ylabel(ylabel)
        ax.set_title(f"{name} on {SHORT.get(param, param)}\npartial F = {r.t[i, j] ** 2:.4g}, "
                     f"p = {r.p_values[i, j]:.2g}, R² = {r.r2[i]:.3f} (n = {r.n})")
        ax.legend(loc="best", fontsize=7.5, framealpha=0.85)
        fig.tight_layout()

    _save(draw, COMPONENT_SIZE, path)
    return {"response": name, "body": body, "residual": float(d["residual"][k])}


def plot_calibration(model, index: int, path) -> dict:
    """Response against regressor of calibration constraint ``index`` (one regressor), before and after.

    Left panel: uniform weights with the unweighted line; right: marker area ∝ calibrated weight with
    the weighted line (and the unweighted one dashed). Returns {"response", "regressor", "before", "after"}.
    """
    cal = model.calibration_
    con = cal.constraints[index]
    (reg,) = con.regressors
    x = model.measurements_[reg]
    y = model.measurements_[con.response]
    before, after = cal.coefficients_before[index], cal.coefficients_after[index]
    unit = f" {_unit(con.response)}/{_unit(reg)}" if _unit(con.response) and _unit(reg) else ""
    lo, hi = float(x.min()), float(x.max())
    xs = np.array([lo - 0.04 * (hi - lo), hi + 0.04 * (hi - lo)])
    w = cal.weights

    def draw(fig):
        axes = fig.subplots(1, 2, sharex=True, sharey=True)
        ax = axes[0]
        _scatter(ax, x, y, np.ones_like(x), f"example body (weight 1, n = {x.size})")
        ax.plot(xs, before[0] + before[1] * xs, color=BEFORE_COLOUR, linewidth=1.6, linestyle="--",
                label=f"before: slope {before[1]:.4g}{unit}")
        ax.set_title("before calibration (uniform weights)")
        ax = axes[1]
        _scatter(ax, x, y, w, "example body (area ∝ calibrated weight)")
        ax.plot(xs, before[0] + before[1] * xs, color=BEFORE_COLOUR, linewidth=1.2, linestyle="--",
                label=f"before: slope {before[1]:.4g}{unit}")
        ax.plot(xs, after[0] + after[1] * xs, color=LINE_COLOUR, linewidth=1.6,
                label=f"after: slope {after[1]:.3g}{unit} (target {con.coefficients[0]:g})")
        ax.set_title(f"after calibration (weights {w.min():.3g} to {w.max():.3g})")
        for ax in axes:
            ax.set_xlabel(_label(reg))
            ax.legend(loc="best", fontsize=7.5, framealpha=0.85)
        axes[0].set_ylabel(_label(con.response))
        fig.tight_layout()

    _save(draw, CALIBRATION_SIZE, path)
    return {"response": con.response, "regressor": reg, "before": float(before[1]), "after": float(after[1])}


def _unit(name: str) -> str:
    return "cm" if name.endswith("_cm") else {"fat_percent": "%"}.get(name, "")


def figure_names(model) -> tuple:
    """([fig_component_<param>.png per parameter], [fig_calibration[_<i>].png per calibration constraint])."""
    cal = model.calibration_
    cal_names = [] if cal is None else ["fig_calibration.png" if c == 0 else f"fig_calibration_{c + 1}.png"
                                        for c in range(len(cal.constraints))]
    return [f"fig_component_{p}.png" for p in model.parameter_names], cal_names


def write_figures(model, out_dir) -> tuple:
    """Every figure of the report into ``out_dir``.

    Returns (written, skipped): written is [(file name, one-sentence description)], skipped is
    [(file name, reason)].  Without matplotlib everything is skipped with the reason.
    """
    out_dir = Path(out_dir)
    names, cal_names = figure_names(model)
    cal = model.calibration_
    why = unavailable()
    if why is not None:
        return [], [(n, why) for n in names + cal_names] + _no_calibration(cal)
    written, skipped = [], []
    for p, fname in zip(model.parameter_names, names):
        info = plot_component(model, p, out_dir / fname)
        written.append((fname, f"Like the paper's Figs. 2-3: PCA coefficient {info['response']} (the component "
                               f"with the largest partial F for {p}) against {p}, the other parameters held at "
                               f"their weighted means, with the model's weighted regression line and the residual "
                               f"of {info['body']} ({info['residual']:+.4g}) marked."))
    for c, fname in enumerate(cal_names):
        con = cal.constraints[c]
        if len(con.regressors) != 1:
            skipped.append((fname, f"constraint {con} has {len(con.regressors)} regressors; only a "
                                   f"one-regressor constraint is drawn as a line"))
            continue
        info = plot_calibration(model, c, out_dir / fname)
        written.append((fname, f"{info['response']} against {info['regressor']} before (uniform weights) and "
                               f"after calibration (marker area ∝ weight): slope {info['before']:.4g} → "
                               f"{info['after']:.3g}."))
    return written, skipped + _no_calibration(cal)


def _no_calibration(cal) -> list:
    return [("fig_calibration.png", "the model has no calibration (uniform weights)")] if cal is None else []


ERROR_MAP_SIZE = (8.0, 6.4)


def plot_error_map(points: np.ndarray, error_m: np.ndarray, path, title: str) -> dict:
    """Front and side view of a body's vertices coloured by an error (mm), nearest vertices on top.

    points : (n, 3) metres, Y up, facing +Z; error_m : (n,) metres. -> {"path", "max_mm"}.
    """
    err = np.asarray(error_m, dtype=np.float64) * 1000.0
    vmax = float(np.percentile(err, 99)) or 1.0

    def draw(fig):
        axes = fig.subplots(1, 2)
        for ax, (h, depth, label) in zip(axes, ((0, 2, "front"), (2, 0, "side"))):
            sign = 1.0 if label == "front" else -1.0
            order = np.argsort(sign * points[:, depth], kind="stable")  # far first, so near ones paint over
            sc = ax.scatter(sign * points[order, h] if label == "side" else points[order, h], points[order, 1],
                            c=err[order], s=1.2, cmap="viridis", vmin=0.0, vmax=vmax, linewidths=0)
            ax.set_aspect("equal")
            ax.set_title(label)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.grid(False)
        fig.colorbar(sc, ax=list(axes), shrink=0.8, label="RMS error (mm)")
        fig.suptitle(title)

    _save(draw, ERROR_MAP_SIZE, path)
    return {"path": Path(path), "max_mm": float(err.max())}
