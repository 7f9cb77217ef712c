"""SkelAnimation authoring and binding, and skinned points as UsdSkel itself computes them."""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from ..errors import UsdFormatError


def author_animation(stage: Usd.Stage, path: str, joint_paths, local_transforms: np.ndarray,
                     times=None) -> UsdSkel.Animation:
    """Author a SkelAnimation from parent-local joint matrices.

    local_transforms : (n_times, n_joints, 4, 4) float64, row-vector, metres
    times : (n_times,) time codes (default 0, 1, 2, ...)
    """
    local_transforms = np.asarray(local_transforms, dtype=np.float64)
    if local_transforms.ndim == 3:
        local_transforms = local_transforms[None]
    times = np.arange(len(local_transforms), dtype=float) if times is None else np.asarray(times, dtype=float)
    anim = UsdSkel.Animation.Define(stage, path)
    anim.CreateJointsAttr(Vt.TokenArray(list(joint_paths)))
    for t, m in zip(times, local_transforms):
        # SetTransforms decomposes into translations, rotations and scales.
        if not anim.SetTransforms(Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(m)), Usd.TimeCode(float(t))):
            raise UsdFormatError(f"{path}: joint transforms at time {t} could not be decomposed")
    if len(times) > 1:
        stage.SetStartTimeCode(float(times[0]))
        stage.SetEndTimeCode(float(times[-1]))
    return anim


def bind_animation(skel_prim: Usd.Prim, anim_path) -> None:
    """Bind ``anim_path`` as the skeleton's animation source."""
    binding = UsdSkel.BindingAPI.Apply(skel_prim)
    binding.CreateAnimationSourceRel().SetTargets([Sdf.Path(str(anim_path))])


def usd_skinned_points(stage: Usd.Stage, mesh_path, time=Usd.TimeCode.Default()) -> np.ndarray:
    """Points of a skinned mesh as UsdSkel computes them, blend shapes applied first.

    Returns (n_vertices, 3) float64 in the stage's units, skeleton space of the SkelRoot.
    """
    mesh_prim = stage.GetPrimAtPath(str(mesh_path))
    root = UsdSkel.Root.Find(mesh_prim)
    if not root:
        raise UsdFormatError(f"{mesh_path}: not inside a SkelRoot")
    cache = UsdSkel.Cache()  # fresh: a cache keeps stale data across variant switches
    cache.Populate(root, Usd.TraverseInstanceProxies())
    binding = None
    for b in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies()):
        for q in b.GetSkinningTargets():
            if q.GetPrim().GetPath() == mesh_prim.GetPath():
                binding = (b, q)
    if binding is None:
        raise UsdFormatError(f"{mesh_path}: UsdSkel finds no skinning binding for it")
    b, q = binding
    skel_query = cache.GetSkelQuery(b.GetSkeleton())
    xforms = skel_query.ComputeSkinningTransforms(time)
    points = UsdGeom.Mesh(mesh_prim).GetPointsAttr().Get(time)
    points = Vt.Vec3fArray(points)
    if q.HasBlendShapes():
        bsq = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(mesh_prim))
        weights = skel_query.GetAnimQuery().ComputeBlendShapeWeights(time) if skel_query.GetAnimQuery() else None
        if weights is not None and len(weights):
            mapper = q.GetBlendShapeMapper()
            # The Python binding returns the remapped array instead of filling an argument.
            sub_weights = mapper.Remap(weights) if mapper is not None and not mapper.IsIdentity() else weights
            sw, bi, si = bsq.ComputeSubShapeWeights(sub_weights)
            if not bsq.ComputeDeformedPoints(sw, bi, si, bsq.ComputeBlendShapePointIndices(),
                                             bsq.ComputeSubShapePointOffsets(), points):
                raise UsdFormatError(f"{mesh_path}: UsdSkel could not apply the blend shapes at time {time}")
    if not q.ComputeSkinnedPoints(xforms, points, time):
        raise UsdFormatError(f"{mesh_path}: UsdSkel could not skin the mesh at time {time}")
    return np.array(points, dtype=np.float64)


def posed_points(stage: Usd.Stage, root: Usd.Prim, time: float, option: str = "--posed", joints: bool = False):
    """The SkelRoot's skinned mesh posed at ``time`` by its bound SkelAnimation, as UsdSkel skins it.

    Returns (n_vertices, 3) float64 in metres, Y up: skeleton space through the Skeleton's world
    transform, then the stage's metersPerUnit and upAxis (as the rest shape is read); with
    ``joints``, also the (n_joints, 3) joint positions at ``time`` in the same frame.
    Raises UsdFormatError, naming ``option``, when the root has no skinned mesh or no joint
    animation to pose it. A time outside the animation's samples warns (USD holds the nearest).
    """
    import warnings

    from . import stage as stage_io

    where = stage.GetRootLayer().identifier
    cache = UsdSkel.Cache()  # fresh: a cache keeps stale data across variant switches
    cache.Populate(UsdSkel.Root(root), Usd.TraverseInstanceProxies())
    bindings = [b for b in cache.ComputeSkelBindings(UsdSkel.Root(root), Usd.TraverseInstanceProxies())
                if b.GetSkinningTargets()]
    if not bindings:
        raise UsdFormatError(f"{where}: {root.GetPath()} has no skinned mesh for UsdSkel to pose")
    skel = bindings[0].GetSkeleton()
    query = cache.GetSkelQuery(skel)
    anim = query.GetAnimQuery()
    if not anim or not len(anim.GetJointOrder()):
        src = UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().GetTargets()
        raise UsdFormatError(f"{where}: {skel.GetPath()} has no joint animation"
                             + (f" (its animationSource {src[0]} animates no joints)" if src else "")
                             + f"; {option} needs a bound SkelAnimation with joint channels "
                               f"(bind one with `usdbody animate`)")
    samples = list(anim.GetJointTransformTimeSamples())
    if samples and not samples[0] <= time <= samples[-1]:
        warnings.warn(f"{where}: frame {time:g} is outside the animation's time samples "
                      f"[{samples[0]:g}, {samples[-1]:g}]; USD holds the nearest sample")
    mesh_path = bindings[0].GetSkinningTargets()[0].GetPrim().GetPath()
    points = usd_skinned_points(stage, mesh_path, Usd.TimeCode(time))
    frame = stage_io.local_to_internal(stage, skel.GetPrim(), where)
    if not joints:
        return stage_io.transform_points(points, frame)
    at = np.array(query.ComputeJointSkelTransforms(Usd.TimeCode(time)), dtype=np.float64).reshape(-1, 4, 4)
    return stage_io.transform_points(points, frame), stage_io.transform_points(at[:, 3, :3], frame)
