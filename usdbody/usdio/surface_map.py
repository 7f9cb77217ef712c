"""Adopted templates on disk: the template plus its surface maps to and from its reference's topology.

On the SkelRoot (uniform custom attributes; k = 3 barycentric corners):

    usdbody:surfaceMap:referenceTopology     string   topology checksum of the reference template
    usdbody:surfaceMap:referenceVertices     int      the reference's vertex count
    usdbody:surfaceMap:fromReference:indices int[]    (n_rig * k) reference vertex ids, row-major
    usdbody:surfaceMap:fromReference:weights double[] (n_rig * k) barycentric weights
    usdbody:surfaceMap:toReference:indices   int[]    (n_ref * k) rig vertex ids
    usdbody:surfaceMap:toReference:weights   double[] (n_ref * k)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Vt

from ..adopt.surface import SurfaceMap
from ..errors import UsdFormatError
from . import skel as skel_io
from . import stage as stage_io

PREFIX = "usdbody:surfaceMap:"

__all__ = ["StoredMaps", "write_adopted", "read_surface_maps"]


@dataclass(frozen=True, eq=False)
class StoredMaps:
    """from_reference : SurfaceMap (reference -> template); to_reference : SurfaceMap (template -> reference)."""

    from_reference: SurfaceMap
    to_reference: SurfaceMap
    reference_topology: str


def _attr(prim, name, tp, value):
    prim.CreateAttribute(PREFIX + name, tp, custom=True, variability=Sdf.VariabilityUniform).Set(value)


def write_adopted(adopted, path):
    """Write an adopt.Adopted (template and maps) atomically."""
    path = stage_io.check_output_path(path)
    stage = stage_io.new_stage()
    prim = skel_io.author_template(stage, adopted.template)
    _attr(prim, "referenceTopology", Sdf.ValueTypeNames.String, adopted.reference_topology)
    _attr(prim, "referenceVertices", Sdf.ValueTypeNames.Int, int(adopted.to_reference.target_vertices))
    for key, m in (("fromReference", adopted.from_reference), ("toReference", adopted.to_reference)):
        _attr(prim, f"{key}:indices", Sdf.ValueTypeNames.IntArray,
              Vt.IntArray.FromNumpy(np.ascontiguousarray(m.indices.ravel(), dtype=np.int32)))
        _attr(prim, f"{key}:weights", Sdf.ValueTypeNames.DoubleArray,
              Vt.DoubleArray.FromNumpy(np.ascontiguousarray(m.weights.ravel(), dtype=np.float64)))
    return stage_io.save_stage(stage, path)


def read_surface_maps(path, prim_path: str | None = None) -> StoredMaps | None:
    """The surface maps stored on an adopted template, or None when it has none."""
    stage = stage_io.open_stage(path)
    prim = skel_io.find_skel_root(stage, prim_path)
    topo = prim.GetAttribute(PREFIX + "referenceTopology")
    if not (topo and topo.HasAuthoredValue()):
        return None
    where = f"{path}:{prim.GetPath()}"
    n_ref = prim.GetAttribute(PREFIX + "referenceVertices").Get()
    mesh_points = skel_io.template_from_prim(stage, prim).n_vertices
    maps = {}
    for key, src, n_rows in (("fromReference", n_ref, mesh_points), ("toReference", mesh_points, n_ref)):
        ia, wa = prim.GetAttribute(PREFIX + f"{key}:indices"), prim.GetAttribute(PREFIX + f"{key}:weights")
        if not (ia and wa and ia.HasAuthoredValue() and wa.HasAuthoredValue()) or n_ref is None:
            raise UsdFormatError(f"{where}: its surface map {key} is incomplete")
        idx, w = np.asarray(ia.Get(), np.int64), np.asarray(wa.Get(), np.float64)
        if idx.size != 3 * int(n_rows) or w.size != idx.size:
            raise UsdFormatError(f"{where}: surface map {key} has {idx.size} entries, expected 3 x {n_rows}")
        try:
            maps[key] = SurfaceMap(idx.reshape(-1, 3), w.reshape(-1, 3), int(src))
        except Exception as exc:  # TopologyError with the reason
            raise UsdFormatError(f"{where}: surface map {key}: {exc}") from None
    return StoredMaps(maps["fromReference"], maps["toReference"], str(topo.Get()))


def adopted_joint_names(path, prim_path: str | None = None) -> dict | None:
    """{reference joint: rig joint} recorded on an adopted template or on a body rigged or modified
    from one (customData usdbody.joint_matches), or None. Lets motions made for the reference's
    skeleton (the bundled walk: MakeHuman's joint names) drive the rig's."""
    stage = stage_io.open_stage(path)
    try:
        prim = skel_io.find_skel_root(stage, prim_path)
    except UsdFormatError:
        return None
    matches = dict((prim.GetCustomDataByKey("usdbody") or {}).get("joint_matches") or {})
    return {str(v): str(k) for k, v in matches.items()} or None
