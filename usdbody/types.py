"""Frozen dataclasses of numpy arrays that carry data between the pipeline stages.

Conventions used everywhere in usdbody:

* lengths are metres, the up axis is +Y;
* 4x4 matrices follow USD's row-vector convention: a point ``p`` (a row) maps to
  ``p @ M[:3, :3] + M[3, :3]``, and ``world[j] = local[j] @ world[parent[j]]``;
* joints are ordered so that every parent precedes its children.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Mapping

import numpy as np

SEXES = ("female", "male")


def joint_identifier(name: str) -> str:
    """A bone name as a UsdSkel joint-path element: characters other than letters, digits and _
    become _ (MakeHuman's ``pelvis.L`` becomes ``pelvis_L``), and a leading digit gets a _ prefix."""
    import re

    ident = re.sub(r"[^A-Za-z0-9_]", "_", str(name))
    return ident if ident and not ident[0].isdigit() else "_" + ident


def is_frozen(a) -> bool:
    """True for a read-only array that owns its data: nobody can write it, so caches may key on it
    (and Template fields may share it)."""
    return isinstance(a, np.ndarray) and not a.flags.writeable and a.flags.owndata


class FrozenCache:
    """Values built from read-only arrays (see :func:`is_frozen`), kept per identity of those arrays.

    Nobody can write a frozen array, so what was built from it stays right while the array lives;
    each entry keeps its arrays alive, so their ids stay theirs. Arrays that are not frozen (or
    None among them is fine) are built from afresh every time. At most ``limit`` entries.
    """

    def __init__(self, limit: int):
        self.limit, self._store = limit, {}

    def get(self, arrays: tuple, build, extra: tuple = ()):
        """``build()``'s value for ``arrays`` (and the hashable ``extra``), cached when all are frozen."""
        if not all(a is None or is_frozen(a) for a in arrays):
            return build()
        key = tuple(id(a) for a in arrays) + tuple(extra)
        hit = self._store.get(key)
        if hit is not None and all(x is y for x, y in zip(hit[0], arrays)):
            return hit[1]
        if len(self._store) > self.limit:
            self._store.clear()
        value = build()
        self._store[key] = (arrays, value)
        return value


def _frozen(a, dtype):
    """``a`` as a read-only array of ``dtype`` that nobody else can write: shared when it is one
    already (a read-only array owning its data), else a copy. Sharing keeps a 1,000-body set from
    being copied again, and a Template.replace from copying every array it keeps.

    The result's dtype is numpy's own instance. An unpickled array (a Dask worker's) carries an
    equal but distinct dtype object, which np.array(..., copy=True) keeps; numpy then answers
    np.asarray(x, dtype) with a new view every time, and every cache keyed on a frozen array
    (skinning matrices, UV rows) misses.
    """
    want = np.dtype(dtype)
    if is_frozen(a) and a.dtype is want:
        return a
    arr = np.array(a, dtype=want, copy=True)
    if arr.dtype is not want:
        arr = arr.astype(want)
    arr.setflags(write=False)
    return arr


def _info(d):
    return MappingProxyType(dict(d or {}))


def _plain(v):
    if isinstance(v, MappingProxyType):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, tuple):
        return tuple(_plain(x) for x in v)
    return v


def reduce_through_init(obj):
    """``__reduce__`` of a frozen dataclass: unpickled through its constructor.

    The arrays then come back read-only and owning their data, as the constructor makes them, so
    the caches keyed on frozen arrays (skinning matrices, checked topologies, measuring bands)
    also hit on a Dask worker that received the object; plain unpickling gives writeable arrays,
    which those caches must not trust. Mapping proxies, which pickle cannot carry, travel as dicts.
    """
    return type(obj), tuple(_plain(getattr(obj, f.name)) for f in fields(obj) if f.init)


@dataclass(frozen=True, eq=False)
class Rig:
    """A skeleton.

    joint_paths : tuple of str, (n_joints,)
        UsdSkel joint paths, e.g. ``"Root/pelvis/spine_01"``; leaf names are unique.
    parents : (n_joints,) int64
        index of each joint's parent, -1 for the root; parents precede children.
    bind_transforms : (n_joints, 4, 4) float64
        skeleton-space (world) joint matrices in the dress pose.
    rest_transforms : (n_joints, 4, 4) float64
        parent-local joint matrices of the same pose.
    """

    joint_paths: tuple
    parents: np.ndarray
    bind_transforms: np.ndarray
    rest_transforms: np.ndarray

    __reduce__ = reduce_through_init

    def __post_init__(self):
        object.__setattr__(self, "joint_paths", tuple(str(p) for p in self.joint_paths))
        object.__setattr__(self, "parents", _frozen(self.parents, np.int64))
        object.__setattr__(self, "bind_transforms", _frozen(self.bind_transforms, np.float64))
        object.__setattr__(self, "rest_transforms", _frozen(self.rest_transforms, np.float64))

    @property
    def n_joints(self) -> int:
        return len(self.joint_paths)

    @property
    def joint_names(self) -> tuple:
        """Leaf names of the joint paths (what Blender names bones and vertex groups)."""
        return tuple(p.rsplit("/", 1)[-1] for p in self.joint_paths)

    @property
    def bind_positions(self) -> np.ndarray:
        """(n_joints, 3) float64 joint centres in skeleton space."""
        return self.bind_transforms[:, 3, :3]


