"""The model asset: a BodyShapeModel prim holding everything `modify` needs, plus a blend-shape preview.

Prim tree::

    /BodyModel              Xform (defaultPrim, kind assembly): what asset validators expect of a
                            default prim (Xformable), grouping the model and its preview
        /Model              BodyShapeModel: usdBody:template, templateChecksum, sex,
                            parameter names/units/ranges; customData usdbody (fit settings)
            /Data           Scope: usdBody:data:<key> arrays (PCA means/bases/variances,
                            regression coefficients and statistics, calibration, measurements,
                            landmarks, body names; the model method, its cross-validation and
                            the person model's terms); shapes in each attribute's customData
        /Preview            SkelRoot referencing the template, with BlendShapes on its mesh:
                            displacement mean, displacement PCA bases, rest-shape change per
                            unit of each parameter (weights 0 in Preview/Skeleton/Sliders)

Files written before this layout have ``/Model`` (BodyShapeModel) as the defaultPrim and
``/Preview`` beside it; :func:`read_model` reads both.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pxr import Kind, Sdf, Usd, UsdGeom, UsdSkel, Vt

from ..errors import UsdFormatError
from ..method.model import BodyShapeModel
from ..types import Template
from . import skel as skel_io
from . import stage as stage_io
from ._plugin import require_schema

ROOT = "BodyModel"
MODEL = "Model"
DATA = "Data"
PREVIEW = "Preview"
PREFIX = "usdBody:data:"


def _attr_name(key: str) -> str:
    return PREFIX + key.replace("/", ":")


def _author_value(prim: Usd.Prim, key: str, value) -> None:
    name = _attr_name(key)
    if isinstance(value, str):
        prim.CreateAttribute(name, Sdf.ValueTypeNames.String, custom=True, variability=Sdf.VariabilityUniform).Set(value)
        return
    a = np.asarray(value)
    if a.dtype.kind in "US":
        attr = prim.CreateAttribute(name, Sdf.ValueTypeNames.StringArray, custom=True, variability=Sdf.VariabilityUniform)
        attr.Set(Vt.StringArray([str(x) for x in a.reshape(-1)]))
    elif a.dtype.kind == "b":
        attr = prim.CreateAttribute(name, Sdf.ValueTypeNames.BoolArray, custom=True, variability=Sdf.VariabilityUniform)
        attr.Set(Vt.BoolArray.FromNumpy(np.ascontiguousarray(a.reshape(-1))))
    elif a.dtype.kind in "iu":
        attr = prim.CreateAttribute(name, Sdf.ValueTypeNames.Int64Array, custom=True, variability=Sdf.VariabilityUniform)
        attr.Set(Vt.Int64Array.FromNumpy(np.ascontiguousarray(a.reshape(-1), dtype=np.int64)))
    else:
        attr = prim.CreateAttribute(name, Sdf.ValueTypeNames.DoubleArray, custom=True, variability=Sdf.VariabilityUniform)
        attr.Set(Vt.DoubleArray.FromNumpy(np.ascontiguousarray(a.reshape(-1), dtype=np.float64)))
    attr.SetCustomDataByKey("shape", Vt.IntArray(list(a.shape)))


def _read_value(attr: Usd.Attribute):
    v = attr.Get()
    if isinstance(v, str):
        return v
    shape = tuple(attr.GetCustomDataByKey("shape") or ())
    tn = attr.GetTypeName()
    if tn == Sdf.ValueTypeNames.StringArray:
        a = np.array(list(v), dtype=str) if len(v) else np.array([], dtype=str)
    elif tn == Sdf.ValueTypeNames.BoolArray:
        a = np.array(v, dtype=bool)
    elif tn == Sdf.ValueTypeNames.Int64Array:
        a = np.array(v, dtype=np.int64)
    else:
        a = np.array(v, dtype=np.float64)
    if a.size != int(np.prod(shape, dtype=np.int64)):
        raise UsdFormatError(f"{attr.GetPath()} holds {a.size} values, its recorded shape {list(shape)} needs "
                             f"{int(np.prod(shape, dtype=np.int64))} (a truncated or edited model)")
    return a.reshape(shape)


def _relative(target: Path, start: Path) -> str:
    rel = os.path.relpath(Path(target).resolve(), Path(start).resolve().parent)
    return rel if rel.startswith(".") else f"./{rel}"


def build_model_layer(model: BodyShapeModel, template: Template, template_path, out_path,
                      preview_shapes: bool = True) -> Sdf.Layer:
    require_schema()
    layer = Sdf.Layer.CreateAnonymous(".usda")
    stage = stage_io.new_stage(layer=layer)
    top = UsdGeom.Xform.Define(stage, f"/{ROOT}").GetPrim()
    Usd.ModelAPI(top).SetKind(Kind.Tokens.assembly)
    stage.SetDefaultPrim(top)
    prim = stage.DefinePrim(top.GetPath().AppendChild(MODEL), "BodyShapeModel")
    rel = _relative(template_path, out_path)
    prim.GetAttribute("usdBody:template").Set(Sdf.AssetPath(rel))
    prim.GetAttribute("usdBody:templateChecksum").Set(model.template_checksum_)
    sexes = sorted(set(model.sexes_))
    prim.GetAttribute("usdBody:sex").Set(sexes[0] if len(sexes) == 1 else "mixed")
    prim.GetAttribute("usdBody:parameterNames").Set(Vt.TokenArray(list(model.parameter_names)))
    prim.GetAttribute("usdBody:parameterUnits").Set(Vt.StringArray([p.unit for p in model.parameters_]))
    for attr, field in (("Min", "minimum"), ("Max", "maximum"), ("Mean", "mean"), ("Std", "std")):
        prim.GetAttribute(f"usdBody:parameter{attr}").Set(Vt.DoubleArray([getattr(p, field) for p in model.parameters_]))
    data = stage.DefinePrim(prim.GetPath().AppendChild(DATA), "Scope")
    for key, value in sorted(model.to_arrays().items()):
        _author_value(data, key, value)
    if preview_shapes:
        preview = top.GetPath().AppendChild(PREVIEW)
        _author_preview(stage, model, template, preview)
    del stage
    if preview_shapes:
        # Added at the Sdf level with no stage open: the relative path resolves against the
        # output file's folder, which an in-memory stage cannot know.
        layer.GetPrimAtPath(preview).referenceList.Prepend(Sdf.Reference(rel, Sdf.Path(f"/{template.name}")))
        _author_preview_extent(layer, preview, template_path, template.name)
    return layer


def _author_preview_extent(layer: Sdf.Layer, preview: Sdf.Path, template_path, template_name: str) -> None:
    """The Preview SkelRoot's extent: UsdSkel's extent of the referenced template's SkelRoot.

    Computed on the template file itself, because the model layer is not saved yet and its
    relative reference cannot resolve; the Preview adds only blend shapes at weight 0, which
    UsdSkel's extent does not see.
    """
    tstage = stage_io.open_stage(template_path)
    troot = tstage.GetPrimAtPath(f"/{template_name}")
    if not troot:
        return
    boundable = UsdGeom.Boundable(troot)
    ext = boundable.ComputeExtentFromPlugins(boundable, Usd.TimeCode.Default())
    if ext is None or not len(ext):
        return
    spec = layer.GetPrimAtPath(preview)
    attr = Sdf.AttributeSpec(spec, UsdGeom.Tokens.extent, Sdf.ValueTypeNames.Float3Array)
    attr.default = ext


def _author_preview(stage, model: BodyShapeModel, template: Template, path: Sdf.Path) -> None:
    """A SkelRoot referencing the template, with the model's displacement shapes as BlendShapes."""
    root = UsdSkel.Root.Define(stage, path)
    mesh_path = root.GetPath().AppendChild(skel_io.MESH_NAME)
    shapes = {}
    pca = model.pca_
    n = template.n_vertices
    for g in pca.groups_:
        if g.component != "displacements" or g.axis is None:
            continue
        mean = np.zeros((n, 3))
        mean[:, g.axis] = pca.means_[g.name]
        shapes[f"displacement_mean_{'xyz'[g.axis]}"] = mean
        for i, comp in enumerate(pca.components_[g.name]):
            o = np.zeros((n, 3))
            o[:, g.axis] = comp * np.sqrt(pca.explained_variance_[g.name][i])  # one SD per unit weight
            shapes[f"{g.name}_{i}"] = o
    for p, offsets in model.shape_per_unit(template).items():
        shapes[f"per_unit_{p}"] = offsets
    names = sorted(shapes)
    targets = []
    container = UsdGeom.Scope.Define(stage, mesh_path.AppendChild(skel_io.BLEND_SHAPES)).GetPath()
    for name in names:
        bs = UsdSkel.BlendShape.Define(stage, container.AppendChild(name))
        bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(shapes[name], dtype=np.float32)))
        targets.append(bs.GetPath())
    mesh = stage.OverridePrim(mesh_path)
    binding = UsdSkel.BindingAPI(mesh)
    binding.CreateBlendShapesAttr(Vt.TokenArray(names))
    binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    skel_path = root.GetPath().AppendChild(skel_io.SKELETON_NAME)
    anim = UsdSkel.Animation.Define(stage, skel_path.AppendChild("Sliders"))
    anim.CreateBlendShapesAttr(Vt.TokenArray(names))
    anim.CreateBlendShapeWeightsAttr(Vt.FloatArray(len(names)))
    skel = stage.OverridePrim(skel_path)
    UsdSkel.BindingAPI.Apply(skel).CreateAnimationSourceRel().SetTargets([anim.GetPath()])


