"""The plausibility guard: is a body a human in metres, Y up, before anything measures or rigs it?

A body read in the wrong units or with the wrong up axis still measures, rigs and modifies without
any numerical error, and gives nonsense (a 43 cm woman with 70 % fat). These checks refuse such a
body with one line naming what was found and the likely cause. They are pure numpy; the readers in
``usdbody.usdio`` and the commands call them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .errors import ImplausibleBodyError, UsdBodyError

STATURE_RANGE_M = (0.5, 2.5)
# Physical ranges of adult (and child) tape measurements, cm: far wider than any real body, so a
# body outside them is not a body in the expected units, vertex order or dress pose.
GIRTH_RANGES_CM = {
    "neck_cm": (15.0, 80.0),
    "waist_cm": (30.0, 220.0),
    "abdomen_cm": (30.0, 220.0),
    "hip_cm": (40.0, 220.0),
    "chest_cm": (40.0, 220.0),
    "thigh_cm": (20.0, 120.0),
    "upper_arm_cm": (10.0, 80.0),
    "calf_cm": (15.0, 80.0),
}
FAT_PERCENT_RANGE = (2.0, 70.0)
HIP_WAIST_RATIO_RANGE = (0.5, 2.5)
# The up axis may fall short of the longest extent by this factor (arms spread wider than tall).
UP_AXIS_SLACK = 1.05
# (metres per file unit, name) tried in order when the stature is out of range.
_UNITS = ((0.01, "centimetres"), (0.001, "millimetres"), (0.0254, "inches"), (0.1, "decimetres"),
          (100.0, "metres scaled by 0.01"), (1000.0, "metres scaled by 0.001"))
_AXES = "XYZ"
# A body in correspondence turned further than this from the template is refused: the body vector
# has no rotation, so it would be rigged and modified sideways.
MAX_TURN_DEGREES = 20.0


@dataclass(frozen=True)
class Hints:
    """How the user of a command fixes units and axes: its option names, or None for USD input."""

    scale: str | None = None
    up: str | None = None

    def for_scale(self, factor: float, unit: str) -> str:
        if self.scale and factor < 1:
            return f"looks like {unit}: pass {self.scale} {factor:g}"
        if self.scale:
            return f"looks like {unit}: is the file already in metres? ({self.scale} multiplies it)"
        return (f"looks like {unit}: the file's metersPerUnit or a transform above the body scales it by "
                f"{1 / factor:g}")

    def for_axis(self, axis: int) -> str:
        name = _AXES[axis]
        if self.up and name == "Z":
            return f"the body lies along Z: pass {self.up} z"
        if self.up:
            return f"the body lies along {name}: rotate it to stand along +Y ({self.up} takes y or z)"
        return (f"the body lies along {name}: the file's upAxis or a rotation on the body or its parents "
                f"does not stand it up")


USD_INPUT = Hints()
MESH_OPTIONS = Hints("--mesh-scale", "--mesh-up")
IMPORT_OPTIONS = Hints("--scale", "--up")


def _column_means(p: np.ndarray) -> np.ndarray:
    """(3,) means of the columns of p (n, 3). Reducing a contiguous copy of each column is ~20x faster
    than reducing along axis 0 of (n, 3), which guarding a 1,000-body fit did 2,000 times."""
    return np.ascontiguousarray(p.T).mean(axis=1)


def best_rotation(reference, points) -> np.ndarray:
    """The rotation R (3, 3), row-vector convention, that best maps centred ``reference`` onto centred
    ``points`` (Kabsch, no reflection). reference, points : (n, 3) in correspondence."""
    a = reference - _column_means(reference)
    b = points - _column_means(points)
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def geometry_problem(points, hints: Hints = USD_INPUT, reference=None) -> str | None:
    """What is wrong with a body's shape in space, or None when it is plausible.

    points : (n_vertices, 3) float, metres, +Y up (as read)
    reference : optional (n_vertices, 3) template points in correspondence, to tell upside-down bodies
    Checks: finite points; the longest extent along Y; stature (Y extent) within STATURE_RANGE_M;
    with ``reference``, neither upside down nor turned more than MAX_TURN_DEGREES from it.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 4:
        return f"has points of shape {p.shape}, expected (n_vertices >= 4, 3)"
    if not np.isfinite(p).all():
        bad = ~np.isfinite(p).all(axis=1)
        return f"vertex {int(np.argmax(bad))} has a non-finite coordinate"
    cols = np.ascontiguousarray(p.T)  # see _column_means
    extent = cols.max(axis=1) - cols.min(axis=1)
    longest = int(np.argmax(extent))
    if longest != 1 and extent[longest] > UP_AXIS_SLACK * extent[1]:
        return (f"its longest extent is {extent[longest]:.3g} along {_AXES[longest]}, its height along Y "
                f"only {extent[1]:.3g}; {hints.for_axis(longest)}")
    stature = float(extent[1])
    lo, hi = STATURE_RANGE_M
    if not lo <= stature <= hi:
        found = f"is {stature:.4g} m tall (expected {lo:g}-{hi:g} m)"
        for factor, unit in _UNITS:
            if 1.0 <= stature * factor <= 2.3:
                return f"{found}; {hints.for_scale(factor, unit)}"
        return f"{found}; check the units and scale of the input"
    if reference is not None:
        ref = np.asarray(reference, dtype=np.float64)
        if ref.shape == p.shape:
            r = best_rotation(ref, p)
            angle = float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))
            if r[1, 1] < 0:
                return ("is upside down (its heights run opposite to the template's); "
                        + ("rotate it to stand along +Y" if hints.up else
                           "the file's upAxis or a rotation on the body or its parents turns it over"))
            if angle > MAX_TURN_DEGREES:
                axis = np.array([r[1, 2] - r[2, 1], r[2, 0] - r[0, 2], r[0, 1] - r[1, 0]])
                about = _AXES[int(np.argmax(np.abs(axis)))]
                return (f"is turned {angle:.0f} degrees (mostly about {about}) from the template's orientation; "
                        f"bodies must face the template's way: remove the rotation on it or its parents")
    return None


