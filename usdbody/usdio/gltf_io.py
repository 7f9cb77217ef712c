"""What a glTF export takes from a USD asset: one variant's body, its blend shapes and its bound clip.

The body is read as every usdbody reader reads it (metres, Y up); blend shapes and the clip are
read through UsdSkel on the stage composed with the chosen variant (selected in the session
layer, so the file is never edited). The glb itself is written by :mod:`usdbody.gltf`.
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


def _blend_shapes(stage, mesh_prim, n: int, k: np.ndarray, where: str) -> dict:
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
        out[str(name)] = dense @ k[:3, :3]  # offsets are vectors: units and axes, no translation
    return out


def _clip(stage, root, k: np.ndarray, body: Template, where: str) -> tuple:
    """(local (T, J, 4, 4) metres, times (T,)) of the skeleton's bound animation."""
    cache = UsdSkel.Cache()  # fresh: a cache keeps stale data across variant switches
    cache.Populate(UsdSkel.Root(root), Usd.PrimDefaultPredicate)
    skels = [p for p in Usd.PrimRange(root) if p.IsA(UsdSkel.Skeleton)]
    query = cache.GetSkelQuery(UsdSkel.Skeleton(skels[0])) if len(skels) == 1 else None
    anim = query.GetAnimQuery() if query else None
    times = list(anim.GetJointTransformTimeSamples()) if anim else []
    if not times:
        raise UsdFormatError(f"{where}: {root.GetPath()} has no joint animation bound to its skeleton "
                             f"(bind one with `usdbody animate`, or leave out --animation)")
    rest = stage_io.matrices_to_internal(np.array(query.ComputeJointLocalTransforms(Usd.TimeCode(times[0]), True),
                                                  dtype=np.float64), k)
    if rest.shape != body.rig.rest_transforms.shape or \
            np.abs(rest - body.rig.rest_transforms).max() > REST_TOLERANCE:
        raise UsdFormatError(f"{where}: the skeleton's rest pose as UsdSkel reads it differs from the body's "
                             f"(transforms above the Skeleton?); --animation needs them to agree")
    local = np.array([np.array(query.ComputeJointLocalTransforms(Usd.TimeCode(t)), dtype=np.float64)
                      for t in times])
    return stage_io.matrices_to_internal(local, k), np.array(times, dtype=np.float64)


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
        k = stage_io.stage_to_metres_yup(stage)
        body = skel_io.template_from_prim(stage, root)
        mesh = skel_io._skinned_mesh(root, where).GetPrim()
        shapes = _blend_shapes(stage, mesh, body.n_vertices, k, where)
        local = times = seconds = None
        if animation:
            local, times = _clip(stage, root, k, body, where)
            seconds = times / float(stage.GetTimeCodesPerSecond())
    finally:
        session.Clear()
    return GltfSource(body, variant or "", shapes, local, times, seconds)
