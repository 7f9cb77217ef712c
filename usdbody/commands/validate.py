"""``usdbody validate``: USD's validators plus the project's UsdSkel rules."""

from __future__ import annotations

NAME = "validate"
HELP = "check a USD file with USD's validators and the project's UsdSkel rules"
DESCRIPTION = """Check a USD file: pxr.UsdValidation's validators, then the project's rules (joint
paths and transform counts, invertible bind transforms consistent with the rest pose, influence
indices in range, weights finite/non-negative/summing to 1, unique joint leaf names, finite
points, extents that bound the points, blend-shape offsets, face indices in range, invertible
geomBindTransforms, non-degenerate skinned bodies, no opinion outside a variant that overrides the
variant's, defaultPrim/upAxis/a positive metersPerUnit; `--rules` lists them all). Variant
sets on the defaultPrim are checked variant by variant. Exit 0 when clean, 1 on errors (and on
warnings with --strict).

--profile nvidia adds NVIDIA's asset validator (the usd-validation-nvidia package, as
`nvidia_usd_validate --variants` runs it with its default rules); its findings are named
nvidia:<Rule>. Install it with: pip install 'usdbody[validate]'.

examples:
  usdbody validate person_shapes.usdc --strict
  usdbody validate person_shapes.usdc --profile nvidia"""


def add_arguments(p):
    from ..samples import input_path

    p.add_argument("file", nargs="?", type=input_path, help="USD file (.usda, .usdc, .usd)")
    p.add_argument("--strict", action="store_true", help="treat warnings as errors")
    p.add_argument("--rules", action="store_true", help="list the project's rules and exit")
    p.add_argument("--profile", choices=("usdbody", "nvidia"), default="usdbody",
                   help="usdbody: USD's validators and the project's rules (default); nvidia: those plus "
                        "NVIDIA's asset validator (needs the validate extra)")
    from ..jsonout import add_json_argument

    add_json_argument(p)


def run(args) -> int:
    from ..usdio.validate import RULES, validate_file

    if args.rules:
        if args.json:
            from ..jsonout import print_json

            print_json("validate.rules", rules=[{"name": r.name, "description": r.description} for r in RULES])
            return 0
        for r in RULES:
            print(f"{r.name}: {r.description}")
        return 0
    if not args.file:
        from ..errors import InputError

        raise InputError("a USD file to validate is required (or --rules)")
    profile = getattr(args, "profile", "usdbody")
    if profile == "nvidia":
        from ..usdio.validate_nvidia import unavailable_reason

        why = unavailable_reason()
        if why:
            from ..errors import InputError

            raise InputError(why)
    findings = validate_file(args.file)
    if profile == "nvidia":
        from ..usdio.validate_nvidia import validate_file_nvidia

        findings = findings + validate_file_nvidia(args.file).findings
    from ..render.report import plural

    errors = [f for f in findings if f.severity == "error" or args.strict]
    n_err = len([f for f in findings if f.severity == "error"])
    n_warn = len(findings) - n_err
    if args.json:
        from ..jsonout import print_json

        print_json("validate", file=str(args.file), profile=profile, strict=bool(args.strict), passed=not errors,
                   errors=n_err, warnings=n_warn,
                   findings=[{"rule": f.rule, "severity": f.severity, "path": f.path, "variant": f.variant,
                              "message": f.message} for f in findings])
        return 1 if errors else 0
    for f in findings:
        print(f)
    print(f"{args.file}: {plural(n_err, 'error')}, {plural(n_warn, 'warning')}")
    return 1 if errors else 0
