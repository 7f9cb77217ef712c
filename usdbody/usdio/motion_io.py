"""Motions in and out of USD: read a SkelAnimation as a Motion; bind a retargeted motion into an asset.

Per-variant animation. The body shapes of a variant asset (see :mod:`usdbody.usdio.variants`)
have different joint offsets, and may in general have different joint orientations, so one set of
joint channels cannot serve them all. :func:`animate_asset` retargets the motion to each variant's
own skeleton and authors the result like this::

    /<Person>/Skeleton              skel:animationSource -> <Anim>          (outside the variants)
        /<Anim>                     SkelAnimation: joints, blendShapes,
                                    blendShapeWeights = 0                   (outside the variants)
    /<Person>{bodyShape=<v>}Skeleton/<Anim>
                                    translations, rotations, scales         (inside each variant)

Only what differs between body shapes (the time-sampled joint channels) is inside the variants,
because any opinion authored outside a variant would override the variant's. One prim path for
every variant keeps the binding and the blend-shape channels in one place, and a tool that sees
only the authored selection (Blender) still gets a complete animation. The blend-shape channels
list the mesh's blend shapes at weight 0, so the parameter blend shapes stay bound to the mesh
(the asset's joint-less ``Sliders`` animation is kept but no longer bound). An asset without
variants gets everything in one place.

Extents. A skinned body leaves its rest-pose bounds as it moves. Every extent is the one UsdGeom
and UsdSkel define, so asset validators that recompute them agree: the Mesh's ``extent`` bounds its
``points`` as authored (the rest shape; UsdSkel deforms them at render time), and the SkelRoot's
``extent`` gets a time sample at every time code of the clip with UsdSkel's own bound for that
pose (``ComputeExtentFromPlugins``: the posed joints padded by how far the skinned points reach
from them). Its default value is the union over the clip, one box that frames every frame for
readers that ask for no time. Both are authored where the shape's other opinions are (inside each
variant, or on the prims of a plain asset). Before writing, the body skinned by usdbody's numpy
skinning at every sample is checked to lie inside that sample's box.

Root motion (the joint translations a motion adds to its rest offsets: forward travel, pelvis bob)
is scaled per variant by the ratio of hip heights (see :func:`usdbody.motion.retarget`), so a
taller variant takes proportionally longer steps and its feet stay on the ground.

The output is a new layer: the asset's root layer copied (Sdf ``TransferContent``) with the
animation added and relative asset paths re-anchored to the output's folder; the input is never
written.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, UsdUtils, Vt

from ..errors import ComputationError, InputError, ParameterError, SkeletonMismatchError, UsdFormatError
from ..motion import Motion, mpfb_pose, retarget
from . import skel as skel_io
from . import stage as stage_io
from .bodies import DEFAULT_VARIANT_SET, read_variant, variant_names

JOINT_CHANNELS = ("translations", "rotations", "scales")
BOUNDS_TOLERANCE = 1e-5  # metres: float32 points and extents


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` name one file (real paths, or the same inode when both exist)."""
    from ..atomic import same_file as _same

    return _same(a, b)


# --- reading -------------------------------------------------------------------


def _animations(stage: Usd.Stage) -> list:
    return [p for p in stage.Traverse() if p.IsA(UsdSkel.Animation) and UsdSkel.Animation(p).GetJointsAttr().Get()]


def _bound_skeleton(stage: Usd.Stage, anim_path: Sdf.Path):
    """The Skeleton whose animationSource is ``anim_path``, else None."""
    for p in stage.Traverse():
        if p.IsA(UsdSkel.Skeleton) and p.HasAPI(UsdSkel.BindingAPI):
            rel = UsdSkel.BindingAPI(p).GetAnimationSourceRel()
            if rel and anim_path in rel.GetForwardedTargets():
                return UsdSkel.Skeleton(p)
    return None


def _parents_from_paths(paths) -> np.ndarray:
    """Parent index by nearest ancestor path present in the list (-1 if none)."""
    index = {p: i for i, p in enumerate(paths)}
    parents = []
    for p in paths:
        parent, head = -1, p
        while "/" in head:
            head = head.rsplit("/", 1)[0]
            if head in index:
                parent = index[head]
                break
        parents.append(parent)
    return np.array(parents, dtype=np.int64)


