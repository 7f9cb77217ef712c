"""The ``nvidia`` validation profile: NVIDIA's asset validator (usd-validation-nvidia) run on a file.

Studios run ``nvidia_usd_validate --variants`` (the package's default rules, every variant of
every variant set) on what they receive. This module runs the same engine through its Python API,
so ``usdbody validate --profile nvidia`` reports what that command reports, as usdbody findings
next to the project's own rules. The package is an optional extra: ``pip install 'usdbody[validate]'``.

Severities map as: FAILURE (a rule is not met) and ERROR (a rule could not run) -> error;
WARNING -> warning; INFO is dropped. Rule names carry the prefix ``nvidia:``.

Waivers. :data:`WAIVERS` is the one place where a rule of the package is waived for usdbody
assets, with the reason. It is empty: every file kind usdbody writes passes the default rules
when written in the default format. A waiver would be applied here only, and the waived findings
are still counted in :attr:`NvidiaReport.waived`, never dropped silently.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from pxr import Sdf

from ..errors import InputError
from .validate import ERROR, WARNING, Finding

PACKAGE = "usd-validation-nvidia"
PREFIX = "nvidia:"

WAIVERS: dict = {
    # "RuleName": "why this rule is wrong for this kind of asset",
}


@dataclass
class NvidiaReport:
    """Findings from the package's rules; ``waived`` holds those :data:`WAIVERS` set aside."""

    findings: list = field(default_factory=list)
    waived: list = field(default_factory=list)
    version: str = ""


def unavailable_reason() -> str | None:
    """Why the nvidia profile cannot run (the package is missing or broken), or None when it can."""
    try:
        import usd_validation_nvidia  # noqa: F401
    except ImportError as exc:
        return (f"the nvidia profile needs the {PACKAGE} package ({exc}); "
                f"install the validate extra: pip install 'usdbody[validate]'")
    return None


def _where(at) -> tuple:
    """(path, variant label) of an issue's location: a prim, property, layer or nothing."""
    if at is None:
        return "/", ""
    if isinstance(at, (list, tuple)):
        return _where(at[0]) if at else ("/", "")
    path = getattr(at, "path", None)
    if path is None:
        identifier = getattr(getattr(at, "layer", None), "identifier", None) or getattr(at, "identifier", None)
        return (str(identifier) if identifier else str(getattr(at, "as_str", lambda: at)())), ""
    selections = getattr(at, "variant_selection_path", Sdf.Path.emptyPath)
    variant = ""
    if selections and not selections.isEmpty:
        variant = ",".join(f"{s}={v}" for p in selections.GetPrefixes() if p.IsPrimVariantSelectionPath()
                           for s, v in [p.GetVariantSelection()] if v)
    return str(path), variant


def _finding(issue) -> Finding | None:
    from usd_validation_nvidia import IssueSeverity

    if issue.severity in (IssueSeverity.FAILURE, IssueSeverity.ERROR):
        severity = ERROR
    elif issue.severity == IssueSeverity.WARNING:
        severity = WARNING
    else:
        return None
    rule = issue.rule.__name__ if issue.rule is not None else "engine"
    path, variant = _where(issue.at)
    message = " ".join(str(issue.message).split())
    return Finding(PREFIX + rule, severity, path, message, variant)


def validate_file_nvidia(path) -> NvidiaReport:
    """Run the package's default rules on the USD file at ``path``, every variant included.

    Raises InputError when the package is not installed (exit 2: the user asked for a profile this
    installation lacks).
    """
    why = unavailable_reason()
    if why:
        raise InputError(why)
    import usd_validation_nvidia as uvn

    # The package logs every issue again through logging; usdbody prints its own findings.
    log = logging.getLogger("usd_validation_nvidia")
    level, log.level = log.level, logging.CRITICAL
    try:
        results = uvn.ValidationEngine(init_rules=True, variants=True).validate(str(path))
    finally:
        log.setLevel(level)
    report = NvidiaReport(version=str(getattr(uvn, "__version__", "")))
    seen = set()
    for issue in results.issues:
        f = _finding(issue)
        if f is None:
            continue
        key = (f.rule, f.severity, f.path, f.message, f.variant)
        if key in seen:
            continue
        seen.add(key)
        (report.waived if f.rule[len(PREFIX):] in WAIVERS else report.findings).append(f)
    return report
