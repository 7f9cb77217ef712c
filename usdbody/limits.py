"""Hard limits on numbers from the command line: positive finite scales and physically possible bodies."""

from __future__ import annotations

import argparse
import math

import numpy as np

from .errors import ParameterError
from .plausibility import FAT_PERCENT_RANGE, GIRTH_RANGES_CM, HIP_WAIST_RATIO_RANGE, STATURE_RANGE_M

FLOAT32_MAX = float(np.finfo(np.float32).max)

# What a human body can measure, whatever the model's sample: the plausibility guard's physical ranges,
# which no flag lifts (--allow-extrapolation only widens the trust in the model, not what a body is).
PHYSICAL_RANGES = {
    "stature_cm": tuple(100.0 * v for v in STATURE_RANGE_M),
    "fat_percent": FAT_PERCENT_RANGE,
    "hip_waist_ratio": HIP_WAIST_RATIO_RANGE,
    **GIRTH_RANGES_CM,
}
# Any other parameter: finite and of a size a body's measurement can have.
OTHER_LIMIT = 1e4


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 that float32 can hold (scales, sizes)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and 0.0 < value <= FLOAT32_MAX):
        raise argparse.ArgumentTypeError(f"{text}: expected a finite number greater than 0")
    return value


def check_physical(names, values, what: str) -> None:
    """ParameterError naming ``what``, the parameter, its value and the physical range when a value
    cannot belong to a human body. names : (n,) str ; values : (n,) float."""
    for name, v in zip(names, np.asarray(values, dtype=np.float64).ravel()):
        lo, hi = PHYSICAL_RANGES.get(name, (-OTHER_LIMIT, OTHER_LIMIT))
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ParameterError(f"{what} {name}={v:g} is outside the physical range {lo:g}..{hi:g} of a human "
                                 f"body (a hard limit; --allow-extrapolation does not lift it)")


def check_finite32(values, what: str) -> np.ndarray:
    """``values`` as float64, ParameterError naming ``what`` unless every value is finite and fits in
    float32 (what USD points and extents are stored as)."""
    a = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(a) | (np.abs(a) > FLOAT32_MAX)
    if bad.any():
        i = int(np.flatnonzero(bad.ravel())[0])
        raise ParameterError(f"{what}: value {a.ravel()[i]:g} (element {i}) is not a finite number float32 can "
                             f"hold (|x| <= {FLOAT32_MAX:.3g})")
    return a


def check_parameters(model, x, allow_extrapolation: bool, what: str, checked=None) -> None:
    """A target or source vector x (p,) for a BodyShapeModel: the model's sample-range check (warns, or
    refuses beyond 3 SD unless ``allow_extrapolation``) and the physical limits (always refused).

    checked : names whose values come from the user (default all); the others take only the physical check.
    """
    names = model.parameter_names
    if allow_extrapolation:  # refuse the impossible before warning about the merely unusual
        check_physical(names, x, what)
    given = [v if checked is None or p in checked else info.mean
             for p, v, info in zip(names, np.asarray(x, dtype=np.float64), model.parameters_)]
    model.check_range(given, allow_extrapolation, what=what)
    check_physical(names, x, what)
