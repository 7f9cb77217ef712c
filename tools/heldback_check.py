"""Held-back check of the modifier on the same person at two weights (not part of the test suite).

For each of N new MakeHuman people per sex (seed 4242, which the sample sets and tests never use),
make the same person at a low weight slider (0.1-0.3) and at a high one (0.7-0.9). Modify the low
one toward the high one's measured parameters and compare, by RMS vertex distance to the true high
body:
  - leaving the body unchanged,
  - the model (default: `fit`'s cross-validated choice; `--method linear`: the paper's
    b' = E(x_trg) + (b - E(x_src))),
  - the average body E(x_trg) (synthesize).
The ratio is modifier error / unchanged error; "explained" is 1 - ratio. Also reported: on how many
pairs the model beats the linear one, the modified body's ground offset from the truth and its
measured stature error. The models are fitted on the bundled 60-body set of that sex, or with
--train-count M on M bodies that `usdbody population` regenerates deterministically (female seed 11,
male seed 12, the sample sets' generator settings).

--train-pairs M also regenerates M training twins per sex (`usdbody population --twins 0.1:0.3
0.7:0.9 --skew 0`, female seed 21, male seed 22: seeds that neither the test pairs, the validation
seeds 777-780 nor the sample sets use) and fits the default model with `fit --pairs`, so that its
change of shape is learned within people; the linear (paper) model stays as it is.

--seed S draws other people than the test pairs (seed 4242): validation twins on which to choose a
model without tuning it on the test pairs. --breakdown says where the default model's error lives:
the RMS per body region, and the error when one component (joint translations, joint scales,
displacements) takes the true change of PCA coefficients c(b) - c(a) instead of the model's (all
three: the floor of the PCA, the part of the change outside the kept components).

Run from the repository root:
  python tools/heldback_check.py [N] [--sex female|male|both] [--exact] [--train-count M] [--calibrated]
                                 [--seed S] [--breakdown] [--train-pairs M]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
from pathlib import Path

import numpy as np

from usdbody.cli import main
from usdbody.method.anthropometry import MEASUREMENT_FIELDS, SHORT, measure
from usdbody.method.evaluation import identity_test, region_rms, vertex_regions
from usdbody.method.modifier import ground_contact, hold_ground, measure_params
from usdbody.makehuman.source import MakeHumanSource
from usdbody.makehuman.population import body_from_provenance, sample_population
from usdbody.usdio import skel as skel_io
from usdbody.usdio.model import read_model

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_assets"
SEED = 4242
TRAIN_SEEDS = {"female": 11, "male": 12}
TWIN_SEEDS = {"female": 21, "male": 22}
RESERVED_SEEDS = {SEED, 777, 778, 779, 780, *TRAIN_SEEDS.values()}  # test, validation, sample sets
assert not RESERVED_SEEDS & set(TWIN_SEEDS.values())
TWIN_WEIGHTS = ("0.1:0.3", "0.7:0.9")

DEFAULT = "default (fit's choice)"
CONFIGS = {DEFAULT: [], "linear (paper)": ["--method", "linear"]}
CALIBRATED = {"linear, calibrated, weights in [0.1, 10]": ["--method", "linear", "--calibrate", "--bounds", "0.1", "10"],
              "linear, calibrated, least-norm (paper)": ["--method", "linear", "--calibrate"]}


def pairs(sex: str, n: int, seed: int = SEED):
    """[(a, b)] the same person at weight 0.1-0.3 and 0.7-0.9, (13380, 3) each."""
    source = MakeHumanSource(SAMPLE / "makehuman")
    template = skel_io.read_template(SAMPLE / "template.usda")
    people = sample_population(source, n, sex, seed, skew=0.0, template=template)
    rng = np.random.default_rng(seed)
    out = []
    for prov in people.provenance:
        lo, hi = rng.uniform(0.1, 0.3), rng.uniform(0.7, 0.9)
        out.append((body_from_provenance(source, prov, weight=lo), body_from_provenance(source, prov, weight=hi)))
    return out


def fit_models(sex: str, configs: dict, train_count: int | None, d: Path, train_pairs: int | None = None) -> dict:
    examples = SAMPLE / f"examples_{sex}.usdc"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        pairs = []
        if train_pairs:
            twins = [str(d / f"twins_{sex}_{s}.usdc") for s in "ab"]
            assert main(["population", "--source", str(SAMPLE / "makehuman"), "--count", str(train_pairs), "--sex",
                         sex, "--seed", str(TWIN_SEEDS[sex]), "--skew", "0", "--twins", *TWIN_WEIGHTS,
                         "--template", str(SAMPLE / "template.usda"), "--out", *twins]) == 0
            pairs = ["--pairs", *twins]
        if train_count:
            examples = d / f"train_{sex}.usdc"
            assert main(["population", "--source", str(SAMPLE / "makehuman"), "--count", str(train_count), "--sex",
                         sex, "--seed", str(TRAIN_SEEDS[sex]), "--template", str(SAMPLE / "template.usda"),
                         "--out", str(examples)]) == 0
        models = {}
        for label, extra in configs.items():
            path = d / f"{sex}_{len(models)}.usdc"
            extra = [*extra, *pairs] if label == DEFAULT else extra
            assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples", str(examples), *extra,
                         "--out", str(path)]) == 0
            models[label] = read_model(path)[0]
    return models


def breakdown(model, template, ps, sex: str) -> dict:
    """{row: (n_regions + 1,) mean RMS (mm) per region, then whole body} of the model's one-shot step
    (modify without --exact) and of the same step with one component's coefficient change replaced by
    the truth; ``ps`` as from :func:`pairs`. Also "girths": {field: (true, model) mean change} of every
    measured field from a to b and from a to the model's body."""
    names, labels = vertex_regions(template)
    kind = np.array([next(c for c in ("translation", "scale", "displacement") if n.startswith(c))
                     for n in model.pca_.coefficient_names_])
    rows, stepped = {}, []
    for a, b in ps:
        ca, ra = model.encode(template, a)
        cb, _ = model.encode(template, b)
        d = model.delta(ca, measure_params(model, template, a, sex), measure_params(model, template, b, sex))
        steps = {"model": d, **{f"true {k}s": np.where(kind == k, cb - ca, d) for k in np.unique(kind)},
                 "true all (PCA floor)": cb - ca}
        for label, step in steps.items():
            pts = hold_ground(model.decode(template, ca + step, ra), ground_contact(a)).points
            rows.setdefault(label, []).append(region_rms(np.sum((pts - b) ** 2, axis=1), labels, len(names)))
            if label == "model":
                stepped.append(pts)
        rows.setdefault("unchanged", []).append(region_rms(np.sum((a - b) ** 2, axis=1), labels, len(names)))
    a, b = (np.array([p[i] for p in ps]) for i in (0, 1))
    m = [measure(q, template.face_vertex_counts, template.face_vertex_indices, [sex] * len(q), model.landmarks_)
         for q in (a, b, np.array(stepped))]
    girths = {f: tuple(float(np.mean(np.subtract(m[i].column(f), m[0].column(f)))) for i in (1, 2))
              for f in MEASUREMENT_FIELDS}
    return {"regions": names, **{k: 1000 * np.mean(v, axis=0) for k, v in rows.items()}, "girths": girths}


