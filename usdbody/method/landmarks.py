"""Measuring landmarks: the vertex sets, regions and girth definitions that say where on a topology each
measurement is taken, as data (JSON), for MakeHuman's topology or an adopted template's."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..errors import ParameterError
from ..types import reduce_through_init

GIRTH_NAMES = ("neck", "waist", "abdomen", "hip", "chest", "thigh", "upper_arm", "calf")
LANDMARKS_FORMAT = "usdbody.landmarks/1"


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


_SET_FIELDS = ("from_vertices", "to_vertices", "normal_from", "normal_to", "seed")
_SET_KEYS = {"from_vertices": "from", "to_vertices": "to", "normal_from": "normal_from",
             "normal_to": "normal_to", "seed": "seed"}  # field -> key in the JSON "weights" object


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
    weights : mapping of a vertex-set field name to (k,) float64 weights summing to 1, for sets that are
        weighted means rather than plain means (landmarks carried onto another topology by
        :mod:`usdbody.adopt` are barycentric points on its surface); empty: plain means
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
    weights: Mapping = field(default_factory=dict)

    __reduce__ = reduce_through_init

    def __post_init__(self):
        for f in _SET_FIELDS:
            object.__setattr__(self, f, _frozen_ints(getattr(self, f)))
        weights = {}
        for f, w in dict(self.weights or {}).items():
            if f not in _SET_FIELDS:
                raise ParameterError(f"landmark {self.name!r}: weights for unknown vertex set {f!r}")
            w = np.array(w, dtype=np.float64).reshape(-1)
            if w.shape != getattr(self, f).shape or not np.isfinite(w).all() or abs(w.sum() - 1.0) > 1e-6:
                raise ParameterError(f"landmark {self.name!r}: {f} weights must be {getattr(self, f).size} finite "
                                     f"numbers summing to 1")
            w.setflags(write=False)
            weights[f] = w
        object.__setattr__(self, "weights", MappingProxyType(weights))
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
        grid = np.linspace(self.fractions[0], self.fractions[1], int(self.samples))
        grid.setflags(write=False)
        object.__setattr__(self, "_grid", grid)

    @property
    def uses_up_normal(self) -> bool:
        return self.normal_from.size == 0

    @property
    def level_fractions(self) -> np.ndarray:
        """(samples,) read-only: the fractions of the planes tried, evenly spaced over ``fractions``."""
        return self._grid

    def set_mean(self, points, f: str):
        """(B, 3) the (weighted) mean of vertex set ``f`` on bodies points (B, n, 3)."""
        idx = getattr(self, f)
        if f in self.weights:
            return np.einsum("k,bkc->bc", self.weights[f], points.take(idx, axis=1))
        return np.add.reduce(points.take(idx, axis=1), axis=1) / idx.size  # ndarray.mean's sum and division

    def to_dict(self) -> dict:
        normal = "up" if self.uses_up_normal else {"from": self.normal_from.tolist(), "to": self.normal_to.tolist()}
        d = {"description": self.description, "region": self.region, "from": self.from_vertices.tolist(),
             "to": self.to_vertices.tolist(), "fractions": list(self.fractions), "samples": int(self.samples),
             "pick": self.pick, "normal": normal}
        if self.seed.size:
            d["seed"] = self.seed.tolist()
        if self.weights:
            d["weights"] = {_SET_KEYS[f]: w.tolist() for f, w in self.weights.items()}
        return d

    @classmethod
    def from_dict(cls, name: str, d: Mapping) -> "GirthLandmark":
        try:
            normal = d.get("normal", "up")
            nf, nt = ([], []) if normal == "up" else (normal["from"], normal["to"])
            keys = {v: k for k, v in _SET_KEYS.items()}
            weights = {keys.get(k, k): v for k, v in dict(d.get("weights", {})).items()}
            return cls(name, str(d.get("description", "")), str(d["region"]), d["from"], d["to"],
                       d.get("fractions", (0.0, 0.0)), int(d.get("samples", 1)), str(d.get("pick", "max")),
                       nf, nt, d.get("seed", []), weights)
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

    __reduce__ = reduce_through_init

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
        return {"format": LANDMARKS_FORMAT, "info": dict(self.info), "n_vertices": int(self.n_vertices),
                "regions": {k: _indices_to_ranges(v) for k, v in self.regions.items()},
                "girths": {k: g.to_dict() for k, g in self.girths.items()}}

    def to_json(self) -> str:
        text = json.dumps(self.to_dict(), indent=1)
        # Keep flat lists of numbers on one line so the file stays readable.
        return re.sub(r"\[\s+([-\d.,\s]+?)\s+\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text)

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


_DEFAULT_LANDMARKS = None


def load_landmarks(path=None) -> Landmarks:
    """Landmarks from a JSON file; default: the package's data/landmarks.json (MakeHuman HM08 body)."""
    global _DEFAULT_LANDMARKS
    if path is None:
        if _DEFAULT_LANDMARKS is None:  # Landmarks are immutable: parse the package's once
            _DEFAULT_LANDMARKS = Landmarks.from_json(resources.files("usdbody").joinpath("data/landmarks.json").read_text())
        return _DEFAULT_LANDMARKS
    else:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ParameterError(f"landmarks: cannot read {str(path)!r} ({exc.strerror})") from exc
    return Landmarks.from_json(text)


LANDMARKS_INFO_KEY = "landmarks"  # a template's customData usdbody key holding its own landmarks (JSON)


def template_landmarks(template=None, n_vertices=None, what: str = "body") -> Landmarks:
    """The landmarks that measure bodies of ``template``'s topology.

    An adopted template (``usdbody adopt-template``) carries its own in ``info["landmarks"]`` (JSON);
    any other template, or none, uses the package's (MakeHuman's topology). ``n_vertices`` (default:
    the template's) must match them, else ParameterError saying which template to pass.
    """
    info = dict(getattr(template, "info", None) or {})
    text = info.get(LANDMARKS_INFO_KEY)
    lm = Landmarks.from_json(text) if text else load_landmarks()
    n = int(n_vertices if n_vertices is not None else getattr(template, "n_vertices", lm.n_vertices))
    if n != lm.n_vertices:
        raise ParameterError(
            f"{what}: has {n} vertices, the measuring landmarks are defined on {lm.n_vertices}"
            + ("" if text else " (MakeHuman's topology); for a studio rig's topology pass its adopted template "
                               "(usdbody adopt-template) with --template"))
    return lm
