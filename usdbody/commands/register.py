"""``usdbody register``: raw scans of any topology into a correspondence set in the template's order."""

from __future__ import annotations

NAME = "register"
HELP = "register raw scans (any topology, any heading and place) into a correspondence set"
DESCRIPTION = """Bring scans from a scanner, photogrammetry or an artist into correspondence with the
template. Each SCAN is an OBJ, PLY or USD mesh of one person standing upright near the template's
dress pose (limbs within about 10 degrees), at any heading and place on the floor, with any vertex
count, order and topology, holes (soles, top of the head, occluded patches) and noise.

Per scan: the floor, footprint and heading place it coarsely (both facing directions are tried and
the better fit kept); a statistical shape prior (a PCA of --examples, or of the bodies a --model was
fitted on; default the bundled sample set of --sex) is fitted together with the limbs' pose through
the template's skinning and a rigid placement; a Laplacian-regularised refinement then follows the
scan, leaving holes to the prior. The result is unposed into the dress pose through the skeleton,
in the template's frame.

Output: one body per scan, named after the file stem. Provenance records the source file and its
SHA-256, the fit settings, the rigid placement (scan metres -> template frame) and the quality:
surface distance from the body to the scan (mean, p95, max) and the share of the scan used.

A scan that cannot be registered (not a body, a partial body, lying down, wrong units, unreadable)
is reported by name while the others still complete. Then nothing is written and the exit code is
2, unless --skip-bad writes the set without those scans.

examples:
  usdbody register --template template scan_anna --out anna.usdc
  usdbody register --template template.usda scans/*.ply --sex female --jobs 2 --out registered.usdc
  usdbody register --template T scan_cm.obj --mesh-scale 0.01 --mesh-up Z --json --out one.usdc"""


def add_arguments(p):
    from ..jsonout import add_json_argument
    from ..samples import input_path

    p.add_argument("scans", nargs="+", type=input_path, metavar="SCAN",
                   help="OBJ, PLY or USD scans (or the sample name scan_anna)")
    p.add_argument("--template", required=True, type=input_path, metavar="T",
                   help="template asset (or the sample name template)")
    p.add_argument("--sex", choices=("female", "male"), default="female",
                   help="sex of every scanned body, and of the default prior (default female)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--examples", type=input_path, metavar="SET", help="correspondence set for the shape prior "
                                                                       "(default: the sample set of --sex)")
    g.add_argument("--model", type=input_path, metavar="MODEL",
                   help="use the bodies a fitted model was made from as the prior")
    p.add_argument("--components", type=int, default=40, metavar="K", help="shape prior components (default 40)")
    p.add_argument("--mesh-scale", type=float, default=1.0, metavar="S",
                   help="OBJ/PLY: metres per file unit (default 1; 0.01 for cm, 0.001 for mm)")
    p.add_argument("--mesh-up", type=str.lower, choices=("y", "z"), default="y",
                   help="OBJ/PLY: the file's up axis (default Y)")
    p.add_argument("--landmarks", type=input_path, metavar="FILE",
                   help="JSON landmarks in the scan files' coordinates: {name: [x, y, z]} for one scan or "
                        "{scan stem: {name: [x, y, z]}}; names: head_top hand_l hand_r toe_l toe_r crotch")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes (default 1)")
    p.add_argument("--skip-bad", action="store_true",
                   help="write the set without the scans that fail (default: write nothing)")
    p.add_argument("--progress", action="store_true", help="show progress even when stderr is not a terminal")
    add_json_argument(p)
    p.add_argument("--out", required=True, metavar="SET", help="output correspondence set .usda/.usdc")


def bundled_examples(sex: str):
    """The bundled sample set of ``sex`` (InputError when the samples are not installed)."""
    from ..samples import sample_path

    return sample_path(f"examples_{sex}")


def load_prior(template, args):
    """The ShapePrior the options ask for."""
    import numpy as np

    from ..errors import InputError
    from ..registration import fit_prior
    from ..usdio import examples as examples_io

    if args.model:
        from ..usdio.model import read_model

        model = read_model(args.model)[0]
        model.check_template(template, args.model)
        points = np.stack([model.decode(template, c).points for c in np.asarray(model.coefficients_)])
        return fit_prior(points, args.components, source=f"model {args.model}")
    from pathlib import Path

    path = Path(args.examples) if args.examples else bundled_examples(args.sex)
    if not args.examples and not path.is_file():
        raise InputError(f"no --examples given and the bundled sample set {path} is missing; "
                         f"pass --examples SET or --model MODEL")
    bodies = examples_io.read_examples(path, template)
    keep = [i for i, s in enumerate(bodies.sexes) if s == args.sex]
    if len(keep) < 2:
        raise InputError(f"{path}: has {len(keep)} {args.sex} bodies; the shape prior needs at least 2 "
                         f"(pass --examples with bodies of that sex)")
    return fit_prior(bodies.points[keep], args.components, source=f"examples {path.name}"
                     f" ({len(keep)} {args.sex} bodies)")