@dataclass(frozen=True, eq=False)
class JointRegressor:
    """A sparse affine map from surface vertices to joint centres.

    ``joints[j] = sum_k weights[j, k] * points[indices[j, k]]`` with each row of
    ``weights`` summing to 1, so the map commutes with translation.

    indices : (n_joints, n_support) int32
    weights : (n_joints, n_support) float64
    """

    indices: np.ndarray
    weights: np.ndarray

    __reduce__ = reduce_through_init

    def __post_init__(self):
        object.__setattr__(self, "indices", _frozen(self.indices, np.int32))
        object.__setattr__(self, "weights", _frozen(self.weights, np.float64))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """points : (..., n_vertices, 3) -> joints : (..., n_joints, 3)"""
        gathered = points[..., self.indices, :]  # (..., j, k, 3)
        return np.einsum("...jkc,jk->...jc", gathered, self.weights)


@dataclass(frozen=True, eq=False)
class Template:
    """A skinned body: skin mesh, skeleton and linear-blend skin weights.

    points : (n_vertices, 3) float64
        rest (dress-pose) shape.
    face_vertex_counts : (n_faces,) int32
    face_vertex_indices : (n_face_corners,) int32
    uvs : (n_face_corners, 2) float32 or None
        face-varying texture coordinates (``primvars:st``).
    rig : Rig
    joint_indices : (n_vertices, n_influences) int32
    joint_weights : (n_vertices, n_influences) float64
        rows sum to 1.
    geom_bind_transform : (4, 4) float64
    name : str
        the SkelRoot prim name.
    info : mapping
        provenance (rig name, source, credit) kept as customData.
    joint_regressor : JointRegressor or None
    """

    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    uvs: np.ndarray | None
    rig: Rig
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    geom_bind_transform: np.ndarray = field(default_factory=lambda: np.eye(4))
    name: str = "Template"
    info: Mapping = field(default_factory=dict)
    joint_regressor: JointRegressor | None = None

    __reduce__ = reduce_through_init

    def __post_init__(self):
        object.__setattr__(self, "points", _frozen(self.points, np.float64))
        object.__setattr__(self, "face_vertex_counts", _frozen(self.face_vertex_counts, np.int32))
        object.__setattr__(self, "face_vertex_indices", _frozen(self.face_vertex_indices, np.int32))
        if self.uvs is not None:
            object.__setattr__(self, "uvs", _frozen(self.uvs, np.float32))
        object.__setattr__(self, "joint_indices", _frozen(self.joint_indices, np.int32))
        object.__setattr__(self, "joint_weights", _frozen(self.joint_weights, np.float64))
        object.__setattr__(self, "geom_bind_transform", _frozen(self.geom_bind_transform, np.float64))
        object.__setattr__(self, "info", _info(self.info))

    @property
    def n_vertices(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_joints(self) -> int:
        return self.rig.n_joints

    def replace(self, **changes) -> "Template":
        """A copy with some fields changed (dataclasses.replace)."""
        import dataclasses

        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, eq=False)
class BodySet:
    """Example bodies in correspondence with a template.

    names : tuple of str, (n_bodies,)
        unique, valid USD identifiers.
    sexes : tuple of str, (n_bodies,)
        each ``"female"`` or ``"male"``.
    points : (n_bodies, n_vertices, 3) float64
    provenance : tuple of mappings, (n_bodies,)
        free-form, e.g. source file or generator parameters.
    reference_joints : (n_bodies, n_joints, 3) float64 or None
        joint centres known independently of the skin (e.g. MakeHuman's rig rules).
    """

    names: tuple
    sexes: tuple
    points: np.ndarray
    provenance: tuple = ()
    reference_joints: np.ndarray | None = None

    __reduce__ = reduce_through_init

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "sexes", tuple(str(s) for s in self.sexes))
        object.__setattr__(self, "points", _frozen(self.points, np.float64))
        prov = tuple(_info(p) for p in self.provenance) or tuple(_info({}) for _ in self.names)
        object.__setattr__(self, "provenance", prov)
        if self.reference_joints is not None:
            object.__setattr__(self, "reference_joints", _frozen(self.reference_joints, np.float64))

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)


@dataclass(frozen=True, eq=False)
class BodyVectors:
    """Body vectors B = (J, D) of one or more bodies (leading axis optional).

    translations : (..., n_joints, 3) float64
        T_j, world-space joint translation.
    scales : (..., n_joints, 3) float64
        s_j, scale along the joint's own bind axes.
    displacements : (..., n_vertices, 3) float64
        D, per-vertex remainder after skinning with J.
    """

    translations: np.ndarray
    scales: np.ndarray
    displacements: np.ndarray

    __reduce__ = reduce_through_init

    def __post_init__(self):
        object.__setattr__(self, "translations", _frozen(self.translations, np.float64))
        object.__setattr__(self, "scales", _frozen(self.scales, np.float64))
        object.__setattr__(self, "displacements", _frozen(self.displacements, np.float64))


def topology_checksum(template: "Template") -> str:
    """SHA-256 of what bodies in correspondence share: faces and joint hierarchy."""
    import hashlib

    h = hashlib.sha256()
    h.update(np.int64(template.n_vertices).tobytes())
    h.update(np.ascontiguousarray(template.face_vertex_counts, dtype="<i4").tobytes())
    h.update(np.ascontiguousarray(template.face_vertex_indices, dtype="<i4").tobytes())
    h.update("\n".join(template.rig.joint_paths).encode())
    return h.hexdigest()


def template_checksum(template: "Template") -> str:
    """SHA-256 of a template's topology, skeleton (bind transforms) and skin weights."""
    import hashlib

    h = hashlib.sha256(topology_checksum(template).encode())
    h.update(np.ascontiguousarray(template.rig.bind_transforms, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(template.joint_indices, dtype="<i4").tobytes())
    h.update(np.ascontiguousarray(np.float32(template.joint_weights), dtype="<f4").tobytes())
    return h.hexdigest()
