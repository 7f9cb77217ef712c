"""Reads MakeHuman/MPFB2 assets (base mesh, targets, rigs, weights) and builds the template.

Coordinates: base.obj and targets are Y-up decimetres; this module hands out Y-up
metres (``0.1 * obj``). The rig JSON is Blender Z-up metres,
``(x, y, z)_blender = (x, -z, y)_yup``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import ParameterError, SourceError
from .files import N_BODY_VERTICES, BaseMesh, _add_modifier, _groups_from_ranges, _read_json, read_obj, read_target
from ..method.skinning import local_from_world
from ..types import Rig, Template, joint_identifier

OBJ_TO_METRES = 0.1
STRATEGIES = ("CUBE", "MEAN", "VERTEX")
_REQUIRED = (
    "3dobjs/base.obj",
    "mesh_metadata/basemesh_vertex_groups.json",
    "rigs/standard",
    "targets/macrodetails",
)


# --------------------------------------------------------------------------- macros


@dataclass(frozen=True)
class Macros:
    """MakeHuman's macro sliders, each in [0, 1]; ethnicity shares are normalised on use."""

    gender: float = 0.5
    age: float = 0.5
    muscle: float = 0.5
    weight: float = 0.5
    height: float = 0.5
    proportions: float = 0.5
    african: float = 1.0 / 3.0
    asian: float = 1.0 / 3.0
    caucasian: float = 1.0 / 3.0

    def __post_init__(self):
        for name, value in asdict(self).items():
            v = float(value)
            if not (np.isfinite(v) and 0.0 <= v <= 1.0):
                raise ParameterError(f"macro {name}={value!r} is outside the allowed range [0, 1]")
            object.__setattr__(self, name, v)
        if self.african + self.asian + self.caucasian <= 0.0:
            raise ParameterError("macros african, asian, caucasian are all 0; at least one must be > 0")

    def as_dict(self) -> dict:
        return {k: float(v) for k, v in asdict(self).items()}


def _age_weights(a: float) -> dict:
    # MakeHuman's human.py uses the literal 5.333 (not 16/3); kept for bit-compatibility.
    if a < 0.5:
        young = max(0.0, (a - 0.1875) * 3.2)
        return {
            "baby": max(0.0, 1.0 - 5.333 * a),
            "child": max(0.0, min(1.0, 5.333 * a) - young),
            "young": young,
            "old": 0.0,
        }
    old = max(0.0, 2.0 * a - 1.0)
    return {"baby": 0.0, "child": 0.0, "young": 1.0 - old, "old": old}


def _min_avg_max(x: float, stem: str) -> dict:
    if x < 0.5:
        return {f"min{stem}": 1.0 - 2.0 * x, f"average{stem}": 2.0 * x, f"max{stem}": 0.0}
    return {f"min{stem}": 0.0, f"average{stem}": 2.0 - 2.0 * x, f"max{stem}": 2.0 * x - 1.0}


def macro_target_weights(m: Macros) -> list[tuple[str, float]]:
    """Macro targets and their blend weights for slider values ``m``.

    Returns a list of ``(relpath under targets/, weight)`` sorted by relpath, weight > 0,
    following the product rules of the MakeHuman README.
    """
    gender = {"female": 1.0 - m.gender, "male": m.gender}
    age = _age_weights(m.age)
    muscle = _min_avg_max(m.muscle, "muscle")
    weight = _min_avg_max(m.weight, "weight")
    height = {"minheight": max(0.0, 1.0 - 2.0 * m.height), "maxheight": max(0.0, 2.0 * m.height - 1.0)}
    props = {
        "uncommonproportions": max(0.0, 1.0 - 2.0 * m.proportions),
        "idealproportions": max(0.0, 2.0 * m.proportions - 1.0),
    }
    total = m.african + m.asian + m.caucasian
    race = {"african": m.african / total, "asian": m.asian / total, "caucasian": m.caucasian / total}

    out: dict[str, float] = {}

    def put(rel, w):
        if w > 0.0:
            key = f"macrodetails/{rel}.target.gz"
            out[key] = out.get(key, 0.0) + w

    for g, wg in gender.items():
        for a, wa in age.items():
            if wg * wa <= 0.0:
                continue
            for r, wr in race.items():
                put(f"{r}-{g}-{a}", wr * wg * wa)
            for mu, wm in muscle.items():
                for we, ww in weight.items():
                    base = wg * wa * wm * ww
                    if base <= 0.0:
                        continue
                    stem = f"{g}-{a}-{mu}-{we}"
                    put(f"universal-{stem}", base)
                    for h, wh in height.items():
                        put(f"height/{stem}-{h}", base * wh)
                    for p, wp in props.items():
                        put(f"proportions/{stem}-{p}", base * wp)
    return sorted(out.items())