def measurement_problem(values: Mapping[str, float]) -> str | None:
    """What is physically impossible in a body's measurements, or None.

    values : mapping of measurement field (``stature_cm``, ``waist_cm``, ..., ``fat_percent``) -> float;
    fields that are absent are not checked.
    """
    for field, (lo, hi) in GIRTH_RANGES_CM.items():
        if field in values:
            v = float(values[field])
            if not (np.isfinite(v) and lo <= v <= hi):
                return (f"measures a {field[:-3].replace('_', ' ')} girth of {v:.4g} cm (physical range "
                        f"{lo:g}-{hi:g} cm); are its vertices in the template's order and dress pose?")
    if "hip_waist_ratio" in values:
        v = float(values["hip_waist_ratio"])
        lo, hi = HIP_WAIST_RATIO_RANGE
        if not (np.isfinite(v) and lo <= v <= hi):
            return f"has a hip-to-waist ratio of {v:.4g} (physical range {lo:g}-{hi:g})"
    if "fat_percent" in values:
        v = float(values["fat_percent"])
        lo, hi = FAT_PERCENT_RANGE
        if not (np.isfinite(v) and lo <= v <= hi):
            return (f"measures {v:.4g} % body fat (physical range {lo:g}-{hi:g} %); check its units, up axis "
                    f"and vertex order")
    return None


def body_problem(points, *, sex=None, counts=None, indices=None, hints: Hints = USD_INPUT, reference=None,
                 landmarks=None) -> str | None:
    """geometry_problem, then (when ``sex``, ``counts`` and ``indices`` are given) measurement_problem.

    points : (n_vertices, 3) ; counts : (n_faces,) ; indices : (n_corners,) ; sex : "female" / "male"
    """
    why = geometry_problem(points, hints, reference)
    if why or sex is None or counts is None or indices is None:
        return why
    from .method.anthropometry import measure
    from .method.landmarks import load_landmarks

    lm = load_landmarks() if landmarks is None else landmarks
    if lm.n_vertices != len(points):
        return None  # the landmarks are defined on another template: girths cannot be placed
    try:
        m = measure(np.asarray(points, dtype=np.float64)[None], counts, indices, [sex], landmarks=lm)
    except UsdBodyError as exc:
        return f"cannot be measured ({str(exc).split(': ', 1)[-1]})"
    return measurement_problem(m.as_records()[0])


def check_body(points, what: str, *, sex=None, counts=None, indices=None, hints: Hints = USD_INPUT,
               reference=None, landmarks=None) -> None:
    """Raise ImplausibleBodyError("<what>: <problem>; <likely cause>") unless the body is plausible.

    points : (n_vertices, 3) float, metres, +Y up ; what : the body's name for the message (file:prim)
    sex, counts (n_faces,), indices (n_corners,) : give all three to also check the measured girths
    and fat % (one measurement, about 15 ms); reference : (n_vertices, 3) template points (upside down)
    hints : MESH_OPTIONS / IMPORT_OPTIONS name the options that fix units and axes; USD_INPUT otherwise
    """
    why = body_problem(points, sex=sex, counts=counts, indices=indices, hints=hints, reference=reference,
                       landmarks=landmarks)
    if why:
        raise ImplausibleBodyError(f"{what}: {why}")


def check_measurements(measurements, what=None) -> None:
    """Raise ImplausibleBodyError for the first body whose measurements are impossible.

    measurements : usdbody.method.anthropometry.Measurements (n bodies) ; what : optional (n,) names for
    the messages (default: the measurements' own names)
    """
    records = measurements.as_records()
    names = list(what) if what is not None else [r["name"] for r in records]
    for name, r in zip(names, records):
        why = measurement_problem(r)
        if why:
            raise ImplausibleBodyError(f"{name}: {why}")