def run(args) -> int:
    import sys
    import warnings
    from pathlib import Path

    import numpy as np

    from ..errors import InputError, ParameterError, UsdBodyError
    from ..jsonout import print_json
    from ..registration import RegistrationSettings
    from ..registration.batch import Job, register_many
    from ..registration.landmarks import landmark_pairs, read_landmark_file
    from ..types import BodySet
    from ..usdio import examples as examples_io
    from ..usdio import skel as skel_io
    from ..usdio.scans import read_scan
    from ..usdio.stage import check_output_path, protect_inputs

    out = check_output_path(args.out)
    protect_inputs(out, args.template, args.examples, args.model, args.landmarks, *args.scans)
    if args.jobs < 1:
        raise ParameterError(f"--jobs {args.jobs}: expected at least 1")
    if args.components < 1:
        raise ParameterError(f"--components {args.components}: expected at least 1")
    if not (np.isfinite(args.mesh_scale) and args.mesh_scale > 0):
        raise ParameterError(f"--mesh-scale {args.mesh_scale}: expected a positive number of metres per file unit")
    seen = {}
    for f in args.scans:
        ident = examples_io.identifier(Path(f).stem)
        if ident in seen:
            raise ParameterError(f"{f}: body name {Path(f).stem!r} repeats that of {seen[ident]}")
        seen[ident] = f
    template = skel_io.read_template(args.template)
    given = read_landmark_file(args.landmarks) if args.landmarks else {}
    if "" in given and len(args.scans) > 1:
        raise InputError(f"{args.landmarks}: gives one set of landmarks for {len(args.scans)} scans; key them by "
                         f"scan name ({{\"{Path(args.scans[0]).stem}\": {{...}}}})")
    stems = {Path(f).stem for f in args.scans}
    unknown = sorted(set(given) - stems - {""})
    if unknown:
        raise InputError(f"{args.landmarks}: landmarks for {unknown[0]!r}, which is not one of the scans")
    prior = load_prior(template, args)
    settings = RegistrationSettings()

    failures, scans, jobs = {}, {}, []
    for f in args.scans:
        try:
            scan = read_scan(f, args.mesh_scale, args.mesh_up)
        except InputError as exc:
            failures[Path(f).stem] = str(exc)
            report_failure(exc, len(args.scans))
            continue
        scans[scan.name] = scan
        lm = given.get(scan.name, given.get(""))
        pairs = None
        if lm:
            to_internal = np.linalg.inv(scan.to_file)
            conv = {k: v @ to_internal[:3, :3] + to_internal[3, :3] for k, v in lm.items()}
            pairs = landmark_pairs(template, conv)
        jobs.append(Job(scan.name, scan.points, scan.triangles, pairs, where=scan.path))

    bar = None
    if jobs:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc="register", unit="scan", file=sys.stderr,
                   disable=False if args.progress else None, leave=False)

    def advance(name):
        if bar is not None:
            bar.set_postfix_str(name)
            bar.update(1)

    try:
        # The checks' hints quote the --mesh-scale and --mesh-up the user gave.
        results = register_many(template, jobs, prior, settings, n_jobs=args.jobs, progress=advance,
                                hints={"mesh_scale": args.mesh_scale, "mesh_up": args.mesh_up})
    finally:
        if bar is not None:
            bar.close()
    ok_names, ok_points, provenance, report = [], [], [], []
    for name, res in results:
        if isinstance(res, UsdBodyError):
            failures[name] = str(res)
            report_failure(res, len(args.scans))
            continue
        scan = scans[name]
        prov = provenance_of(scan, res, prior, settings, args)
        ok_names.append(name)
        ok_points.append(res.points)
        provenance.append(prov)
        report.append({"name": name, "ok": True, **prov})
    for name, msg in failures.items():
        report.append({"name": name, "ok": False, "error": msg})
    if failures and (not args.skip_bad or not ok_names):
        if args.json:
            print_json("register", written=None, scans=report)
        if len(args.scans) == 1:
            raise InputError(next(iter(failures.values())))
        bad = ", ".join(sorted(failures))
        raise InputError(f"{len(failures)} of {len(args.scans)} scans could not be registered ({bad}); nothing "
                         f"written" + ("" if len(failures) == len(args.scans) else " (--skip-bad writes the others)"))
    for name in failures:
        warnings.warn(f"{name}: skipped (--skip-bad)")
    bodies = BodySet(names=ok_names, sexes=[args.sex] * len(ok_names), points=np.stack(ok_points),
                     provenance=provenance)
    examples_io.write_examples(template, bodies, out)
    if args.json:
        print_json("register", written=str(out), scans=report)
    else:
        for p in provenance:
            q = p["quality"]
            print(f"{p['source_file']}: mean {q['surface_distance_mean_mm']:.1f} mm, p95 "
                  f"{q['surface_distance_p95_mm']:.1f} mm to the scan; {100 * q['scan_share_used']:.0f} % of the "
                  f"scan used; heading {p['placement']['heading_deg']:.0f} deg")
        print(f"{out}: {len(ok_names)} {'body' if len(ok_names) == 1 else 'bodies'} registered" + (f", {len(failures)} skipped" if failures else ""))
    return 0


def report_failure(exc, n_scans: int) -> None:
    """One stderr line per failed scan of a batch (a single scan's error is the command's own line)."""
    import sys

    if n_scans > 1:
        print(f"usdbody register: error: {exc}", file=sys.stderr)


def provenance_of(scan, res, prior, settings, args) -> dict:
    """The provenance entry of one registered body (JSON-ready)."""
    from pathlib import Path

    import numpy as np


    return {
        "source_file": Path(scan.path).name,
        "source_sha256": scan.sha256,
        "source_units": scan.units,
        "method": "usdbody register (coarse heading search, PCA shape + limb pose through the skinning, "
                  "Laplacian refinement, unposed to the dress pose)",
        "prior": {"source": prior.source, "components": prior.n_components},
        "settings": settings.as_dict(),
        "landmarks": bool(args.landmarks),
        "placement": {
            "scan_to_template": np.round(res.placement, 9).tolist(),
            "heading_deg": round(res.heading_deg, 3),
            "note": "row-vector 4x4: template point = [scan point in metres, Y up, 1] @ matrix",
        },
        "pose_deg": {name: round(float(np.degrees(np.linalg.norm(res.pose[i]))), 3)
                     for i, name in res.posed_joints},
        "quality": res.quality.as_dict(),
    }