def read_usd_motion(path, anim_prim: str | None = None) -> Motion:
    """The SkelAnimation of a USD file as a Motion (metres, +Y up).

    anim_prim : its path; default: the only SkelAnimation with joints. When a Skeleton binds the
    animation, the motion covers the skeleton's joints (those the animation omits stay at rest)
    and its rest pose is the skeleton's; otherwise the rest is unknown (``rest_local`` None).
    """
    stage = stage_io.open_stage(path)
    where = str(path)
    if anim_prim:
        prim = stage.GetPrimAtPath(anim_prim) if Sdf.Path.IsValidPathString(anim_prim) else None
        if not prim or not prim.IsA(UsdSkel.Animation):
            raise UsdFormatError(f"{where}: {anim_prim} is not a SkelAnimation")
        if not UsdSkel.Animation(prim).GetJointsAttr().Get():
            raise UsdFormatError(f"{where}: {anim_prim} animates no joints (it has no 'joints')")
    else:
        anims = _animations(stage)
        if not anims:
            raise UsdFormatError(f"{where}: no SkelAnimation with joints (joint-less ones only drive blend shapes)")
        if len(anims) > 1:
            raise UsdFormatError(f"{where}: {len(anims)} SkelAnimations ({', '.join(str(a.GetPath()) for a in anims[:4])}); "
                                 f"pick one with --anim-prim")
        prim = anims[0]
    anim = UsdSkel.Animation(prim)
    joints = [str(j) for j in anim.GetJointsAttr().Get()]
    samples = set()
    for name in JOINT_CHANNELS:
        attr = prim.GetAttribute(name)
        if attr:
            samples.update(attr.GetTimeSamples())
    codes = [Usd.TimeCode(t) for t in sorted(samples)] or [Usd.TimeCode.Default()]
    k = stage_io.stage_to_metres_yup(stage)
    local = []
    for tc in codes:
        m = anim.GetTransforms(tc)
        if m is None or len(m) != len(joints):
            raise UsdFormatError(f"{where}: {prim.GetPath()} has no complete joint transforms at time "
                                 f"{'default' if tc.IsDefault() else tc.GetValue()} (translations, rotations and "
                                 f"scales must each have one entry per joint)")
        local.append(stage_io.matrices_to_internal(np.array(m, dtype=np.float64), k))
    local = np.stack(local)
    times = np.array([0.0 if tc.IsDefault() else tc.GetValue() for tc in codes])
    tcps = float(stage.GetTimeCodesPerSecond())
    skel = _bound_skeleton(stage, prim.GetPath())
    if skel is None:
        leaves = [j.rsplit("/", 1)[-1] for j in joints]
        return Motion(leaves, _parents_from_paths(joints), local, times, tcps, None)
    rig = skel_io.read_rig(skel, k, where)
    lookup = {j: i for i, j in enumerate(rig.joint_paths)}
    order = [lookup.get(j, -1) for j in joints]
    if all(i < 0 for i in order):
        raise UsdFormatError(f"{where}: {prim.GetPath()} names none of the joints of {skel.GetPath()}")
    full = np.broadcast_to(rig.rest_transforms, (len(codes),) + rig.rest_transforms.shape).copy()
    for a, i in enumerate(order):
        if i >= 0:
            full[:, i] = local[:, a]
    return Motion(rig.joint_names, rig.parents, full, times, tcps, rig.rest_transforms)


# --- authoring -----------------------------------------------------------------


@dataclass
class AnimateResult:
    """What :func:`animate_asset` wrote. Per-variant lists are parallel to ``variants``
    (``[""]`` for an asset without variants); ``local`` items are (n_frames, n_joints, 4, 4) metres."""

    path: Path
    anim_path: str
    variants: list
    times: np.ndarray
    matched: tuple
    root_scales: list = field(default_factory=list)
    local: list = field(default_factory=list)
    parity: float = float("nan")  # max |UsdSkel - numpy| skinning over variants and checked frames, metres
    extents: list = field(default_factory=list)  # per variant (2, 3) SkelRoot extent over the clip, stage units
    bounds_excess: float = 0.0  # metres the skinned body leaves UsdSkel's per-sample SkelRoot extent (0: inside)


