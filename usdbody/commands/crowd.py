"""``usdbody crowd``: N distinct, plausible people from a population distribution, on Dask."""

from __future__ import annotations

NAME = "crowd"
HELP = "make N distinct rigged people from a parameter distribution (survey table or --set MEAN±SD)"
DESCRIPTION = """Make --count distinct people, one rigged, animatable asset each (DIR/<prefix>_NNN.usdc;
--format usda for text),
plus DIR/index.csv (each person's drawn and measured parameters) and DIR/contact_sheet.png.

Each person gets parameters drawn from a distribution: the model's own sample (calibrated means and
SDs, the examples' correlations), with means and SDs replaced by --set param=MEAN±SD (or MEAN+-SD)
or by a --distribution CSV (columns parameter, mean, sd and optionally one column per parameter
holding the correlations, e.g. a survey's summary table). Draws beyond 3 of the model's sample SDs
are drawn again. Each person's identity is a residual drawn from the model's own distribution of
what the parameters do not explain (the examples' c − E(x)); the body E(x) + residual is then
moved by the modifier until its measured parameters meet the drawn ones. Every --variant is
applied to every person (as `modify` does), and each asset has the SD blend-shape sliders.
Same model, options and --seed give byte-identical files. The people are made on Dask: a
LocalCluster on 127.0.0.1 (--workers) or an existing cluster (--scheduler).

example:
  usdbody crowd female_model.usdc --count 100 --set fat_percent=30±6 stature_cm=165+-7 \\
      --seed 7 --variant heavy:fat_percent=40 --out crowd/"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("model", metavar="MODEL", type=input_path, help="model asset from `usdbody fit`")
    p.add_argument("--count", type=int, required=True, metavar="N", help="number of people")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--distribution", metavar="FILE", type=input_path, help="CSV: parameter, mean, sd[, correlations]")
    g.add_argument("--set", nargs="+", default=[], metavar="param=MEAN±SD", help="mean and SD of parameters")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--variant", action="append", default=[], metavar="NAME:param=value[,...]",
                   help="a variant every person gets (repeatable)")
    p.add_argument("--exact", action="store_true", help="variants: iterate until the measured result meets the targets")
    p.add_argument("--sex", choices=("female", "male"), help="the people's sex when the model's examples are of both")
    p.add_argument("--prefix", default="person", help="file and SkelRoot name prefix (default person)")
    p.add_argument("--template", metavar="T", type=input_path, help="template asset (default: the one the model references)")
    p.add_argument("--format", choices=("usdc", "usda"), default="usdc",
                   help="the people's files: usdc (crate, default: large arrays belong in crate files) or usda (text)")
    s = p.add_mutually_exclusive_group()
    s.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://farm-head:8786")
    s.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes (default: CPU count, at most 8)")
    p.add_argument("--progress", action="store_true", default=None, help="draw the progress bar even when stderr is not a terminal")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    from ..jsonout import add_json_argument

    add_json_argument(p)


def run(args, client=None) -> int:
    import contextlib
    import time

    import numpy as np

    from ..bulk.crowd import distribution, draw_people, parse_set, read_distribution
    from ..bulk.people import person_job
    from ..bulk.runner import dask_client, require_dask, run_jobs
    from ..errors import ComputationError, ParameterError
    from ..method.modifier import parse_variant_spec
    from ..usdio.stage import valid_identifier
    from .modify import load_model_and_template

    t0 = time.perf_counter()
    if args.count < 1:
        raise ParameterError(f"--count {args.count}: must be at least 1")
    if not valid_identifier(args.prefix):
        raise ParameterError(f"--prefix {args.prefix!r} is not a valid USD identifier")
    specs = [parse_variant_spec(s) for s in args.variant]
    names = [n for n, _ in specs]
    if "original" in names or len(set(names)) != len(names):
        raise ParameterError("--variant names must be distinct and not 'original'")
    require_dask()
    model, template, template_path = load_model_and_template(args.model, args.template)
    params = model.parameter_names
    sexes = sorted(set(model.sexes_))
    if len(sexes) != 1 and not args.sex:
        raise ParameterError(f"{args.model}: was fitted on {' and '.join(sexes)} bodies; pass --sex female or --sex male")
    if len(sexes) == 1 and args.sex and args.sex != sexes[0]:
        raise ParameterError(f"--sex {args.sex}: {args.model} was fitted on {sexes[0]} bodies only")
    sex = args.sex or sexes[0]
    if args.distribution:
        moments, corr = read_distribution(args.distribution, params)
    else:
        moments, corr = parse_set(args.set, params), {}
    for n, values in specs:
        model.parameter_vector(values, base=np.array([q.mean for q in model.parameters_]), what=f"--variant {n}")
    dist = distribution(model, moments, corr)
    x, r = draw_people(model, dist, args.count, args.seed)
    from .report import output_folder

    out = output_folder(args.out)
    width = max(3, len(str(args.count - 1)))
    people = [f"{args.prefix}_{i:0{width}d}" for i in range(args.count)]
    files = [f"{n}.{args.format}" for n in people]
    jobs = [{"name": n, "x": x[i], "r": r[i], "sex": sex, "specs": specs, "exact": bool(args.exact),
             "out": str(out / f), "model": str(args.model), "shared": "model", "return_points": True}
            for i, (n, f) in enumerate(zip(people, files))]
    with (contextlib.nullcontext(client) if client is not None else dask_client(args.scheduler, args.workers)) as c:
        results = run_jobs(c, person_job, jobs, {"model": (model, template, template_path)}, args.progress, "crowd")
    failed = [(n, res["message"]) for n, res in zip(people, results) if res["status"] != "ok"]
    if failed:
        raise ComputationError(f"{len(failed)} of {args.count} people failed; {failed[0][0]}: {failed[0][1]}")
    measured = np.array([res["measured"]["original"] for res in results])
    write_index(out / "index.csv", people, params, x, measured, files)
    sheet = out / "contact_sheet.png"
    write_contact_sheet(sheet, template, people, [res["points"] for res in results])
    seconds = round(time.perf_counter() - t0, 2)
    if args.json:
        from ..jsonout import print_json

        print_json("crowd", out=str(out), count=args.count, seed=args.seed, sex=sex, index=str(out / "index.csv"),
                   contact_sheet=str(sheet), seconds=seconds,
                   distribution=[{"name": p, "mean": m, "sd": s} for p, m, s in zip(params, dist.means, dist.sds)],
                   measured=[{"name": p, "mean": float(measured[:, i].mean()), "sd": float(measured[:, i].std(ddof=1))
                              if args.count > 1 else None} for i, p in enumerate(params)],
                   people=[{"name": n, "file": str(out / f), "seconds": res["seconds"]}
                           for n, f, res in zip(people, files, results)])
        return 0
    print(f"{out}: {args.count} {sex} people, index.csv, contact_sheet.png ({seconds:.1f} s)")
    for i, p in enumerate(params):
        sd = f", SD {measured[:, i].std(ddof=1):.3g} (asked {dist.sds[i]:.3g})" if args.count > 1 else ""
        print(f"  {p}: mean {measured[:, i].mean():.4g} (asked {dist.means[i]:.4g}){sd}")
    return 0


def write_index(path, people, params, drawn, measured, files) -> None:
    """index.csv: name, file, then drawn and measured value of each parameter (one person a row)."""
    import csv
    import io

    from ..atomic import write_text

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["name", "file", *[f"drawn_{p}" for p in params], *[f"measured_{p}" for p in params]])
    for n, f, d, m in zip(people, files, drawn, measured):
        w.writerow([n, f, *[f"{v:.6g}" for v in d], *[f"{v:.6g}" for v in m]])
    write_text(path, buf.getvalue())


def write_contact_sheet(path, template, people, points, per_row: int = 10) -> None:
    """A PNG of every person from the front, ``per_row`` to a row, one common scale."""
    import numpy as np

    from ..render.preview import PreviewBody, render_views, write_png

    tallest = max(float(np.ptp(p[:, 1])) for p in points)
    ppm = 150.0 / max(tallest, 1e-6)
    rows = []
    for start in range(0, len(people), per_row):
        bodies = [PreviewBody(n, np.asarray(p, float)) for n, p in zip(people[start:start + per_row],
                                                                        points[start:start + per_row])]
        rows.append(render_views(bodies, template.face_vertex_counts, template.face_vertex_indices,
                                 views=("front",), pixels_per_metre=ppm, supersample=1))
    width = max(r.shape[1] for r in rows)
    padded = [np.concatenate([r, np.repeat(r[:, -1:], width - r.shape[1], axis=1)], axis=1) for r in rows]
    write_png(path, np.concatenate(padded, axis=0))