# --------------------------------------------------------------------------- data classes


@dataclass(frozen=True, eq=False)
class RigSpec:
    """A MakeHuman rig: bones in parent-first order and their placement rules.

    bone_names : tuple of str, (m,), depth-first from the roots, children sorted by name.
    parents : (m,) int64, -1 for roots.
    heads, tails : tuple of dict, (m,), placement rules (``strategy`` plus
        ``cube_name`` / ``vertex_indices`` / ``vertex_index``).
    rolls : (m,) float64, radians.
    default_heads, default_tails : (m, 3) float64, the JSON's ``default_position``
        converted to Y-up metres (for checks only; never used to place joints).
    """

    name: str
    bone_names: tuple
    parents: np.ndarray
    heads: tuple
    tails: tuple
    rolls: np.ndarray
    default_heads: np.ndarray = field(default=None)
    default_tails: np.ndarray = field(default=None)

    @property
    def joint_paths(self) -> tuple:
        """UsdSkel joint paths: bone names made valid path elements (``pelvis.L`` -> ``pelvis_L``)."""
        leaves = [joint_identifier(n) for n in self.bone_names]
        if len(set(leaves)) != len(leaves):
            dup = sorted({x for x in leaves if leaves.count(x) > 1})
            raise SourceError(f"rig {self.name!r}: bone names {dup[:3]} collide once made valid joint names")
        paths: list[str] = []
        for name, p in zip(leaves, self.parents):
            paths.append(name if p < 0 else f"{paths[p]}/{name}")
        return tuple(paths)


@dataclass(frozen=True)
class ImportReport:
    """What build_template did, for the CLI to print."""

    rig: str
    n_vertices: int
    n_joints: int
    dropped_weight_share: float
    n_unweighted: int
    warnings: tuple = ()


# --------------------------------------------------------------------------- the source