def animation_name(stem: str) -> str:
    """A valid prim name from a file stem (``walk_procedural`` stays; ``01 run`` -> ``_01_run``)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", stem) or "Motion"
    return name if not name[0].isdigit() else "_" + name


def check_variant_set(root: Usd.Prim, variant_set: str, where: str) -> None:
    """ParameterError when ``root`` has variant sets but not ``variant_set``.

    Opinions authored outside the variants would hold for the default variant only (any variant
    with its own skeleton overrides them), so the variant set must be the one with the shapes.
    """
    names = list(root.GetVariantSets().GetNames())
    if names and variant_set not in names:
        raise ParameterError(f"{where}: {root.GetPath()} has no variant set {variant_set!r} (its variant sets: "
                             f"{', '.join(names)}); pass --variant-set with the one holding the body shapes")


def _skeleton_of(stage: Usd.Stage, root: Usd.Prim, where: str) -> Usd.Prim:
    skels = [p for p in Usd.PrimRange(root) if p.IsA(UsdSkel.Skeleton)]
    if len(skels) != 1:
        raise UsdFormatError(f"{where}: {root.GetPath()} holds {len(skels)} Skeletons, expected one")
    return skels[0]


def _blend_shape_names(root: Usd.Prim) -> list:
    names = []
    for p in Usd.PrimRange(root):
        if p.IsA(UsdGeom.Mesh) and p.HasAPI(UsdSkel.BindingAPI):
            attr = UsdSkel.BindingAPI(p).GetBlendShapesAttr()
            for n in (attr.Get() if attr else None) or []:
                if str(n) not in names:
                    names.append(str(n))
    return names


def _copy_layer(src: Sdf.Layer) -> tuple:
    """An anonymous copy of ``src`` with relative asset paths made absolute; returns (layer, set of those)."""
    layer = Sdf.Layer.CreateAnonymous(Path(src.realPath).suffix or ".usda")
    layer.TransferContent(src)
    made_absolute = set()

    def absolute(p):
        if not stage_io.is_relative_asset_path(p):
            return p
        a = os.path.normpath(src.ComputeAbsolutePath(p))
        made_absolute.add(a)
        return a

    UsdUtils.ModifyAssetPaths(layer, absolute)
    return layer, made_absolute


def _channels(local: np.ndarray, k: np.ndarray, parents: np.ndarray, where: str) -> list:
    """(T, n, 4, 4) internal matrices -> per frame (translations, rotations, scales) in skeleton space.

    k : the skeleton's frame, skeleton space -> metres Y-up (:func:`~usdbody.usdio.stage.local_to_internal`).
    """
    out = []
    for i, m in enumerate(stage_io.local_matrices_from_frame(local, parents, k)):
        decomposed = UsdSkel.DecomposeTransforms(Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(m)))
        if not decomposed:
            raise UsdFormatError(f"{where}: frame {i} of the retargeted motion does not decompose into "
                                 f"translations, rotations and scales")
        out.append(decomposed)
    return out


def _time_codes(motion: Motion, tcps: float) -> np.ndarray:
    if motion.time_codes_per_second == tcps:
        return motion.times.copy()
    # Round so that 30 fps sources land on tidy 24 fps time codes (0.8, 1.6, ...).
    return np.round(motion.times * (tcps / motion.time_codes_per_second), 6)


def animate_asset(asset_path, motion: Motion, out_path, *, name: str = "Motion", prim: str | None = None,
                  variant_set: str = DEFAULT_VARIANT_SET, joint_map: dict | None = None,
                  reference_pose: dict | None = None, root_scale: float | None = None,
                  check_frames: int = 3, tolerance: float = 1e-5) -> AnimateResult:
    """Write a copy of the asset at ``asset_path`` with ``motion`` bound so every variant plays it.

    reference_pose : an MPFB2 pose dictionary giving the target pose that the motion's rest
        corresponds to (e.g. the T-pose for a T-pose BVH); default the rig's rest.
    check_frames : before writing, UsdSkel's skinning of the composed stage is compared with numpy
        skinning of the retargeted pose at this many frames per variant (spread over the clip);
        ComputationError when they differ by more than ``tolerance`` metres.
    Raises UsdFormatError / ParameterError / OutputError (InputError) before anything is written.
    """
    out_path = stage_io.check_output_path(out_path)
    where = str(asset_path)
    if same_file(asset_path, out_path):
        raise InputError(f"{out_path}: --out must differ from the input asset (the input is never changed)")
    if not stage_io.valid_identifier(name):
        raise ParameterError(f"animation name {name!r} is not a valid USD identifier")
    src = stage_io.open_stage(asset_path)
    root = skel_io.find_skel_root(src, prim)
    skel_prim = _skeleton_of(src, root, where)
    anim_path = skel_prim.GetPath().AppendChild(name)
    if src.GetPrimAtPath(anim_path):
        raise ParameterError(f"{where}: {anim_path} already exists; pick another name with --name")
    check_variant_set(root, variant_set, where)
    variants = variant_names(src, root, variant_set)
    bodies = [read_variant(src, root, v, variant_set) for v in variants] or [skel_io.template_from_prim(src, root)]
    joints = bodies[0].rig.joint_paths
    for v, b in zip(variants, bodies):
        if b.rig.joint_paths != joints:
            raise SkeletonMismatchError(f"{where}: variant {v} has other joints than variant {variants[0]}")
    # The bodies were read in usdbody's frame through the skeleton's world transform: the channels
    # go back through it.
    k = stage_io.local_to_internal(src, skel_prim, where)
    tcps = float(src.GetTimeCodesPerSecond())
    times = _time_codes(motion, tcps)
    result = AnimateResult(out_path, str(anim_path), list(variants) or [""], times, ())
    channels = []
    for v, body in zip(result.variants, bodies):
        ref = mpfb_pose(body.rig, reference_pose, "reference pose") if reference_pose is not None else None
        try:
            r = retarget(motion, body.rig, joint_map=joint_map, reference_local=ref, root_scale=root_scale)
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from None
        result.matched, result.root_scales, result.local = r.matched, result.root_scales + [r.root_scale], \
            result.local + [r.local]
        channels.append(_channels(r.local, k, body.rig.parents, where))
    blend_shapes = _blend_shape_names(root)
    mesh_path = skel_io._skinned_mesh(root, where).GetPrim().GetPath()
    spaces = (_space_map(skel_prim, root),)

    layer, made_absolute = _copy_layer(src.GetRootLayer())
    stage = Usd.Stage.Open(layer)
    anim = UsdSkel.Animation.Define(stage, anim_path)
    anim.CreateJointsAttr(Vt.TokenArray(list(joints)))
    if blend_shapes:
        anim.CreateBlendShapesAttr(Vt.TokenArray(blend_shapes))
        anim.CreateBlendShapeWeightsAttr(Vt.FloatArray(len(blend_shapes)))
    UsdSkel.BindingAPI.Apply(stage.GetPrimAtPath(skel_prim.GetPath())).CreateAnimationSourceRel().SetTargets([anim_path])
    root_copy = stage.GetPrimAtPath(root.GetPath())
    if variants:
        # An extent outside the variants would override theirs; the rest-pose one is stale anyway.
        for path in (root.GetPath(), mesh_path):
            attr_spec = layer.GetAttributeAtPath(path.AppendProperty(UsdGeom.Tokens.extent))
            if attr_spec:
                attr_spec.owner.RemoveProperty(attr_spec)
        vset = root_copy.GetVariantSets().GetVariantSet(variant_set)
        spec = layer.GetPrimAtPath(root.GetPath())
        authored = dict(spec.variantSelections).get(variant_set) if spec else None
        boxes = []
        for v, frames in zip(variants, channels):
            vset.SetVariantSelection(v)
            with vset.GetVariantEditContext():
                _author_channels(UsdSkel.Animation(stage.GetPrimAtPath(anim_path)), frames, times)
                boxes.append(_author_extents(stage, root.GetPath(), mesh_path, times))
        if authored:
            vset.SetVariantSelection(authored)
        else:
            vset.ClearVariantSelection()
    else:
        _author_channels(anim, channels[0], times)
        boxes = [_author_extents(stage, root.GetPath(), mesh_path, times)]
    result.extents = [np.array(b[1]) for b in boxes]
    _check_extents(stage, root.GetPath(), mesh_path, variant_set, variants, boxes, times, where)
    # Metres per unit of the SkelRoot's own space (its extent's): world scale times metersPerUnit.
    root_scale = float(abs(np.linalg.det(stage_io.local_to_internal(src, root, where)[:3, :3])) ** (1.0 / 3.0))
    result.bounds_excess = root_scale * max(
        bounds_excess(body, local, k, spaces, box[0]) for body, local, box in zip(bodies, result.local, boxes))
    stage.SetStartTimeCode(float(times[0]))
    stage.SetEndTimeCode(float(times[-1]))
    if check_frames > 0:
        result.parity = skinning_parity(stage, root.GetPath(), variant_set, variants, bodies, result.local, times,
                                        check_frames, k)
        if not result.parity <= tolerance:
            raise ComputationError(f"{out_path}: UsdSkel's skinning of the result differs from usdbody's by "
                                   f"{result.parity:.2e} m (tolerance {tolerance:g} m); nothing written")
    stage_io.relative_asset_paths(layer, made_absolute, out_path.resolve().parent)
    stage_io.save_layer(layer, out_path)
    return result


def _space_map(prim: Usd.Prim, target: Usd.Prim) -> np.ndarray | None:
    """Row-vector 4x4 from ``prim``'s local space to ``target``'s at the default time and the authored
    variant selection; None when it is the identity (as in usdbody's assets)."""
    cache = UsdGeom.XformCache()
    world = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
    m = world @ np.linalg.inv(np.array(cache.GetLocalToWorldTransform(target), dtype=np.float64))
    return None if np.allclose(m, np.eye(4), rtol=0, atol=1e-12) else m


def skinned_bounds(body, local: np.ndarray, k: np.ndarray, spaces=(None,), rest_spaces=None,
                   pad: float = 0.0) -> list:
    """Bounds of ``body`` skinned by numpy over every frame of ``local``, one (2, 3) min/max per space.

    local : (T, n_joints, 4, 4) metres ; k : skeleton space -> metres Y-up (the skeleton's
        :func:`~usdbody.usdio.stage.local_to_internal`, or the stage's ``stage_to_metres_yup``).
    spaces : row-vector 4x4 maps from skeleton space (stage units) into the space of each box, None
        for skeleton space itself. rest_spaces : when given, the un-skinned mesh points are bounded
        too, mapped from the mesh's space by these (None: the mesh's space). pad : added on every
        side, stage units. Returns float64 arrays.
    """
    from ..method.skinning import forward_kinematics, linear_blend_skinning, skinning_transforms

    skin = skinning_transforms(forward_kinematics(local, body.rig.parents), body.rig.bind_transforms)
    lo = np.full((len(spaces), 3), np.inf)
    hi = np.full((len(spaces), 3), -np.inf)

    def add(p, maps):
        p = stage_io.points_from_frame(p, k)
        for i, m in enumerate(maps):
            q = p if m is None else p @ m[:3, :3] + m[3, :3]
            lo[i] = np.minimum(lo[i], q.min(axis=0))
            hi[i] = np.maximum(hi[i], q.max(axis=0))

    for s in skin:
        add(linear_blend_skinning(body.points, body.joint_indices, body.joint_weights, s, body.geom_bind_transform),
            spaces)
    if rest_spaces is not None:
        add(body.points, rest_spaces)
    return [np.stack([lo[i] - pad, hi[i] + pad]) for i in range(len(spaces))]


def _author_extents(stage: Usd.Stage, root_path, mesh_path, times) -> tuple:
    """The Mesh's extent (its points) and the SkelRoot's (UsdSkel's, per time code), at the current
    edit target. Returns ((T, 2, 3) SkelRoot samples, (2, 3) SkelRoot default, (2, 3) Mesh)."""
    mesh = UsdGeom.Boundable(stage.GetPrimAtPath(mesh_path))
    mesh_ext = mesh.ComputeExtentFromPlugins(mesh, Usd.TimeCode.Default())
    mesh.CreateExtentAttr().Set(mesh_ext)
    root = stage.GetPrimAtPath(root_path)
    union = skel_io.author_skel_root_extent(root, times)
    attr = UsdGeom.Boundable(root).GetExtentAttr()
    samples = np.array([attr.Get(Usd.TimeCode(float(t))) for t in times], dtype=np.float64)
    return samples, np.array(union, dtype=np.float64), np.array(mesh_ext, dtype=np.float64)


def _check_extents(stage: Usd.Stage, root_path, mesh_path, variant_set: str, variants, boxes, times,
                   where: str) -> None:
    """UsdFormatError when a composed extent is not the one authored (a stronger opinion overrides it)."""
    session = stage.GetSessionLayer()
    root = stage.GetPrimAtPath(root_path)
    for v, (samples, union, mesh_box) in zip(variants or [None], boxes):
        if v:
            with Usd.EditContext(stage, session):
                root.GetVariantSets().GetVariantSet(variant_set).SetVariantSelection(v)
        try:
            root_attr = UsdGeom.Boundable(stage.GetPrimAtPath(root_path)).GetExtentAttr()
            got = [root_attr.Get(Usd.TimeCode(float(t))) for t in times] + [root_attr.Get()]
            mesh_got = UsdGeom.Boundable(stage.GetPrimAtPath(mesh_path)).GetExtentAttr().Get()
            want = list(samples) + [union]
            if any(g is None or not np.array_equal(np.array(g), w) for g, w in zip(got, want)) \
                    or mesh_got is None or not np.array_equal(np.array(mesh_got), mesh_box):
                raise UsdFormatError(f"{where}: the extent of {root_path} or {mesh_path}"
                                     f"{f' in variant {v}' if v else ''} is overridden by a stronger opinion "
                                     f"(a sublayer?); the animated bounds cannot be set")
        finally:
            session.Clear()


def bounds_excess(body, local, k, spaces, samples) -> float:
    """How far (stage units, 0 when inside) numpy's skinned body leaves UsdSkel's SkelRoot extent
    at any sample. UsdSkel's bound pads the posed joints by a distance taken from the rest pose,
    so a pose that swings skin far from its joints can leave it.

    local : (T, n_joints, 4, 4) metres ; samples : (T, 2, 3) authored SkelRoot extents.
    """
    worst = 0.0
    for i in range(len(local)):
        box = skinned_bounds(body, local[i:i + 1], k, spaces)[0]
        worst = max(worst, float((samples[i][0] - box[0]).max()), float((box[1] - samples[i][1]).max()))
    return worst


def skinning_parity(stage: Usd.Stage, root_path, variant_set: str, variants, bodies, locals_, times,
                    n_check: int, k: np.ndarray) -> float:
    """Max distance (metres) between UsdSkel's skinned points and numpy's, over variants and frames.

    Each variant is selected through the session layer and skinned by a fresh UsdSkel cache (a cache
    keeps stale data across variant switches). locals_ : per variant (T, n_joints, 4, 4) metres.
    """
    from ..method.skinning import skin_pose
    from .animation import usd_skinned_points

    root = stage.GetPrimAtPath(root_path)
    mesh = skel_io._skinned_mesh(root, str(root_path)).GetPrim().GetPath()
    frames = sorted({int(round(x)) for x in np.linspace(0, len(times) - 1, n_check)})
    worst = 0.0
    session = stage.GetSessionLayer()
    for v, body, local in zip(variants or [None], bodies, locals_):
        if v:
            with Usd.EditContext(stage, session):
                root.GetVariantSets().GetVariantSet(variant_set).SetVariantSelection(v)
        try:
            for f in frames:
                usd = stage_io.transform_points(usd_skinned_points(stage, mesh, Usd.TimeCode(float(times[f]))), k)
                worst = max(worst, float(np.abs(usd - skin_pose(body, local[f])).max()))
        finally:
            session.Clear()
    return worst


def _author_channels(anim: UsdSkel.Animation, frames: list, times: np.ndarray) -> None:
    ta, ra, sa = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr(), anim.CreateScalesAttr()
    for t, (tr, rot, sc) in zip(times, frames):
        tc = Usd.TimeCode(float(t))
        ta.Set(tr, tc)
        ra.Set(rot, tc)
        sa.Set(sc, tc)


def bind_motion_stage(rig, motion_local: np.ndarray, times, *, name: str, doc: str = "",
                      info: dict | None = None) -> Usd.Stage:
    """A motion-only stage: ``/<name>`` SkelRoot with the rig's Skeleton playing ``/<name>/Skeleton/Motion``.

    rig : usdbody.types.Rig ; motion_local : (T, n_joints, 4, 4) metres ; times : (T,) time codes at 24/s.
    The Skeleton carries the rig's rest pose, so the file is also a retargeting source with a known rest.
    """
    stage = stage_io.new_stage(name)
    root = UsdSkel.Root.Define(stage, f"/{name}")
    if doc:
        stage.GetRootLayer().documentation = doc
    if info:
        root.GetPrim().SetCustomDataByKey("usdbody", skel_io._plain(info))
    skel = UsdSkel.Skeleton.Define(stage, root.GetPath().AppendChild(skel_io.SKELETON_NAME))
    skel_io.author_skeleton_static(skel, rig)
    skel_io.author_skeleton_pose(skel, rig)
    anim_path = skel.GetPath().AppendChild("Motion")
    anim = UsdSkel.Animation.Define(stage, anim_path)
    anim.CreateJointsAttr(Vt.TokenArray(list(rig.joint_paths)))
    times = np.asarray(times, dtype=np.float64)
    _author_channels(anim, _channels(np.asarray(motion_local), np.eye(4), rig.parents, name), times)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim_path])
    skel_io.author_skel_root_extent(root.GetPrim(), times)  # UsdSkel's bound of the posed joints
    stage.SetStartTimeCode(float(times[0]))
    stage.SetEndTimeCode(float(times[-1]))
    return stage
