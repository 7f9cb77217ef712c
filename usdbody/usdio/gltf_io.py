"""What a glTF export takes from a USD asset: one variant's body, its blend shapes and its bound clip.

The body is read as every usdbody reader reads it (metres, Y up, skeleton space carried to the
world by the Skeleton's and its ancestors' transforms); blend shapes and the clip are read through
UsdSkel on the stage composed with the chosen variant (selected in the session layer, so the file is
never edited) and carried into the same frame. The glb itself is written by :mod:`usdbody.gltf`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd, UsdSkel

from ..errors import UsdFormatError
from ..types import Template
from . import skel as skel_io
from . import stage as stage_io
from .bodies import DEFAULT_VARIANT_SET, variant_names

REST_TOLERANCE = 1e-6  # metres / matrix entries: UsdSkel's rest vs usdbody's reading of it


@dataclass
class GltfSource:
    """body : the variant's Template ; blend_shapes : name -> (n_vertices, 3) metres ;
    local : (T, n_joints, 4, 4) metres or None ; times : (T,) time codes ; seconds : (T,)."""

    body: Template
    variant: str
    blend_shapes: dict
    local: np.ndarray | None
    times: np.ndarray | None
    seconds: np.ndarray | None


def _blend_shapes(stage, mesh_prim, n: int, linear: np.ndarray, where: str) -> dict:
    """name -> (n, 3) offsets in usdbody's frame. linear : (3, 3) row-vector map of the reader's
    points (geomBindTransform, then the Skeleton's world transform, units and up axis)."""
    binding = UsdSkel.BindingAPI(mesh_prim)
    names = binding.GetBlendShapesAttr().Get() if binding.GetBlendShapesAttr() else None
    targets = binding.GetBlendShapeTargetsRel().GetForwardedTargets() if binding.GetBlendShapeTargetsRel() else []
    if not names:
        return {}
    if len(names) != len(targets):
        raise UsdFormatError(f"{where}: {mesh_prim.GetPath()} names {len(names)} blend shapes but targets "
                             f"{len(targets)}")
    out = {}
    for name, path in zip(names, targets):
        bs = UsdSkel.BlendShape(stage.GetPrimAtPath(path))
        offsets = bs.GetOffsetsAttr().Get() if bs else None
        if offsets is None:
            raise UsdFormatError(f"{where}: blend shape {path} has no offsets")
        dense = np.zeros((n, 3))
        idx = bs.GetPointIndicesAttr().Get()
        rows = np.array(idx, dtype=np.int64) if idx is not None and len(idx) else np.arange(n)
        dense[rows] = np.array(offsets, dtype=np.float64)
        out[str(name)] = dense @ linear  # offsets are vectors: no translation
    return out


def _clip(stage, root, skel_prim, frame: np.ndarray, body: Template, where: str) -> tuple:
    """(local (T, J, 4, 4) metres, times (T,)) of the skeleton's bound animation, in usdbody's frame
    (the same map the body's rig went through)."""
    cache = UsdSkel.Cache()  # fresh: a cache keeps stale data across variant switches
    cache.Populate(UsdSkel.Root(root), Usd.PrimDefaultPredicate)
    query = cache.GetSkelQuery(UsdSkel.Skeleton(skel_prim))
    anim = query.GetAnimQuery() if query else None
    times = list(anim.GetJointTransformTimeSamples()) if anim else []
    if not times:
        raise UsdFormatError(f"{where}: {root.GetPath()} has no joint animation bound to its skeleton "
                             f"(bind one with `usdbody animate`, or leave out --animation)")
    parents = body.rig.parents

    def to_frame(local):
        return stage_io.local_matrices_to_frame(np.array(local, dtype=np.float64), parents, frame)

    rest = to_frame(query.ComputeJointLocalTransforms(Usd.TimeCode(times[0]), True))
    if rest.shape != body.rig.rest_transforms.shape or \
            np.abs(rest - body.rig.rest_transforms).max() > REST_TOLERANCE:
        raise UsdFormatError(f"{where}: the skeleton's rest pose as UsdSkel reads it differs from the body's "
                             f"(the joints' order or rest transforms); --animation needs them to agree")
    local = np.array([to_frame(query.ComputeJointLocalTransforms(Usd.TimeCode(t))) for t in times])
    return local, np.array(times, dtype=np.float64)


def read_gltf_source(path, variant: str | None = None, variant_set: str = DEFAULT_VARIANT_SET,
                     animation: bool = False, prim: str | None = None) -> GltfSource:
    """The body (one variant: ``variant``, else the file's selection) and, with ``animation``, its clip."""
    where = str(path)
    stage = stage_io.open_stage(path)
    root = skel_io.find_skel_root(stage, prim)
    names = variant_names(stage, root, variant_set)
    if variant is not None and variant not in names:
        sets = list(root.GetVariantSets().GetNames())
        if not names:
            raise UsdFormatError(f"{where}: {root.GetPath()} has no variant set {variant_set!r}"
                                 + (f" (its variant sets: {', '.join(sets)}; pick one with --variant-set)" if sets
                                    else "; leave out --variant for a plain asset"))
        raise UsdFormatError(f"{where}: no variant {variant!r} in {variant_set!r} (variants: {', '.join(names)})")
    if variant is None and names:
        variant = root.GetVariantSets().GetVariantSet(variant_set).GetVariantSelection() or names[0]
    session = stage.GetSessionLayer()
    if variant:
        with Usd.EditContext(stage, session):
            root.GetVariantSets().GetVariantSet(variant_set).SetVariantSelection(variant)
    try:
        body = skel_io.template_from_prim(stage, root)
        mesh = skel_io._skinned_mesh(root, where)
        skel_prim = skel_io._skeleton_of(stage, root, mesh, where)
        # The reader's frame: skeleton space (the Skeleton's and its ancestors' transforms, units, axis).
        frame = stage_io.local_to_internal(stage, skel_prim, f"{where}:{skel_prim.GetPath()}")
        gb_attr = UsdSkel.BindingAPI(mesh.GetPrim()).GetGeomBindTransformAttr()
        gb = np.array(gb_attr.Get(stage_io.REST_TIME), dtype=np.float64) if gb_attr and gb_attr.HasAuthoredValue() \
            else np.eye(4)
        shapes = _blend_shapes(stage, mesh.GetPrim(), body.n_vertices, (gb @ frame)[:3, :3], where)
        if shapes:
            bind = np.array(UsdSkel.Skeleton(skel_prim).GetBindTransformsAttr().Get(), dtype=np.float64)
            if np.abs(stage_io.joint_matrices_to_frame(bind, frame) - body.rig.bind_transforms).max() > REST_TOLERANCE:
                # The reader posed the points by the rest pose; offsets authored in the bind pose would
                # need skinning too, which is not done here.
                raise UsdFormatError(f"{where}: {skel_prim.GetPath()} has a rest pose apart from its bind pose "
                                     f"and the mesh has blend shapes; glTF export of that case is not supported")
        local = times = seconds = None
        if animation:
            local, times = _clip(stage, root, skel_prim, frame, body, where)
            seconds = times / float(stage.GetTimeCodesPerSecond())
    finally:
        session.Clear()
    return GltfSource(body, variant or "", shapes, local, times, seconds)
