"""Body measurements on the template topology: stature, tape girths, hip-to-waist ratio and Hodgdon fat %."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Mapping, Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

from .errors import InputError, ParameterError, TopologyError
from .types import SEXES

MEASUREMENT_FIELDS = (
    "stature_cm",
    "neck_cm",
    "waist_cm",
    "abdomen_cm",
    "hip_cm",
    "chest_cm",
    "thigh_cm",
    "upper_arm_cm",
    "calf_cm",
    "hip_waist_ratio",
    "fat_percent",
)
GIRTH_NAMES = ("neck", "waist", "abdomen", "hip", "chest", "thigh", "upper_arm", "calf")
LANDMARKS_FORMAT = "usdbody.landmarks/1"
UP = np.array([0.0, 1.0, 0.0])
_CM_PER_INCH = 2.54
# A cross-section whose hull encloses less than this (m^2) cannot be a body part.
_MIN_SECTION_AREA = 1e-8


# ----------------------------------------------------------------------------- landmark data


def _ranges_to_indices(ranges, what):
    """[[first, last], ...] inclusive ranges or plain ints -> sorted unique (n,) int64."""
    out = []
    for r in ranges:
        if isinstance(r, (list, tuple)):
            if len(r) != 2 or int(r[0]) > int(r[1]):
                raise ParameterError(f"{what}: range {r!r} is not [first, last] with first <= last")
            out.append(np.arange(int(r[0]), int(r[1]) + 1))
        else:
            out.append(np.array([int(r)]))
    return np.unique(np.concatenate(out)) if out else np.zeros(0, np.int64)


def _indices_to_ranges(idx):
    """(n,) sorted unique ints -> [[first, last], ...] inclusive ranges."""
    idx = np.asarray(idx, np.int64)
    if idx.size == 0:
        return []
    breaks = np.nonzero(np.diff(idx) != 1)[0]
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [idx.size - 1]])
    return [[int(idx[s]), int(idx[e])] for s, e in zip(starts, ends)]


def _frozen_ints(a):
    arr = np.array(a, dtype=np.int64, copy=True).reshape(-1)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class GirthLandmark:
    """How one tape girth is placed on the template.

    The plane point at fraction f is ``mean(points[from]) + f * (mean(points[to]) - mean(points[from]))``;
    ``samples`` fractions evenly spaced over ``fractions`` are tried and ``pick`` ("min" or "max")
    keeps one (one sample: the plane at ``fractions[0]``). The normal is the up axis or the direction
    between the means of two vertex sets. Only polygons whose vertices all lie in ``region`` are cut,
    and of the loops in that cut the tape takes the one around the seed: the mean of ``seed`` vertices
    projected along the normal, or the plane point itself when ``seed`` is empty.

    name, description, region : str
    from_vertices, to_vertices, seed : (k,) int64 vertex indices
    normal_from, normal_to : (k,) int64, both empty for the up axis
    fractions : (f0, f1) floats; samples : int; pick : "min" or "max"
    """

    name: str
    description: str
    region: str
    from_vertices: np.ndarray
    to_vertices: np.ndarray
    fractions: tuple
    samples: int
    pick: str
    normal_from: np.ndarray
    normal_to: np.ndarray
    seed: np.ndarray

    def __post_init__(self):
        for f in ("from_vertices", "to_vertices", "normal_from", "normal_to", "seed"):
            object.__setattr__(self, f, _frozen_ints(getattr(self, f)))
        object.__setattr__(self, "fractions", tuple(float(x) for x in self.fractions))
        where = f"landmark {self.name!r}"
        if len(self.fractions) != 2:
            raise ParameterError(f"{where}: fractions must be [f0, f1], got {self.fractions!r}")
        if int(self.samples) < 1:
            raise ParameterError(f"{where}: samples must be >= 1, got {self.samples!r}")
        if self.pick not in ("min", "max"):
            raise ParameterError(f"{where}: pick must be 'min' or 'max', got {self.pick!r}")
        if self.from_vertices.size == 0 or self.to_vertices.size == 0:
            raise ParameterError(f"{where}: 'from' and 'to' need at least one vertex each")
        if (self.normal_from.size == 0) != (self.normal_to.size == 0):
            raise ParameterError(f"{where}: normal needs both 'from' and 'to' vertices, or 'up'")

    @property
    def uses_up_normal(self) -> bool:
        return self.normal_from.size == 0

    def to_dict(self) -> dict:
        d = {
            "description": self.description,
            "region": self.region,
            "from": self.from_vertices.tolist(),
            "to": self.to_vertices.tolist(),
            "fractions": list(self.fractions),
            "samples": int(self.samples),
            "pick": self.pick,
            "normal": "up"
            if self.uses_up_normal
            else {"from": self.normal_from.tolist(), "to": self.normal_to.tolist()},
        }
        if self.seed.size:
            d["seed"] = self.seed.tolist()
        return d

    @classmethod
    def from_dict(cls, name: str, d: Mapping) -> "GirthLandmark":
        try:
            normal = d.get("normal", "up")
            if normal == "up":
                nf, nt = [], []
            else:
                nf, nt = normal["from"], normal["to"]
            return cls(
                name=name,
                description=str(d.get("description", "")),
                region=str(d["region"]),
                from_vertices=d["from"],
                to_vertices=d["to"],
                fractions=d.get("fractions", (0.0, 0.0)),
                samples=int(d.get("samples", 1)),
                pick=str(d.get("pick", "max")),
                normal_from=nf,
                normal_to=nt,
                seed=d.get("seed", []),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError(f"landmark {name!r}: malformed entry ({exc!r})") from exc


@dataclass(frozen=True, eq=False)
class Landmarks:
    """Measuring landmarks defined on one template topology.

    n_vertices : int, the template's vertex count
    regions : mapping name -> (k,) int64 sorted vertex indices
    girths : mapping girth name -> GirthLandmark, one per GIRTH_NAMES
    info : mapping of provenance strings
    """

    n_vertices: int
    regions: Mapping
    girths: Mapping
    info: Mapping

    def __post_init__(self):
        regions = {str(k): _frozen_ints(v) for k, v in dict(self.regions).items()}
        object.__setattr__(self, "regions", MappingProxyType(regions))
        object.__setattr__(self, "girths", MappingProxyType(dict(self.girths)))
        object.__setattr__(self, "info", MappingProxyType(dict(self.info or {})))
        n = int(self.n_vertices)
        missing = [g for g in GIRTH_NAMES if g not in self.girths]
        if missing:
            raise ParameterError(f"landmarks: girths {missing} missing; required {list(GIRTH_NAMES)}")
        for name, idx in regions.items():
            if idx.size == 0 or idx.min() < 0 or idx.max() >= n:
                raise ParameterError(f"landmarks: region {name!r} must hold vertex indices in [0, {n - 1}]")
        for g in self.girths.values():
            if g.region not in regions:
                raise ParameterError(
                    f"landmark {g.name!r}: region {g.region!r} unknown; defined: {sorted(regions)}"
                )
            for f in ("from_vertices", "to_vertices", "normal_from", "normal_to", "seed"):
                idx = getattr(g, f)
                if idx.size and (idx.min() < 0 or idx.max() >= n):
                    raise ParameterError(f"landmark {g.name!r}: {f} outside [0, {n - 1}]")

    def to_dict(self) -> dict:
        return {
            "format": LANDMARKS_FORMAT,
            "info": dict(self.info),
            "n_vertices": int(self.n_vertices),
            "regions": {k: _indices_to_ranges(v) for k, v in self.regions.items()},
            "girths": {k: g.to_dict() for k, g in self.girths.items()},
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_dict(cls, d: Mapping) -> "Landmarks":
        if d.get("format") != LANDMARKS_FORMAT:
            raise ParameterError(f"landmarks: format {d.get('format')!r}, expected {LANDMARKS_FORMAT!r}")
        try:
            regions = {k: _ranges_to_indices(v, f"region {k!r}") for k, v in d["regions"].items()}
            girths = {k: GirthLandmark.from_dict(k, v) for k, v in d["girths"].items()}
            return cls(int(d["n_vertices"]), regions, girths, d.get("info", {}))
        except (KeyError, TypeError, AttributeError) as exc:
            raise ParameterError(f"landmarks: malformed document ({exc!r})") from exc

    @classmethod
    def from_json(cls, text: str) -> "Landmarks":
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParameterError(f"landmarks: not valid JSON ({exc})") from exc
        return cls.from_dict(d)


def load_landmarks(path=None) -> Landmarks:
    """Landmarks from a JSON file; default: the package's data/landmarks.json (MakeHuman HM08 body)."""
    if path is None:
        text = resources.files("usdbody").joinpath("data/landmarks.json").read_text()
    else:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ParameterError(f"landmarks: cannot read {str(path)!r} ({exc.strerror})") from exc
    return Landmarks.from_json(text)