class MakeHumanSource:
    """A folder laid out like MPFB2's data (see sample_assets/makehuman/README.md)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        if not self.root.is_dir():
            raise SourceError(f"{self.root}: MakeHuman source folder not found")
        missing = [r for r in _REQUIRED if not (self.root / r).exists()]
        if missing:
            raise SourceError(f"{self.root}: not a MakeHuman asset folder, missing {', '.join(missing)}")
        if not self.rig_names():
            raise SourceError(f"{self.root / 'rigs/standard'}: no rig.<name>.json files")
        self._mesh: BaseMesh | None = None
        self._groups: dict | None = None
        self._targets: dict = {}
        self._dense: dict = {}
        self._specs: dict = {}
        self._modifiers: dict | None = None

    def __repr__(self) -> str:
        return f"MakeHumanSource({str(self.root)!r})"

    def rig_names(self) -> list[str]:
        d = self.root / "rigs" / "standard"
        return sorted(p.name[len("rig.") : -len(".json")] for p in d.glob("rig.*.json"))

    def base_mesh(self) -> BaseMesh:
        if self._mesh is None:
            body = self.vertex_groups().get("body")
            n_body = int(body.max()) + 1 if body is not None and body.size else N_BODY_VERTICES
            mesh = read_obj(self.root / "3dobjs" / "base.obj", n_body=n_body)
            top = max(int(g.max()) for g in self.vertex_groups().values() if g.size)
            if top >= len(mesh.points_obj):
                raise SourceError(
                    f"{self.root / '3dobjs/base.obj'}: {len(mesh.points_obj)} vertices, but "
                    f"basemesh_vertex_groups.json refers to vertex {top}"
                )
            self._mesh = mesh
        return self._mesh

    def vertex_groups(self) -> dict[str, np.ndarray]:
        if self._groups is None:
            p = self.root / "mesh_metadata" / "basemesh_vertex_groups.json"
            self._groups = _groups_from_ranges(_read_json(p), p)
        return self._groups

    def target(self, relpath: str) -> tuple[np.ndarray, np.ndarray] | None:
        """Offsets of ``targets/<relpath>`` (``.target.gz`` appended if absent); None if missing."""
        rel = relpath if relpath.endswith((".target.gz", ".target")) else relpath + ".target.gz"
        if rel not in self._targets:
            p = self.root / "targets" / rel
            if not p.is_file():
                self._targets[rel] = None
            else:
                idx, off = read_target(p)
                n = len(self.base_mesh().points_obj)
                if idx.size and int(idx.max()) >= n:
                    raise SourceError(f"{p}: vertex index {int(idx.max())} out of range, base mesh has {n} vertices")
                self._targets[rel] = (idx, off)
        return self._targets[rel]

    def modifiers(self) -> dict[str, tuple[tuple[str, ...], tuple[str, ...]]]:
        """Local modifiers of targets/target.json.

        Returns ``"<group>/<name>" -> (positive target relpaths, negative target relpaths)``;
        a left/right modifier moves both sides, and ``"<group>/l-<name>"`` /
        ``"<group>/r-<name>"`` move one side.
        """
        if self._modifiers is None:
            p = self.root / "targets" / "target.json"
            if not p.is_file():
                raise SourceError(f"{p}: file not found (local modifiers need the full MakeHuman targets)")
            raw = _read_json(p)
            mods = {}
            try:
                for group in sorted(raw):
                    for cat in raw[group].get("categories", []):
                        _add_modifier(mods, group, cat)
            except (KeyError, TypeError, AttributeError, ValueError) as e:
                raise SourceError(f"{p}: group {group!r}: malformed category ({e!r}); expected name, targets, opposites") from None
            self._modifiers = dict(sorted(mods.items()))
        return self._modifiers

    def body_points(self, macros: Macros, local: Mapping[str, float] = {}) -> np.ndarray:
        """The full mesh (body and helpers) of a MakeHuman body.

        macros : Macros ; local : modifier name (see :meth:`modifiers`) -> value in [-1, 1].
        Returns (n_vertices, 3) float64 in metres, Y-up.
        """
        pts = self.base_mesh().points_obj.copy()
        weighted = list(macro_target_weights(macros))
        if local:
            mods = self.modifiers()
            for name in sorted(local):
                v = float(local[name])
                if name not in mods:
                    raise ParameterError(f"local modifier {name!r} is unknown; see MakeHumanSource.modifiers()")
                if not (np.isfinite(v) and -1.0 <= v <= 1.0):
                    raise ParameterError(f"local modifier {name}={local[name]!r} is outside the allowed range [-1, 1]")
                pos, neg = mods[name]
                weighted += [(r, v) for r in pos] if v > 0 else [(r, -v) for r in neg] if v < 0 else []
        for rel, w in weighted:
            t = self._dense_or_sparse(rel)
            if t is None:
                continue
            if isinstance(t, np.ndarray):
                pts += w * t
            else:
                pts[t[0]] += w * t[1]
        return pts * OBJ_TO_METRES

    def _dense_or_sparse(self, rel: str):
        """A target as a dense (n_vertices, 3) array when it moves most vertices (macro
        targets move nearly all), else as (indices, offsets); None if missing."""
        if rel not in self._dense:
            t = self.target(rel)
            if t is not None:
                idx, off = t
                if len(np.unique(idx)) != len(idx):
                    dense = np.zeros_like(self.base_mesh().points_obj)
                    np.add.at(dense, idx, off)
                    t = dense
                elif 2 * len(idx) > len(self.base_mesh().points_obj):
                    dense = np.zeros_like(self.base_mesh().points_obj)
                    dense[idx] = off
                    t = dense
            self._dense[rel] = t
        return self._dense[rel]

    def rig_spec(self, name: str) -> RigSpec:
        if name not in self._specs:
            if name not in self.rig_names():
                raise SourceError(f"unknown rig {name!r} in {self.root / 'rigs/standard'}; rigs found: {', '.join(self.rig_names())}")
            p = self.root / "rigs" / "standard" / f"rig.{name}.json"
            self._specs[name] = _parse_rig(_read_json(p), name, p, self.vertex_groups())
        return self._specs[name]

    def weights(self, name: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Skin weights of rig ``name``: bone -> (vertex indices (k,) int64, weights (k,) float64)."""
        self.rig_spec(name)
        p = self.root / "rigs" / "standard" / f"weights.{name}.json"
        if not p.is_file():
            have = [r for r in self.rig_names() if (p.parent / f"weights.{r}.json").is_file()]
            raise SourceError(f"{p}: file not found; rig {name!r} has no skin weights (rigs with weights: {', '.join(have)})")
        raw = _read_json(p)
        if not isinstance(raw, dict) or not isinstance(raw.get("weights"), dict):
            raise SourceError(f"{p}: missing key 'weights' (expected an object bone -> [[vertex, weight], ...])")
        out = {}
        for bone in sorted(raw["weights"]):
            try:
                a = np.asarray(raw["weights"][bone], dtype=np.float64).reshape(-1, 2)
            except (TypeError, ValueError, OverflowError):
                raise SourceError(f"{p}: key 'weights.{bone}': expected a list of [vertex, weight] pairs") from None
            if not np.all(np.isfinite(a)) or np.any(a[:, 1] < 0) or np.any(a[:, 0] != np.round(a[:, 0])) or np.any(a[:, 0] < 0):
                raise SourceError(f"{p}: key 'weights.{bone}': vertex ids must be non-negative integers and weights finite and >= 0")
            out[bone] = (a[:, 0].astype(np.int64), a[:, 1].copy())
        return out