def write_model(model: BodyShapeModel, template: Template, template_path, out_path, preview_shapes: bool = True):
    """Write the model asset atomically."""
    out_path = stage_io.check_output_path(out_path)
    return stage_io.save_layer(build_model_layer(model, template, template_path, out_path, preview_shapes), out_path)


def find_model_prim(stage: Usd.Stage):
    """The BodyShapeModel prim: under the defaultPrim (current layout) or the defaultPrim itself
    (files written before the layout had an Xform root); None when there is none."""
    top = stage.GetDefaultPrim()
    if not top:
        return None
    if top.IsA("BodyShapeModel"):
        return top
    child = top.GetChild(MODEL)
    if child and child.IsA("BodyShapeModel"):
        return child
    found = [c for c in top.GetChildren() if c.IsA("BodyShapeModel")]
    return found[0] if len(found) == 1 else None


def read_model(path) -> tuple:
    """-> (BodyShapeModel, template path (resolved, may not exist), template checksum)."""
    require_schema()
    # The Preview prim references the template, which may have moved (--template then names it);
    # populating only the model prim keeps that reference, and the template's 7 MB of text, from
    # being composed at all (64 ms -> 0.3 ms). Older files, with the model at the defaultPrim, and
    # files that do not compose in that shape are opened whole.
    top = stage_io.default_prim_name(path)
    stage = prim = None
    if top and Sdf.Path.IsValidIdentifier(top):
        masked = f"/{top}/{MODEL}"
        stage = stage_io.open_stage(path, allow_composition_errors=True, mask=[masked])
        prim = find_model_prim(stage)
        if prim is None or str(prim.GetPath()) != masked:
            stage = prim = None
    if stage is None:
        stage = stage_io.open_stage(path, allow_composition_errors=True)
        prim = find_model_prim(stage)
    if prim is None:
        stage_io.check_composition(stage, path)  # a broken arc, not a wrong file, is then the cause
        raise UsdFormatError(f"{path}: no BodyShapeModel at the defaultPrim or under it "
                             f"(expected a model from `usdbody fit`)")
    data = stage.GetPrimAtPath(prim.GetPath().AppendChild(DATA))
    if not data:
        raise UsdFormatError(f"{path}: {prim.GetPath()} has no {DATA} child")
    d = {}
    for attr in data.GetAttributes():
        name = attr.GetName()
        if name.startswith(PREFIX):
            try:
                d[name[len(PREFIX):].replace(":", "/")] = _read_value(attr)
            except UsdFormatError as exc:
                raise UsdFormatError(f"{path}: {exc}") from None
    try:
        model = BodyShapeModel.from_arrays(d)
    except KeyError as exc:
        raise UsdFormatError(f"{path}: model data lacks {exc.args[0]!r}") from None
    except (ValueError, TypeError, IndexError) as exc:
        raise UsdFormatError(f"{path}: model data is inconsistent ({exc})") from None
    asset = prim.GetAttribute("usdBody:template").Get()
    tpath = (Path(path).resolve().parent / asset.path).resolve() if asset and asset.path else None
    return model, tpath, str(prim.GetAttribute("usdBody:templateChecksum").Get())
