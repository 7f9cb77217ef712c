"""Variant assets: one person, several body shapes, each a self-contained variant of one SkelRoot.

Prim tree::

    /<Person>                  SkelRoot (defaultPrim, kind component), BodyShapeAPI,
                               variantSet bodyShape = {original, <name>, ...} (default original)
        /Skeleton              Skeleton: joints (shared); bind/rest transforms (per variant);
                               skel:animationSource -> Sliders (or an animation from `animate`)
            /Sliders           SkelAnimation: blendShapes, blendShapeWeights = 0 (no joint channels)
        /Body                  Mesh: topology, UVs (shared); points, extent, joint influences,
                               geomBindTransform (per variant); skel:blendShapes -> BlendShapes/*
            /BlendShapes       Scope
                /<p>           BlendShape: rest-shape change per unit of parameter p

Everything a body shape changes is authored inside its variant, because any opinion outside a
variant would override the variant's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Kind, Sdf, Usd, UsdGeom, UsdSkel, Vt

from ..errors import ParameterError
from ..types import Template
from ..atomic import same_file
from . import skel as skel_io
from . import stage as stage_io
from .bodies import VARIANT_ORDER, read_variant, variant_names
from ._plugin import require_schema

VARIANT_SET = "bodyShape"
SLIDERS = "Sliders"
UNITS = {"fat_percent": "percent", "hip_waist_ratio": "ratio"}


def unit_of(param: str) -> str:
    return "cm" if param.endswith("_cm") else UNITS.get(param, "")


@dataclass(frozen=True, eq=False)
class ShapeVariant:
    """One body shape: its rigged template and the parameters behind it.

    values are parallel to ``parameter_names``: target (asked for), source (of the input body),
    measured (on the result).
    """

    name: str
    shape: Template
    parameter_names: tuple = ()
    target: tuple = ()
    source: tuple = ()
    measured: tuple = ()
    extra: dict = field(default_factory=dict)


def check_variant_name(name: str) -> str:
    if not stage_io.valid_identifier(name):
        raise ParameterError(f"variant name {name!r} is not a valid USD identifier (letters, digits, _; "
                             f"not starting with a digit)")
    return name


def _doubles(values) -> Vt.DoubleArray:
    return Vt.DoubleArray.FromNumpy(np.asarray(values, dtype=np.float64).reshape(-1))


def author_shape_opinions(root: Usd.Prim, variant: ShapeVariant) -> None:
    """Everything that differs between body shapes, at the current edit target."""
    stage = root.GetStage()
    shape = variant.shape
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(root.GetPath().AppendChild(skel_io.SKELETON_NAME)))
    skel_io.author_skeleton_pose(skel, shape.rig)
    mesh_prim = stage.GetPrimAtPath(root.GetPath().AppendChild(skel_io.MESH_NAME))
    mesh = UsdGeom.Mesh(mesh_prim)
    pts = np.ascontiguousarray(shape.points, dtype=np.float32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    ext = Vt.Vec3fArray.FromNumpy(np.stack([pts.min(0), pts.max(0)]))
    mesh.CreateExtentAttr(ext)
    binding = UsdSkel.BindingAPI(mesh_prim)  # applied outside the variants
    k = int(shape.joint_indices.shape[1])
    binding.CreateJointIndicesPrimvar(False, k).Set(
        Vt.IntArray.FromNumpy(np.ascontiguousarray(shape.joint_indices, dtype=np.int32).ravel()))
    binding.CreateJointWeightsPrimvar(False, k).Set(
        Vt.FloatArray.FromNumpy(np.ascontiguousarray(shape.joint_weights, dtype=np.float32).ravel()))
    from pxr import Gf

    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(*np.asarray(shape.geom_bind_transform).ravel().tolist()))
    # Last: UsdSkel computes it from this variant's skeleton, influences and mesh extent.
    skel_io.author_skel_root_extent(root)
    if variant.parameter_names:
        root.CreateAttribute("usdBody:targetValues", Sdf.ValueTypeNames.DoubleArray,
                             variability=Sdf.VariabilityUniform).Set(_doubles(variant.target))
        root.CreateAttribute("usdBody:sourceValues", Sdf.ValueTypeNames.DoubleArray,
                             variability=Sdf.VariabilityUniform).Set(_doubles(variant.source))
        root.CreateAttribute("usdBody:measuredValues", Sdf.ValueTypeNames.DoubleArray,
                             variability=Sdf.VariabilityUniform).Set(_doubles(variant.measured))
    if variant.extra:
        root.SetCustomDataByKey("usdbody:variant", skel_io._plain(variant.extra))


def sd_sliders(parameters, per_unit: dict) -> tuple:
    """Blend shapes whose 0..1 weight means 0..1 weighted sample SD of a parameter, up and down.

    parameters : ParameterInfo records (name, unit, std) ; per_unit : {name: (n_vertices, 3)} rest-shape
    change per +1 unit of each parameter (exact for any body: the rest shape is linear in it).
    Returns ({slider name: (n_vertices, 3) offsets}, {slider name: customData}) in parameter order,
    ``<param>_plus_1sd`` then ``<param>_minus_1sd``: a DCC whose sliders run 0..1 (Blender) can go
    both ways, and weight 1 is one SD, a step the sample itself spans.
    """
    shapes, info = {}, {}
    for p in parameters:
        for sign, word in ((1.0, "plus"), (-1.0, "minus")):
            name = f"{p.name}_{word}_1sd"
            shapes[name] = sign * float(p.std) * np.asarray(per_unit[p.name], dtype=np.float64)
            info[name] = {"parameter": p.name, "change_per_weight": sign * float(p.std), "unit": p.unit}
    return shapes, info


def author_blend_shapes(stage: Usd.Stage, root: Usd.Prim, blend_shapes: dict, info: dict | None = None) -> None:
    """BlendShapes on the mesh (in the given order) plus a joint-less SkelAnimation holding their weights at 0.

    info : {name: dict} written as each BlendShape's customData["usdbody"] (what weight 1 means).
    """
    names = list(blend_shapes)
    mesh_path = root.GetPath().AppendChild(skel_io.MESH_NAME)
    targets = []
    container = UsdGeom.Scope.Define(stage, mesh_path.AppendChild(skel_io.BLEND_SHAPES)).GetPath()
    for name in names:
        bs = UsdSkel.BlendShape.Define(stage, container.AppendChild(name))
        bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(blend_shapes[name], dtype=np.float32)))
        if info and name in info:
            bs.GetPrim().SetCustomDataByKey("usdbody", skel_io._plain(info[name]))
        targets.append(bs.GetPath())
    binding = UsdSkel.BindingAPI(stage.GetPrimAtPath(mesh_path))
    binding.CreateBlendShapesAttr(Vt.TokenArray(names))
    binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    skel_path = root.GetPath().AppendChild(skel_io.SKELETON_NAME)
    anim = UsdSkel.Animation.Define(stage, skel_path.AppendChild(SLIDERS))
    anim.CreateBlendShapesAttr(Vt.TokenArray(names))
    anim.CreateBlendShapeWeightsAttr(Vt.FloatArray(len(names)))
    UsdSkel.BindingAPI.Apply(stage.GetPrimAtPath(skel_path)).CreateAnimationSourceRel().SetTargets([anim.GetPath()])


def build_variant_stage(base: Template, variants, *, default: str | None = None, variant_set: str = VARIANT_SET,
                        blend_shapes: dict | None = None, model_asset: str | None = None,
                        info: dict | None = None, blend_info: dict | None = None) -> Usd.Stage:
    """An in-memory stage of the variant asset (see the module docstring)."""
    require_schema()
    names = [check_variant_name(v.name) for v in variants]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ParameterError(f"variant names repeat: {', '.join(dup)}")
    check_variant_name(variant_set)
    stage = stage_io.new_stage()
    name = base.name
    root = UsdSkel.Root.Define(stage, f"/{name}")
    prim = root.GetPrim()
    Usd.ModelAPI(prim).SetKind(Kind.Tokens.component)
    stage.SetDefaultPrim(prim)
    prim.SetCustomDataByKey("usdbody", skel_io._plain(dict(info if info is not None else base.info)))
    prim.ApplyAPI("BodyShapeAPI")
    params = next((v.parameter_names for v in variants if v.parameter_names), ())
    if params:
        prim.CreateAttribute("usdBody:parameterNames", Sdf.ValueTypeNames.TokenArray,
                             variability=Sdf.VariabilityUniform).Set(Vt.TokenArray(list(params)))
        prim.CreateAttribute("usdBody:parameterUnits", Sdf.ValueTypeNames.StringArray,
                             variability=Sdf.VariabilityUniform).Set(Vt.StringArray([unit_of(p) for p in params]))
    if model_asset:
        prim.CreateAttribute("usdBody:model", Sdf.ValueTypeNames.String,
                             variability=Sdf.VariabilityUniform).Set(str(model_asset))
    skel = UsdSkel.Skeleton.Define(stage, root.GetPath().AppendChild(skel_io.SKELETON_NAME))
    skel_io.author_skeleton_static(skel, base.rig)
    mesh = UsdGeom.Mesh.Define(stage, root.GetPath().AppendChild(skel_io.MESH_NAME))
    skel_io.author_mesh_static(mesh, base)
    UsdSkel.BindingAPI.Apply(mesh.GetPrim()).CreateSkeletonRel().SetTargets([skel.GetPath()])
    if blend_shapes:
        author_blend_shapes(stage, prim, blend_shapes, blend_info)
    # USD keeps a variant set's variants by name; the order they were made in is recorded beside them.
    prim.CreateAttribute(VARIANT_ORDER, Sdf.ValueTypeNames.TokenArray,
                         variability=Sdf.VariabilityUniform).Set(Vt.TokenArray(names))
    vset = prim.GetVariantSets().AddVariantSet(variant_set)
    for v in variants:
        vset.AddVariant(v.name)
        vset.SetVariantSelection(v.name)
        with vset.GetVariantEditContext():
            author_shape_opinions(prim, v)
    vset.SetVariantSelection(default or variants[0].name)
    return stage


def write_variant_asset(path, base: Template, variants, **kwargs):
    """Write the variant asset atomically; see :func:`build_variant_stage`."""
    path = stage_io.check_output_path(path)
    return stage_io.save_stage(build_variant_stage(base, variants, **kwargs), path)


def export_variant(src_path, variant: str, out_path, variant_set: str = VARIANT_SET):
    """Flatten one variant into a plain rigged asset (for tools without variant support).

    The variant is selected in the session layer (the source layer stays untouched), the stage is
    flattened, and the result is checked to reproduce the variant's rest shape and skeleton before
    anything is written. Asset paths that Flatten made absolute (it anchors every relative path to
    its layer) are rewritten relative to the output's folder, so the output does not depend on
    where the files live; paths that were absolute in the source stay absolute.
    Raises InputError subclasses for bad input, ComputationError when the flattened result differs.
    """
    import os

    from pxr import UsdUtils

    from ..errors import ComputationError, OutputError, UsdFormatError

    out_path = stage_io.check_output_path(out_path)
    if same_file(src_path, out_path):
        raise OutputError(f"{out_path}: --out must differ from the input (the input keeps its variants)")
    stage = stage_io.open_stage(src_path)
    root = skel_io.find_skel_root(stage)
    sets = list(root.GetVariantSets().GetNames())
    if variant_set not in sets:
        raise UsdFormatError(f"{src_path}: {root.GetPath()} has no variant set {variant_set!r}"
                             + (f" (its variant sets: {', '.join(sets)}; pick one with --variant-set)" if sets
                                else "; it is already a plain asset"))
    names = variant_names(stage, root, variant_set)
    if variant not in names:
        raise ParameterError(f"{src_path}: no variant {variant!r} in {variant_set!r} (variants: {', '.join(names) or 'none'})")
    expected = read_variant(stage, root, variant, variant_set)
    # The paths Flatten will anchor: every relative asset path of every layer, made absolute.
    anchored = set()
    for used in stage.GetUsedLayers():
        if used.anonymous:
            continue
        copy = Sdf.Layer.CreateAnonymous(Path(used.realPath or used.identifier).suffix or ".usda")
        copy.TransferContent(used)

        def record(p, layer=used):
            if stage_io.is_relative_asset_path(p):
                a = layer.ComputeAbsolutePath(p)
                if os.path.isabs(a):  # a search path with no file beside the layer stays as it is
                    anchored.add(os.path.normpath(a))
            return p

        UsdUtils.ModifyAssetPaths(copy, record)
    session = stage.GetSessionLayer()
    with Usd.EditContext(stage, session):
        root.GetVariantSets().GetVariantSet(variant_set).SetVariantSelection(variant)
    try:
        flat = stage.Flatten()
    finally:
        session.Clear()
    # Flatten records the source's absolute path; keep outputs independent of where files live.
    flat.documentation = f"usdbody export-variant: {variant_set}={variant} of {Path(str(src_path)).name}"
    prim_spec = flat.GetPrimAtPath(root.GetPath())
    if variant_set in prim_spec.variantSets:
        del prim_spec.variantSets[variant_set]
    prim_spec.variantSelections.clear() if hasattr(prim_spec.variantSelections, "clear") else None
    if variant_set in list(prim_spec.variantSetNameList.prependedItems):
        prim_spec.variantSetNameList.prependedItems.remove(variant_set)
    if VARIANT_ORDER in prim_spec.attributes:  # it ordered the variant set just removed
        prim_spec.RemoveProperty(prim_spec.attributes[VARIANT_ORDER])
    check = Usd.Stage.Open(flat)
    check_root = check.GetPrimAtPath(root.GetPath())
    left = [str(p.GetPath()) for p in check.Traverse() if p.GetVariantSets().GetNames()]
    back = skel_io.template_from_prim(check, check_root)
    err = float(np.abs(back.points - expected.points).max()) if back.points.shape == expected.points.shape \
        else float("inf")
    joints_err = float(np.abs(back.rig.bind_transforms - expected.rig.bind_transforms).max()) \
        if back.rig.bind_transforms.shape == expected.rig.bind_transforms.shape else float("inf")
    if left or not (err <= 1e-6 and joints_err <= 1e-9):
        raise ComputationError(f"{out_path}: the flattened asset does not reproduce variant {variant} "
                               f"(variant sets left on {left}, points off by {err:.1e} m, bind transforms by "
                               f"{joints_err:.1e}); nothing written")
    stage_io.relative_asset_paths(flat, anchored, out_path.resolve().parent)
    return stage_io.save_layer(flat, out_path)