def _parse_placement(raw, where: str, path: Path, groups: Mapping[str, np.ndarray]) -> dict:
    if not isinstance(raw, dict) or "strategy" not in raw:
        raise SourceError(f"{path}: key '{where}.strategy' missing")
    s = raw["strategy"]
    if s not in STRATEGIES:
        raise SourceError(f"{path}: key '{where}.strategy' is {s!r}, expected one of {', '.join(STRATEGIES)}")
    need = {"CUBE": "cube_name", "MEAN": "vertex_indices", "VERTEX": "vertex_index"}[s]
    if need not in raw:
        raise SourceError(f"{path}: key '{where}.{need}' missing (needed by strategy {s})")
    if s == "CUBE" and raw[need] not in groups:
        raise SourceError(f"{path}: key '{where}.cube_name' is {raw[need]!r}, not a group of basemesh_vertex_groups.json")
    if s == "MEAN" and (not isinstance(raw[need], list) or not raw[need]):
        raise SourceError(f"{path}: key '{where}.vertex_indices' must be a non-empty list of vertex ids")
    return {"strategy": s, need: raw[need]}


def _yup_from_blender(p) -> np.ndarray:
    """(..., 3) Blender Z-up -> Y-up: (x, y, z)_blender -> (x, z, -y)."""
    p = np.asarray(p, dtype=np.float64)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def _blender_from_yup(p) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def _parse_rig(raw, name: str, path: Path, groups) -> RigSpec:
    if not isinstance(raw, dict) or not raw:
        raise SourceError(f"{path}: expected an object of bone name -> bone")
    for bone in sorted(raw):
        for key in ("parent", "head", "tail", "roll"):
            if not isinstance(raw[bone], dict) or key not in raw[bone]:
                raise SourceError(f"{path}: key '{bone}.{key}' missing")
        par = raw[bone]["parent"]
        if par and par not in raw:
            raise SourceError(f"{path}: key '{bone}.parent' names unknown bone {par!r}")
    children: dict[str, list[str]] = {}
    for bone in raw:
        children.setdefault(raw[bone]["parent"] or "", []).append(bone)
    order: list[str] = []
    stack = sorted(children.get("", []), reverse=True)
    while stack:  # depth-first, children by name, so the order is independent of the JSON's
        b = stack.pop()
        order.append(b)
        stack.extend(sorted(children.get(b, []), reverse=True))
    if len(order) != len(raw):
        cyc = sorted(set(raw) - set(order))[0]
        raise SourceError(f"{path}: key '{cyc}.parent' forms a cycle (bone never reaches a root)")
    index = {b: i for i, b in enumerate(order)}
    parents = np.array([index[raw[b]["parent"]] if raw[b]["parent"] else -1 for b in order], dtype=np.int64)
    heads = tuple(_parse_placement(raw[b]["head"], f"{b}.head", path, groups) for b in order)
    tails = tuple(_parse_placement(raw[b]["tail"], f"{b}.tail", path, groups) for b in order)
    try:
        rolls = np.array([float(raw[b]["roll"]) for b in order], dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise SourceError(f"{path}: a key '<bone>.roll' is not a number") from None

    def defaults(end):
        vals = [raw[b][end].get("default_position") for b in order]
        if any(v is None or len(v) != 3 for v in vals):
            return None
        return _yup_from_blender(vals)

    return RigSpec(name, tuple(order), parents, heads, tails, rolls, defaults("head"), defaults("tail"))


# --------------------------------------------------------------------------- placements and bones


def _place(rule: dict, points: np.ndarray, groups: Mapping[str, np.ndarray]) -> np.ndarray:
    s = rule["strategy"]
    n = len(points)
    if s == "CUBE":
        name = rule["cube_name"]
        if name not in groups:
            raise SourceError(f"vertex group {name!r} (a joint cube) not found")
        idx = groups[name]
    elif s == "MEAN":
        idx = np.asarray(rule["vertex_indices"], dtype=np.int64)
    else:
        idx = np.asarray([rule["vertex_index"]], dtype=np.int64)
    if idx.size == 0 or idx.min() < 0 or idx.max() >= n:
        raise SourceError(f"placement {rule} refers to vertices outside 0..{n - 1}")
    return points[idx].mean(axis=0)


def evaluate_placements(spec: RigSpec, points_m: np.ndarray, groups: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Bone heads and tails from the rig's placement rules.

    points_m : (n_vertices, 3) float64, the FULL mesh (body, helpers, joint cubes), metres Y-up.
    groups : group name -> vertex indices (for CUBE: centroid of the cube's vertices).
    Returns heads, tails : (m, 3) float64, metres Y-up.
    """
    points_m = np.asarray(points_m, dtype=np.float64)
    heads = np.array([_place(r, points_m, groups) for r in spec.heads])
    tails = np.array([_place(r, points_m, groups) for r in spec.tails])
    return heads, tails


def reference_joints(source: MakeHumanSource, spec: RigSpec, full_points: np.ndarray) -> np.ndarray:
    """Joint centres (bone heads) by the rig's rules. full_points : (n_vertices, 3) -> (m, 3)."""
    return evaluate_placements(spec, full_points, source.vertex_groups())[0]


def _blender_vec_roll_to_mat3(nor: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Blender's ``vec_roll_to_mat3_normalized`` (armature.cc), vectorised, in Blender's frame.

    nor : (m, 3) unit bone directions ; roll : (m,) radians.
    Returns (m, 3, 3) whose ROWS are the bone's X, Y, Z axes (Blender's columns).
    """
    x, y, z = nor[:, 0], nor[:, 1], nor[:, 2]
    theta_alt = x * x + z * z
    # Blender computes theta = 1 + y in float32 and, near -Y, falls back to a series or
    # to a fixed frame below thresholds (6.1e-3, 2.5e-4) that leave Y up to 2.5e-4 off
    # the bone. In float64 the exact identity 1 + y = (x^2 + z^2) / (1 - y) for y < 0
    # keeps full precision, so only the exact singularity needs the fixed frame.
    regular = (y >= 0) | (theta_alt > 0.0)
    theta = np.where(y >= 0, 1.0 + y, theta_alt / (1.0 - np.minimum(y, 0.0)))
    theta = np.where(regular, theta, 1.0)
    b = np.zeros((len(nor), 3, 3))
    b[:, 0] = np.stack([1 - x * x / theta, -x, -x * z / theta], axis=1)
    b[:, 1] = nor
    b[:, 2] = np.stack([-x * z / theta, -z, 1 - z * z / theta], axis=1)
    b[~regular] = np.diag([-1.0, -1.0, 1.0])  # Blender: symmetry about Z at the singularity
    # Rodrigues rotation about nor by roll, applied to each axis (row).
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    out = np.empty_like(b)
    for k in range(3):
        v = b[:, k]
        out[:, k] = v * c + np.cross(nor, v) * s + nor * np.sum(nor * v, axis=1, keepdims=True) * (1 - c)
    return out


def bone_matrices(heads: np.ndarray, tails: np.ndarray, rolls: np.ndarray) -> np.ndarray:
    """Skeleton-space bone matrices as Blender builds them, in Y-up row-vector form.

    heads, tails : (m, 3) float64 metres Y-up ; rolls : (m,) float64 radians.
    Returns (m, 4, 4) float64: rows 0..2 the bone's X, Y, Z axes (Y = head->tail), row 3 the head.
    """
    heads = np.asarray(heads, dtype=np.float64)
    d = _blender_from_yup(np.asarray(tails, dtype=np.float64) - heads)
    length = np.linalg.norm(d, axis=1)
    if np.any(length <= 0.0):
        j = int(np.argmin(length))
        raise SourceError(f"bone {j} has zero length (head equals tail at {heads[j].tolist()})")
    axes_b = _blender_vec_roll_to_mat3(d / length[:, None], np.asarray(rolls, dtype=np.float64))
    m = np.zeros((len(heads), 4, 4))
    m[:, :3, :3] = _yup_from_blender(axes_b)
    m[:, 3, :3] = heads
    m[:, 3, 3] = 1.0
    return m


# --------------------------------------------------------------------------- weights and template


def prune_weights(
    vertices: np.ndarray, joints: np.ndarray, weights: np.ndarray, n_vertices: int, max_influences: int
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Keep the ``max_influences`` largest weights per vertex and renormalise.

    vertices, joints : (k,) int ; weights : (k,) float64, one entry per (vertex, joint).
    Ties keep the lower joint index. Returns joint_indices (n_vertices, N) int32,
    joint_weights (n_vertices, N) float64 (rows sum to 1, or 0 for unweighted vertices;
    padding is index 0 weight 0), dropped share of the total weight, and the
    unweighted mask (n_vertices,) bool.
    """
    keep = weights > 0
    vertices, joints, weights = vertices[keep], joints[keep], weights[keep]
    order = np.lexsort((joints, -weights, vertices))
    v, j, w = vertices[order], joints[order], weights[order]
    start = np.searchsorted(v, np.arange(n_vertices))
    rank = np.arange(len(v)) - start[v]
    kept = rank < max_influences
    idx = np.zeros((n_vertices, max_influences), dtype=np.int32)
    wts = np.zeros((n_vertices, max_influences), dtype=np.float64)
    idx[v[kept], rank[kept]] = j[kept]
    wts[v[kept], rank[kept]] = w[kept]
    total = float(w.sum())
    dropped = float(w[~kept].sum()) / total if total > 0 else 0.0
    sums = wts.sum(axis=1)
    unweighted = sums <= 0
    wts[~unweighted] /= sums[~unweighted, None]
    return idx, wts, dropped, unweighted


def default_human_points(source: MakeHumanSource) -> np.ndarray:
    """(n_vertices, 3) float64 metres Y-up: MakeHuman's default human, helpers included."""
    return source.body_points(Macros())


def build_template(source: MakeHumanSource, rig: str = "game_engine", max_influences: int = 4) -> tuple[Template, ImportReport]:
    """The skinned template: the default human's skin, the rig's bones, pruned weights."""
    if isinstance(max_influences, bool) or not isinstance(max_influences, (int, np.integer)) or max_influences < 1:
        raise ParameterError(f"max_influences={max_influences!r}, expected an integer >= 1")
    spec = source.rig_spec(rig)
    mesh = source.base_mesh()
    full = default_human_points(source)
    heads, tails = evaluate_placements(spec, full, source.vertex_groups())
    bind = bone_matrices(heads, tails, spec.rolls)
    rest = local_from_world(bind, spec.parents)

    index = {b: i for i, b in enumerate(spec.bone_names)}
    wpath = source.root / "rigs" / "standard" / f"weights.{rig}.json"
    vs, js, ws = [], [], []
    for bone, (v, w) in source.weights(rig).items():
        if bone not in index:
            raise SourceError(f"{wpath}: key 'weights.{bone}' names no bone of rig {rig!r}")
        body = v < mesh.n_body
        vs.append(v[body])
        ws.append(w[body])
        js.append(np.full(int(body.sum()), index[bone], dtype=np.int64))
    v, j, w = (np.concatenate(a) if a else np.zeros(0) for a in (vs, js, ws))
    pair = v.astype(np.int64) * len(index) + j.astype(np.int64)
    if len(np.unique(pair)) != len(pair):
        raise SourceError(f"{wpath}: a vertex is listed twice for the same bone")
    idx, wts, dropped, unweighted = prune_weights(v.astype(np.int64), j.astype(np.int64), w, mesh.n_body, int(max_influences))

    warnings = []
    points = full[: mesh.n_body]
    n_unweighted = int(unweighted.sum())
    if n_unweighted:
        carriers = np.unique(j)
        if carriers.size == 0:
            raise SourceError(f"{wpath}: no bone carries weight on the body vertices")
        d = np.linalg.norm(points[unweighted][:, None, :] - heads[carriers][None], axis=2)
        idx[unweighted] = 0
        idx[unweighted, 0] = carriers[np.argmin(d, axis=1)]
        wts[unweighted] = 0.0
        wts[unweighted, 0] = 1.0
        warnings.append(f"{n_unweighted} body vertices had no skin weight; each was bound to the nearest weighted joint")

    rig_obj = Rig(spec.joint_paths, spec.parents, bind, rest)
    info = {
        "rig": rig,
        "source": "MakeHuman/MPFB2 assets",
        "n_vertices": int(mesh.n_body),
        "credit": "CC0 1.0, MakeHuman community",
        "macros": Macros().as_dict(),
        "max_influences": int(max_influences),
    }
    template = Template(
        points=points,
        face_vertex_counts=mesh.face_vertex_counts,
        face_vertex_indices=mesh.face_vertex_indices,
        uvs=mesh.uvs,
        rig=rig_obj,
        joint_indices=idx,
        joint_weights=wts,
        geom_bind_transform=np.eye(4),
        name="Template",
        info=info,
        joint_regressor=None,
    )
    report = ImportReport(rig, int(mesh.n_body), len(spec.bone_names), dropped, n_unweighted, tuple(warnings))
    return template, report
