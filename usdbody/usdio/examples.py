"""Correspondence sets: many example bodies sharing the template's topology, in one USD file.

Prim tree::

    /Examples                      Xform (defaultPrim, kind assembly); usdbody:referenceJointNames
        /_Topology                 class Mesh: faceVertexCounts, faceVertexIndices, subdivisionScheme
        /female_000                Mesh, inherits </Examples/_Topology>: points, extent,
                                   usdbody:sex, usdbody:name, usdbody:provenance (JSON),
                                   usdbody:referenceJoints (optional)
        ...

Any USD reader composes complete meshes; the topology is stored once.
"""

from __future__ import annotations

import json
import re

import numpy as np
from pxr import Kind, Sdf, Usd, UsdGeom, Vt

from ..errors import TopologyError, UsdFormatError, ParameterError
from ..types import SEXES, BodySet, Template
from . import stage as stage_io
from .skel import SUBDIVISION_SCHEME

ROOT = "Examples"
TOPOLOGY = "_Topology"


def identifier(name: str) -> str:
    """A valid USD prim name for ``name`` (invalid characters become ``_``)."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", str(name))
    if not ident or ident[0].isdigit():
        ident = "_" + ident
    return ident


def _check_bodies(bodies: BodySet, where: str) -> None:
    seen = {}
    for i, n in enumerate(bodies.names):
        ident = identifier(n)
        if ident in seen:
            raise ParameterError(f"{where}: body names {seen[ident]!r} and {n!r} are not unique (as prim names)")
        seen[ident] = n
    for n, s in zip(bodies.names, bodies.sexes):
        if s not in SEXES:
            raise ParameterError(f"{where}: body {n!r} has sex {s!r}, expected one of {', '.join(SEXES)}")
    bad = ~np.isfinite(bodies.points).all(axis=(1, 2))
    if bad.any():
        raise ParameterError(f"{where}: body {bodies.names[int(np.argmax(bad))]!r} has non-finite points")


def author_examples(stage: Usd.Stage, template: Template, bodies: BodySet, joint_names=None) -> Usd.Prim:
    """Author a correspondence set under ``/Examples``."""
    _check_bodies(bodies, "examples")
    if bodies.points.shape[1] != template.n_vertices:
        raise TopologyError(f"examples: bodies have {bodies.points.shape[1]} vertices, the template has "
                            f"{template.n_vertices}")
    root = UsdGeom.Xform.Define(stage, f"/{ROOT}")
    Usd.ModelAPI(root.GetPrim()).SetKind(Kind.Tokens.assembly)
    stage.SetDefaultPrim(root.GetPrim())
    topo = stage.CreateClassPrim(root.GetPath().AppendChild(TOPOLOGY))
    topo.SetTypeName("Mesh")
    mesh = UsdGeom.Mesh(topo)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(template.face_vertex_counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(template.face_vertex_indices))
    mesh.CreateSubdivisionSchemeAttr(SUBDIVISION_SCHEME)
    root.GetPrim().CreateAttribute("usdbody:nVertices", Sdf.ValueTypeNames.Int, custom=True,
                                   variability=Sdf.VariabilityUniform).Set(template.n_vertices)
    if bodies.reference_joints is not None:
        names = list(joint_names if joint_names is not None else template.rig.joint_names)
        root.GetPrim().CreateAttribute("usdbody:referenceJointNames", Sdf.ValueTypeNames.TokenArray, custom=True,
                                       variability=Sdf.VariabilityUniform).Set(Vt.TokenArray(names))
    for i, name in enumerate(bodies.names):
        body = UsdGeom.Mesh.Define(stage, root.GetPath().AppendChild(identifier(name)))
        body.GetPrim().GetInherits().AddInherit(topo.GetPath())
        pts = np.ascontiguousarray(bodies.points[i], dtype=np.float32)
        body.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
        body.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([pts.min(0), pts.max(0)])))
        prim = body.GetPrim()
        prim.CreateAttribute("usdbody:name", Sdf.ValueTypeNames.String, custom=True,
                             variability=Sdf.VariabilityUniform).Set(str(name))
        prim.CreateAttribute("usdbody:sex", Sdf.ValueTypeNames.Token, custom=True,
                             variability=Sdf.VariabilityUniform).Set(bodies.sexes[i])
        prov = dict(bodies.provenance[i]) if bodies.provenance else {}
        if prov:
            prim.CreateAttribute("usdbody:provenance", Sdf.ValueTypeNames.String, custom=True,
                                 variability=Sdf.VariabilityUniform).Set(json.dumps(prov, sort_keys=True,
                                                                                    default=_json_default))
        if bodies.reference_joints is not None:
            prim.CreateAttribute("usdbody:referenceJoints", Sdf.ValueTypeNames.Double3Array, custom=True,
                                 variability=Sdf.VariabilityUniform).Set(
                Vt.Vec3dArray.FromNumpy(np.ascontiguousarray(bodies.reference_joints[i], dtype=np.float64)))
    return root.GetPrim()


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if hasattr(o, "items"):
        return dict(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def write_examples(template: Template, bodies: BodySet, path, joint_names=None):
    """Write a correspondence set atomically."""
    path = stage_io.check_output_path(path)
    stage = stage_io.new_stage()
    author_examples(stage, template, bodies, joint_names)
    return stage_io.save_stage(stage, path)


def _example_prims(stage: Usd.Stage, where: str) -> list:
    root = stage.GetDefaultPrim()
    if not root:
        raise UsdFormatError(f"{where}: no defaultPrim (expected a correspondence set with /{ROOT})")
    prims = [p for p in root.GetChildren() if p.IsA(UsdGeom.Mesh)]
    if not prims:
        raise UsdFormatError(f"{where}: {root.GetPath()} holds no body meshes")
    return prims


def _face_difference(counts, indices, template) -> str:
    """Where two face lists first differ, in words."""
    if len(counts) != len(template.face_vertex_counts):
        return f"{len(counts)} faces, the template has {len(template.face_vertex_counts)}"
    starts = np.concatenate([[0], np.cumsum(template.face_vertex_counts)])
    bad = np.flatnonzero(counts != template.face_vertex_counts)
    if bad.size:
        return f"face {int(bad[0])} has {int(counts[bad[0]])} corners, the template's has {int(template.face_vertex_counts[bad[0]])}"
    diff = np.flatnonzero(indices != template.face_vertex_indices)
    f = int(np.searchsorted(starts, diff[0], side="right") - 1)
    return (f"face {f} is {indices[starts[f]:starts[f + 1]].tolist()}, the template's is "
            f"{template.face_vertex_indices[starts[f]:starts[f + 1]].tolist()}")


def is_example_set(stage: Usd.Stage) -> bool:
    root = stage.GetDefaultPrim()
    return bool(root) and root.GetAttribute("usdbody:nVertices").IsValid()


def read_examples(path, template: Template | None = None, names=None) -> BodySet:
    """Read a correspondence set into metres, Y-up.

    template : when given, every body must have its vertex count and faces.
    names : optional subset of body names to read, in that order.
    """
    stage = stage_io.open_stage(path)
    return examples_from_stage(stage, template, names)


def examples_from_stage(stage: Usd.Stage, template: Template | None = None, names=None) -> BodySet:
    where = stage.GetRootLayer().identifier
    prims = _example_prims(stage, where)
    by_name = {}
    for p in prims:
        a = p.GetAttribute("usdbody:name")
        name = str(a.Get()) if a and a.HasAuthoredValue() else p.GetName()
        if name in by_name:
            raise UsdFormatError(f"{where}: bodies {by_name[name].GetPath()} and {p.GetPath()} are both named {name!r}")
        by_name[name] = p
    if names is not None:
        missing = [n for n in names if n not in by_name]
        if missing:
            raise UsdFormatError(f"{where}: no body named {missing[0]!r} (bodies: {', '.join(sorted(by_name)[:8])}"
                                 f"{', ...' if len(by_name) > 8 else ''})")
        chosen = [(n, by_name[n]) for n in names]
    else:
        chosen = list(by_name.items())
    root = stage.GetDefaultPrim()
    jn = root.GetAttribute("usdbody:referenceJointNames")
    has_joints = bool(jn and jn.HasAuthoredValue())
    out_names, sexes, prov, joints = [], [], [], []
    points = None  # (bodies, n, 3), filled in place: a set of 1,000 bodies is 320 MB
    first_topology = None
    for i, (name, p) in enumerate(chosen):
        mesh = UsdGeom.Mesh(p)
        pts = mesh.GetPointsAttr().Get()
        if pts is None:
            raise UsdFormatError(f"{where}: body {name!r} ({p.GetPath()}) has no points")
        pts = np.asarray(pts, dtype=np.float64)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int32)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int32)
        if template is not None:
            if len(pts) != template.n_vertices:
                raise TopologyError(f"{where}: body {name!r} has {len(pts)} vertices, the template has "
                                    f"{template.n_vertices}")
            if not (np.array_equal(counts, template.face_vertex_counts)
                    and np.array_equal(indices, template.face_vertex_indices)):
                raise TopologyError(f"{where}: body {name!r} has faces that differ from the template's "
                                    f"({_face_difference(counts, indices, template)})")
        elif first_topology is None:
            first_topology = (len(pts), counts, indices)
        elif len(pts) != first_topology[0] or not np.array_equal(indices, first_topology[2]):
            raise TopologyError(f"{where}: body {name!r} has a different topology from {out_names[0]!r}")
        if not np.isfinite(pts).all():
            raise UsdFormatError(f"{where}: body {name!r} has non-finite points")
        sex_attr = p.GetAttribute("usdbody:sex")
        sex = str(sex_attr.Get()) if sex_attr and sex_attr.HasAuthoredValue() else ""
        if sex not in SEXES:
            raise UsdFormatError(f"{where}: body {name!r} has sex {sex!r}, expected one of {', '.join(SEXES)}")
        pa = p.GetAttribute("usdbody:provenance")
        try:
            prov.append(json.loads(pa.Get()) if pa and pa.HasAuthoredValue() else {})
        except (ValueError, TypeError) as exc:
            raise UsdFormatError(f"{where}: body {name!r} has usdbody:provenance that is not JSON ({exc})") from None
        out_names.append(name)
        sexes.append(sex)
        # A body is where its transforms put it (a DCC may add some), then metres Y-up.
        frame = stage_io.check_affine(stage_io.local_to_internal(stage, p, f"{where}:{p.GetPath()}"),
                                      f"{where}:{p.GetPath()}", "world transform")
        if points is None:
            points = np.empty((len(chosen),) + pts.shape)
        points[i] = stage_io.transform_points(pts, frame)
        if has_joints:
            ja = p.GetAttribute("usdbody:referenceJoints")
            joints.append(stage_io.transform_points(np.asarray(ja.Get(), dtype=np.float64), frame)
                          if ja and ja.HasAuthoredValue() else None)
    if len(set(out_names)) != len(out_names):
        raise UsdFormatError(f"{where}: body names are not unique")
    ref = None
    if has_joints and all(j is not None for j in joints):
        ref = np.stack(joints)
    if points is None:
        points = np.zeros((0, 0, 3))
    points.setflags(write=False)  # the BodySet keeps this array instead of copying it
    return BodySet(names=tuple(out_names), sexes=tuple(sexes), points=points, provenance=tuple(prov),
                   reference_joints=ref)


def topology_from_stage(stage: Usd.Stage) -> tuple:
    """(face_vertex_counts, face_vertex_indices) of the set's shared topology."""
    root = stage.GetDefaultPrim()
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(root.GetPath().AppendChild(TOPOLOGY)))
    if not mesh:
        mesh = UsdGeom.Mesh(_example_prims(stage, stage.GetRootLayer().identifier)[0])
    return (np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int32),
            np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int32))


def reference_joint_names(path) -> tuple:
    stage = stage_io.open_stage(path)
    a = stage.GetDefaultPrim().GetAttribute("usdbody:referenceJointNames")
    return tuple(a.Get()) if a and a.HasAuthoredValue() else ()