def run(n: int = 20, sexes=("female", "male"), exact: bool = False, train_count: int | None = None,
        calibrated: bool = False, seed: int = SEED, show_breakdown: bool = False,
        train_pairs: int | None = None) -> dict:
    template = skel_io.read_template(SAMPLE / "template.usda")
    configs = {**CONFIGS, **(CALIBRATED if calibrated else {})}
    results = {}
    for sex in sexes:
        with tempfile.TemporaryDirectory() as d:
            models = fit_models(sex, configs, train_count, Path(d), train_pairs)
        ps = pairs(sex, n, seed)
        rows = {label: [identity_test(m, template, a, b, sex, exact=exact) for a, b in ps] for label, m in models.items()}
        lin = np.array([r.modifier for r in rows["linear (paper)"]])
        stature = list(models["linear (paper)"].parameter_names).index("stature_cm")
        print(f"{sex}: {n} held-back pairs (seed {seed}), weight slider 0.1-0.3 -> 0.7-0.9, trained on "
              f"{train_count or 60} bodies{' (regenerated)' if train_count else ' (bundled set)'}"
              f"{', --exact' if exact else ''}"
              + (f"; default's change from {train_pairs} training twins (seed {TWIN_SEEDS[sex]})" if train_pairs else ""))
        results[sex] = {}
        for label, rs in rows.items():
            m = models[label]
            r = np.array([[x.unchanged, x.modifier, x.average] for x in rs]) * 1000
            ratio = r[:, 1].mean() / r[:, 0].mean()
            out = {"unchanged_mm": r[:, 0].mean(), "modifier_mm": r[:, 1].mean(), "average_mm": r[:, 2].mean(),
                   "ratio": ratio, "ratio_sd": float(np.std(r[:, 1] / r[:, 0])),
                   "better_than_unchanged": int(np.sum(r[:, 1] < r[:, 0])),
                   "better_than_linear": int(np.sum(r[:, 1] / 1000 < lin - 1e-12)),
                   "ground_mm": 1000 * float(np.mean([x.ground_offset for x in rs])),
                   "stature_cm": float(np.mean([x.measured_error[stature] for x in rs])),
                   "method": m.method_ + (f" rank {m.person_.k}" if m.person_ is not None else "")
                   + (f", change within pairs rank {m.pairs_.k}" if m.change_ == "pairs" else ""), "n": n}
            results[sex][label] = out
            print(f"  {label} [{out['method']}]:")
            print(f"    unchanged {out['unchanged_mm']:6.2f} mm   modifier {out['modifier_mm']:6.2f} mm "
                  f"({ratio:.3f} x unchanged, per-pair SD {out['ratio_sd']:.3f}; {100 * (1 - ratio):.0f} % explained)   "
                  f"average body {out['average_mm']:6.2f} mm")
            print(f"    better than unchanged on {out['better_than_unchanged']}/{n}, than linear on "
                  f"{out['better_than_linear']}/{n}; ground offset {out['ground_mm']:+.2f} mm, "
                  f"stature {out['stature_cm']:+.2f} cm from the target")
        if show_breakdown:
            bd = breakdown(models[DEFAULT], template, ps, sex)
            results[sex]["breakdown"] = bd
            print("  where the default model's error lives (mean RMS mm; one-shot step, ground held):")
            print("    " + " " * 22 + "".join(f"{r:>8s}" for r in (*bd["regions"], "body")))
            for label, v in bd.items():
                if label not in ("regions", "girths"):
                    print(f"    {label:22s}" + "".join(f"{e:8.2f}" for e in v))
            print("  mean measured change, true twin / model's body:")
            print("    " + ", ".join(f"{SHORT[f]} {t:+.3g} / {mo:+.3g}" for f, (t, mo) in bd["girths"].items()))
    return results


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("n", nargs="?", type=int, default=20)
    ap.add_argument("--sex", choices=("female", "male", "both"), default="both")
    ap.add_argument("--exact", action="store_true")
    ap.add_argument("--train-count", type=int)
    ap.add_argument("--calibrated", action="store_true", help="also the calibrated linear models")
    ap.add_argument("--seed", type=int, default=SEED,
                    help=f"people's seed (default {SEED}, the test pairs; another seed gives validation twins)")
    ap.add_argument("--breakdown", action="store_true", help="the default model's error per region and component")
    ap.add_argument("--train-pairs", type=int, metavar="M",
                    help="fit the default model with --pairs on M regenerated training twins per sex")
    a = ap.parse_args()
    if a.train_pairs is not None and a.seed in set(TWIN_SEEDS.values()):
        ap.error(f"--seed {a.seed} draws the training twins' people")
    run(a.n, ("female", "male") if a.sex == "both" else (a.sex,), a.exact, a.train_count, a.calibrated, a.seed,
        a.breakdown, a.train_pairs)
