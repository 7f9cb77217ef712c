"""Validation: USD's own validators (pxr.UsdValidation) plus the project's UsdSkel rules."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, UsdValidation, Vt

from . import stage as stage_io

ERROR, WARNING = "error", "warning"
WEIGHT_SUM_TOLERANCE = 1e-5  # jointWeights are float32 in USD
EXTENT_TOLERANCE = 1e-5  # relative to the extent's diagonal; extents and points are float32
SINGULAR_DET = 1e-12
REST_BIND_TOLERANCE = 1e-4  # per matrix entry, rest pose composed to skeleton space vs bindTransforms


@dataclass(frozen=True)
class Finding:
    rule: str
    severity: str
    path: str
    message: str
    variant: str = ""

    def __str__(self) -> str:
        where = f"{self.path} [{self.variant}]" if self.variant else self.path
        return f"{self.severity.upper()}: {where}: {self.message} ({self.rule})"


@dataclass(frozen=True)
class Rule:
    name: str
    description: str
    check: Callable[[Usd.Stage], list]
    per_variant: bool = True  # False: the rule reads the layers, not the composed stage, so one pass is enough


RULES: list[Rule] = []


def rule(description: str, per_variant: bool = True):
    def register(fn):
        RULES.append(Rule(fn.__name__, description, fn, per_variant))
        return fn

    return register


def _f(name, path, message, severity=ERROR):
    return Finding(name, severity, str(path), message)


@rule("The stage names a defaultPrim, an upAxis and a positive metersPerUnit.")
def stage_metadata(stage):
    out = []
    layer = stage.GetRootLayer()
    if not layer.defaultPrim or not stage.GetDefaultPrim():
        out.append(_f("stage_metadata", "/", "no valid defaultPrim"))
    if not stage.HasAuthoredMetadata(UsdGeom.Tokens.upAxis):
        out.append(_f("stage_metadata", "/", "upAxis is not authored"))
    if not stage.HasAuthoredMetadata(UsdGeom.Tokens.metersPerUnit):
        out.append(_f("stage_metadata", "/", "metersPerUnit is not authored"))
    else:
        mpu = UsdGeom.GetStageMetersPerUnit(stage)
        if not (np.isfinite(mpu) and mpu > 0):
            out.append(_f("stage_metadata", "/", f"metersPerUnit is {mpu:g}; expected a positive number"))
    return out


def _skeletons(stage):
    return [UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]


@rule("A Skeleton has as many bindTransforms and restTransforms as joints.")
def joint_transform_counts(stage):
    out = []
    for skel in _skeletons(stage):
        n = len(skel.GetJointsAttr().Get() or [])
        nb = len(skel.GetBindTransformsAttr().Get() or [])
        rest = skel.GetRestTransformsAttr()
        nr = len(rest.Get() or [])
        if nb != n:
            out.append(_f("joint_transform_counts", skel.GetPath(), f"{nb} bindTransforms for {n} joints"))
        if not rest.HasAuthoredValue():
            out.append(_f("joint_transform_counts", skel.GetPath(),
                          "no restTransforms: skinning fails without an animation", WARNING))
        elif nr != n:
            out.append(_f("joint_transform_counts", skel.GetPath(), f"{nr} restTransforms for {n} joints"))
    return out


@rule("Leaf joint names are unique (Blender names bones and vertex groups by them).")
def unique_joint_leaves(stage):
    out = []
    for skel in _skeletons(stage):
        leaves = [str(j).rsplit("/", 1)[-1] for j in skel.GetJointsAttr().Get() or []]
        dupes = sorted({x for x in leaves if leaves.count(x) > 1})
        if dupes:
            out.append(_f("unique_joint_leaves", skel.GetPath(), f"repeated joint leaf names {dupes[:5]}"))
    return out


def _skinned_meshes(stage):
    for p in stage.Traverse():
        if p.IsA(UsdGeom.Mesh) and p.HasAPI(UsdSkel.BindingAPI):
            b = UsdSkel.BindingAPI(p)
            if b.GetJointIndicesPrimvar().IsDefined():
                yield p, b


def _n_joints_for(stage, binding) -> int | None:
    joints = binding.GetJointsAttr().Get() if binding.GetJointsAttr() else None
    if joints:
        return len(joints)
    targets = binding.GetSkeletonRel().GetForwardedTargets() if binding.GetSkeletonRel() else []
    prim = stage.GetPrimAtPath(targets[0]) if targets else None
    if not prim:
        # The binding may be inherited from an ancestor.
        skel = binding.GetInheritedSkeleton()
        prim = skel.GetPrim() if skel else None
    if prim and prim.IsA(UsdSkel.Skeleton):
        return len(UsdSkel.Skeleton(prim).GetJointsAttr().Get() or [])
    return None


@rule("Joint influence indices are in range of the bound skeleton's joints.")
def influence_indices(stage):
    out = []
    for prim, b in _skinned_meshes(stage):
        ji = np.array(b.GetJointIndicesPrimvar().Get() or [], dtype=np.int64)
        n = _n_joints_for(stage, b)
        if n is None:
            out.append(_f("influence_indices", prim.GetPath(), "skinned mesh is bound to no Skeleton"))
            continue
        bad = (ji < 0) | (ji >= n)
        if bad.any():
            out.append(_f("influence_indices", prim.GetPath(),
                          f"{int(bad.sum())} joint indices outside [0, {n - 1}]"))
    return out


@rule("Joint weights are finite, non-negative, sum to 1 per vertex, and match the indices and points.")
def influence_weights(stage):
    out = []
    for prim, b in _skinned_meshes(stage):
        ipv, wpv = b.GetJointIndicesPrimvar(), b.GetJointWeightsPrimvar()
        k = ipv.GetElementSize()
        ji = np.array(ipv.Get() or [], dtype=np.int64)
        jw = np.array(wpv.Get() or [], dtype=np.float64)
        if wpv.GetElementSize() != k:
            out.append(_f("influence_weights", prim.GetPath(),
                          f"jointWeights elementSize {wpv.GetElementSize()} != jointIndices elementSize {k}"))
            continue
        if jw.size != ji.size:
            out.append(_f("influence_weights", prim.GetPath(), f"{jw.size} weights for {ji.size} indices"))
            continue
        n_points = len(UsdGeom.Mesh(prim).GetPointsAttr().Get() or [])
        if ipv.GetInterpolation() == UsdGeom.Tokens.vertex and ji.size != n_points * k:
            out.append(_f("influence_weights", prim.GetPath(),
                          f"{ji.size} influences for {n_points} points x elementSize {k}"))
            continue
        if not np.isfinite(jw).all():
            out.append(_f("influence_weights", prim.GetPath(), "non-finite joint weights"))
            continue
        if (jw < 0).any():
            out.append(_f("influence_weights", prim.GetPath(), f"{int((jw < 0).sum())} negative joint weights"))
        sums = jw.reshape(-1, k).sum(axis=1) if k else jw
        off = np.abs(sums - 1.0) > WEIGHT_SUM_TOLERANCE
        if off.any():
            worst = int(np.argmax(np.abs(sums - 1.0)))
            out.append(_f("influence_weights", prim.GetPath(),
                          f"{int(off.sum())} vertices' weights do not sum to 1 (vertex {worst}: {sums[worst]:.6g})"))
    return out


@rule("Every Mesh and SkelRoot has an authored extent.")
def extents(stage):
    out = []
    for p in stage.Traverse():
        if p.IsA(UsdGeom.Mesh) or p.IsA(UsdSkel.Root):
            if not UsdGeom.Boundable(p).GetExtentAttr().HasAuthoredValue():
                out.append(_f("extents", p.GetPath(), "no extent authored", WARNING))
    return out


def _prims(stage, schema):
    return [p for p in stage.Traverse() if p.IsA(schema)]


def _values(attr, dtype=np.float64) -> np.ndarray | None:
    """The attribute's default value as an array, or None when it has none."""
    value = attr.Get() if attr and attr.HasAuthoredValue() else None
    return None if value is None else np.asarray(value, dtype=dtype)


def _joint_problems(joints) -> list:
    """Why a Skeleton's joints tokens are not a valid, parent-first hierarchy of relative prim paths."""
    tokens = [str(j) for j in joints]
    problems = []
    for i, t in enumerate(tokens):
        if not t or t.startswith("/") or not all(Sdf.Path.IsValidIdentifier(e) for e in t.split("/")):
            problems.append(f"joint {i} {t!r} is not a relative path of identifiers")
    if problems:
        return problems
    index = {t: i for i, t in enumerate(tokens)}
    for i, t in enumerate(tokens):
        parent = str(Sdf.Path(t).GetParentPath())
        if parent in ("", "."):
            continue
        if parent not in index:
            problems.append(f"joint {i} {t!r}: its parent {parent!r} is not in joints")
        elif index[parent] > i:
            problems.append(f"joint {i} {t!r}: its parent {parent!r} comes later (joint {index[parent]})")
    ok, why = UsdSkel.Topology(Vt.TokenArray(tokens)).Validate()
    if not ok and not problems:
        problems.append(why)
    return problems


@rule("Skeleton joints are relative paths of identifiers (no 'pelvis.L'), each joint's parent listed before it.")
def joint_paths(stage):
    out = []
    for skel in _skeletons(stage):
        problems = _joint_problems(skel.GetJointsAttr().Get() or [])
        if problems:
            more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
            out.append(_f("joint_paths", skel.GetPath(), "; ".join(problems[:3]) + more))
    return out


@rule("Skeleton bindTransforms and restTransforms are finite and invertible; restTransforms composed down "
      "the hierarchy give the bindTransforms (warning).")
def bind_transforms_invertible(stage):
    out = []
    for skel in _skeletons(stage):
        joints = [str(j) for j in skel.GetJointsAttr().Get() or []]
        bind = _values(skel.GetBindTransformsAttr())
        if bind is None or bind.shape != (len(joints), 4, 4) or not len(joints):
            continue  # joint_transform_counts reports it
        finite = np.isfinite(bind).all(axis=(1, 2))
        det = np.zeros(len(bind))
        det[finite] = np.linalg.det(bind[finite])
        bad = np.flatnonzero(~finite | (np.abs(det) <= SINGULAR_DET))
        if bad.size:
            names = [joints[i] for i in bad[:3]]
            out.append(_f("bind_transforms_invertible", skel.GetPath(),
                          f"{bad.size} bindTransforms are non-finite or singular (|det| <= {SINGULAR_DET:g}): {names}"))
            continue
        rest = _values(skel.GetRestTransformsAttr())
        if rest is not None and rest.shape == bind.shape:
            bad = np.flatnonzero(~_invertible(rest))
            if bad.size:
                names = [joints[i] for i in bad[:3]]
                out.append(_f("bind_transforms_invertible", skel.GetPath(),
                              f"{bad.size} restTransforms are non-finite or singular: {names}"))
                continue
        if rest is None or rest.shape != bind.shape or _joint_problems(joints):
            continue
        parents = UsdSkel.Topology(Vt.TokenArray(joints)).GetParentIndices()
        world = np.empty_like(rest)
        for j, p in enumerate(parents):
            world[j] = rest[j] if p < 0 else rest[j] @ world[p]  # row vectors: local, then the parent's
        err = np.abs(world - bind).max(axis=(1, 2))
        off = np.flatnonzero(err > REST_BIND_TOLERANCE)
        if off.size:
            worst = int(np.argmax(err))
            out.append(_f("bind_transforms_invertible", skel.GetPath(),
                          f"restTransforms composed through the hierarchy differ from bindTransforms for "
                          f"{off.size} joints (worst {joints[worst]!r}: {err[worst]:.3g})", WARNING))
    return out


def _invertible(m: np.ndarray) -> np.ndarray:
    """m : (n, 4, 4) -> (n,) bool: finite, with |det| of the 3x3 part above SINGULAR_DET."""
    finite = np.isfinite(m).all(axis=(1, 2))
    det = np.zeros(len(m))
    det[finite] = np.linalg.det(m[finite][:, :3, :3])
    return finite & (np.abs(det) > SINGULAR_DET)


@rule("A skinned Mesh's geomBindTransform is finite and invertible.")
def geom_bind_transform(stage):
    out = []
    for prim, b in _skinned_meshes(stage):
        m = _values(b.GetGeomBindTransformAttr())
        if m is not None and not _invertible(m.reshape(1, 4, 4))[0]:
            out.append(_f("geom_bind_transform", prim.GetPath(),
                          f"geomBindTransform {m.tolist()} is non-finite or singular; skinning divides by it"))
    return out


@rule("Mesh faceVertexCounts are 3 or more and add up to faceVertexIndices, which are in range of the points.")
def face_indices(stage):
    out = []
    for p in _prims(stage, UsdGeom.Mesh):
        mesh = UsdGeom.Mesh(p)
        counts = _values(mesh.GetFaceVertexCountsAttr(), np.int64)
        idx = _values(mesh.GetFaceVertexIndicesAttr(), np.int64)
        pts = mesh.GetPointsAttr().Get()
        if counts is None or idx is None or pts is None:
            continue
        n = len(pts)
        if (counts < 3).any() or int(counts.sum()) != len(idx):
            out.append(_f("face_indices", p.GetPath(), f"faceVertexCounts sum to {int(counts.sum())} for "
                                                       f"{len(idx)} faceVertexIndices (or a face has < 3 corners)"))
        bad = (idx < 0) | (idx >= n)
        if bad.any():
            out.append(_f("face_indices", p.GetPath(), f"{int(bad.sum())} faceVertexIndices outside [0, {n - 1}] "
                                                       f"(first {int(idx[bad][0])} at {int(np.argmax(bad))})"))
    return out


@rule("A skinned Mesh's points span at least 1 mm along every axis and lie within 1e5 m of the origin "
      "(a body, not a point, line, plane or corrupt data).")
def skinned_body_extent(stage):
    from ..rigcheck import MAX_COORDINATE, MIN_BODY_SIZE

    out = []
    for prim, _ in _skinned_meshes(stage):
        pts = _values(UsdGeom.Mesh(prim).GetPointsAttr())
        if pts is None or pts.ndim != 2 or not len(pts) or not np.isfinite(pts).all():
            continue  # finite_points reports non-finite values
        span = pts.max(axis=0) - pts.min(axis=0)
        if (span < MIN_BODY_SIZE).any():
            out.append(_f("skinned_body_extent", prim.GetPath(), f"points span {np.round(span, 6).tolist()} along "
                                                                 f"x, y, z: a degenerate body"))
        elif np.abs(pts).max() > MAX_COORDINATE:
            out.append(_f("skinned_body_extent", prim.GetPath(), f"a point lies {np.abs(pts).max():.3g} units from "
                                                                 f"the origin"))
    return out


@rule("Mesh points and BlendShape offsets are finite.")
def finite_points(stage):
    out = []
    for p in stage.Traverse():
        if p.IsA(UsdGeom.Mesh):
            attrs = [UsdGeom.Mesh(p).GetPointsAttr()]
        elif p.IsA(UsdSkel.BlendShape):
            bs = UsdSkel.BlendShape(p)
            attrs = [bs.GetOffsetsAttr(), bs.GetNormalOffsetsAttr()]
        else:
            continue
        for attr in attrs:
            v = _values(attr)
            if v is None or not v.size:
                continue
            bad = np.flatnonzero(~np.isfinite(v.reshape(len(v), -1)).all(axis=1))
            if bad.size:
                out.append(_f("finite_points", attr.GetPath(),
                              f"{bad.size} non-finite values (first at index {int(bad[0])})"))
    return out


@rule("A Mesh's authored extent contains all its points (warning).")
def extent_bounds_points(stage):
    out = []
    for p in _prims(stage, UsdGeom.Mesh):
        mesh = UsdGeom.Mesh(p)
        ext, pts = _values(mesh.GetExtentAttr()), _values(mesh.GetPointsAttr())
        if ext is None or pts is None or not len(pts) or not np.isfinite(pts).all():
            continue
        if ext.shape != (2, 3) or not np.isfinite(ext).all():
            out.append(_f("extent_bounds_points", p.GetPath(), f"malformed extent {ext.tolist()}", WARNING))
            continue
        tol = EXTENT_TOLERANCE * max(float(np.linalg.norm(ext[1] - ext[0])), 1e-6)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        if (lo < ext[0] - tol).any() or (hi > ext[1] + tol).any():
            outside = int(((pts < ext[0] - tol) | (pts > ext[1] + tol)).any(axis=1).sum())
            out.append(_f("extent_bounds_points", p.GetPath(),
                          f"{outside} points outside the authored extent {ext.tolist()} "
                          f"(points span {lo.tolist()} to {hi.tolist()})", WARNING))
    return out


def _blend_shape_meshes(stage) -> dict:
    """BlendShape path -> the number of points of the Mesh that targets it."""
    n = {}
    for p in _prims(stage, UsdGeom.Mesh):
        rel = UsdSkel.BindingAPI(p).GetBlendShapeTargetsRel() if p.HasAPI(UsdSkel.BindingAPI) else None
        targets = rel.GetForwardedTargets() if rel else []
        if targets:
            count = len(UsdGeom.Mesh(p).GetPointsAttr().Get() or [])
            for t in targets:
                n.setdefault(t, count)
    return n


@rule("A BlendShape has one offset per pointIndices entry (per mesh point when pointIndices is not authored), "
      "pointIndices in range of the mesh's points.")
def blend_shape_offsets(stage):
    out = []
    shapes = _prims(stage, UsdSkel.BlendShape)
    n_points = _blend_shape_meshes(stage) if shapes else {}
    for p in shapes:
        bs = UsdSkel.BlendShape(p)
        offsets = bs.GetOffsetsAttr().Get()
        n_off = len(offsets) if offsets is not None else 0
        n = n_points.get(p.GetPath())
        if n is None:  # not targeted: the enclosing Mesh, if any
            anc = p.GetParent()
            while anc and not anc.IsPseudoRoot() and not anc.IsA(UsdGeom.Mesh):
                anc = anc.GetParent()
            n = len(UsdGeom.Mesh(anc).GetPointsAttr().Get() or []) if anc and anc.IsA(UsdGeom.Mesh) else None
        normals = bs.GetNormalOffsetsAttr().Get() if bs.GetNormalOffsetsAttr().HasAuthoredValue() else None
        if normals is not None and len(normals) != n_off:
            out.append(_f("blend_shape_offsets", p.GetPath(), f"{len(normals)} normalOffsets for {n_off} offsets"))
        idx = _values(bs.GetPointIndicesAttr(), np.int64)
        if idx is not None:
            if len(idx) != n_off:
                out.append(_f("blend_shape_offsets", p.GetPath(), f"{n_off} offsets for {len(idx)} pointIndices"))
            bad = (idx < 0) | (idx >= n) if n is not None else idx < 0
            if bad.any():
                rng = f"[0, {n - 1}]" if n is not None else "[0, ...)"
                out.append(_f("blend_shape_offsets", p.GetPath(),
                              f"{int(bad.sum())} pointIndices outside {rng} (first {int(idx[bad][0])})"))
        elif n is not None and n_off != n:
            out.append(_f("blend_shape_offsets", p.GetPath(),
                          f"{n_off} offsets for a mesh of {n} points and no pointIndices"))
    return out


def _has_opinion(layer, spec) -> bool:
    """A property spec that authors a value: a default or time samples, or relationship targets."""
    if isinstance(spec, Sdf.AttributeSpec):
        return spec.HasDefaultValue() or layer.GetNumTimeSamplesForPath(spec.path) > 0
    if isinstance(spec, Sdf.RelationshipSpec):
        t = spec.targetPathList
        return bool(t.isExplicit or t.prependedItems or t.appendedItems or t.addedItems or t.deletedItems)
    return False


def _variant_properties(prim_spec, label="", out=None) -> list:
    """(variant label, property spec) for every property authored inside a variant, nested ones included."""
    out = [] if out is None else out
    if label:
        out.extend((label, prop) for prop in prim_spec.properties)
    for vs_name, vset in prim_spec.variantSets.items():
        for v_name, variant in vset.variants.items():
            sel = f"{vs_name}={v_name}"
            _variant_properties(variant.primSpec, f"{label}, {sel}" if label else sel, out)
    for child in prim_spec.nameChildren:
        _variant_properties(child, label, out)
    return out


@rule("No property authored inside a variant is also authored outside it in the root layer "
      "(the outside opinion is stronger, so the variant's would be ignored).", per_variant=False)
def variant_overridden(stage):
    out = []
    layer = stage.GetRootLayer()
    for label, prop in _variant_properties(layer.pseudoRoot):
        outside = prop.path.StripAllVariantSelections()
        spec = layer.GetPropertyAtPath(outside)
        if spec and _has_opinion(layer, spec) and _has_opinion(layer, prop):
            out.append(Finding("variant_overridden", ERROR, str(outside),
                               f"authored in variant {label} and also outside it; the opinion outside the "
                               f"variant wins, so the variant's value is ignored", label))
    return out


def _bodies_for_plausibility(stage):
    """(prim path, points (n, 3) metres Y-up, faces or None, sex or None) of every body usdbody would read."""
    from ..errors import UsdBodyError
    from . import examples as examples_io
    from . import skel as skel_io

    if examples_io.is_example_set(stage):
        try:
            bodies = examples_io.examples_from_stage(stage)
            faces = examples_io.topology_from_stage(stage)
        except UsdBodyError:
            return []  # other rules report what is wrong with the set
        root = stage.GetDefaultPrim().GetPath()
        return [(root.AppendChild(examples_io.identifier(n)), p, faces, s)
                for n, p, s in zip(bodies.names, bodies.points, bodies.sexes)]
    out = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdSkel.Root):
            continue
        try:
            t = skel_io.template_from_prim(stage, prim)
        except UsdBodyError:
            continue  # not a body usdbody reads (no skinned mesh...): the skeleton rules speak for it
        sex = dict(t.info).get("sex")
        out.append((prim.GetPath(), t.points, (t.face_vertex_counts, t.face_vertex_indices),
                    sex if sex in ("female", "male") else None))
    return out


@rule("A body (SkelRoot with a skinned mesh, or a correspondence-set entry) is a plausible human as usdbody "
      "reads it: 0.5-2.5 m tall along +Y, longest along Y, girths and fat % in physical ranges (warning).")
def plausible_body(stage):
    from ..errors import UsdBodyError
    from ..plausibility import body_problem

    out = []
    for path, points, faces, sex in _bodies_for_plausibility(stage):
        try:
            why = body_problem(points, sex=sex or "female", counts=faces[0], indices=faces[1])
        except UsdBodyError as exc:
            why = str(exc)
        if why and sex is None and "body fat" in why:
            why = None  # without a recorded sex the fat equation is a guess: only girths count
        if why:
            out.append(_f("plausible_body", path, f"as usdbody reads it, the body {why}", WARNING))
    return out


def _usd_validators(stage) -> list:
    registry = UsdValidation.ValidationRegistry()
    validators = [v for v in registry.GetOrLoadAllValidators()
                  # These need package or material context that body assets do not have.
                  if not str(v.GetMetadata().name).startswith(("usdUtilsValidators:Usdz", "usdUtilsValidators:RootPackage"))]
    out = []
    with stage_io.quiet_usd():  # USD's validators may print C++ diagnostics of their own
        errors = UsdValidation.ValidationContext(validators).Validate(stage)
    for e in errors:
        if e.HasNoError():
            continue
        sites = [str(s.GetPrim().GetPath()) if s.IsPrim() else (str(s.GetProperty().GetPath()) if s.IsProperty() else "/")
                 for s in e.GetSites()] or ["/"]
        sev = ERROR if e.GetType() == UsdValidation.ValidationErrorType.Error else WARNING
        try:
            message = e.GetMessage()
        except UnicodeDecodeError:  # USD quotes the file's bytes, which need not be UTF-8
            message = "(USD's message quotes bytes that are not UTF-8 text)"
        out.append(Finding(str(e.GetValidator().GetMetadata().name), sev, sites[0], message))
    return out


def _variant_selections(stage):
    """Every (prim path, variant set, variant) on the defaultPrim's subtree."""
    root = stage.GetDefaultPrim()
    found = []
    if not root:
        return found
    for prim in Usd.PrimRange(root):
        for vs_name in prim.GetVariantSets().GetNames():
            for v in prim.GetVariantSets().GetVariantSet(vs_name).GetVariantNames():
                found.append((prim.GetPath(), vs_name, v))
    return found


def validate_stage(stage: Usd.Stage, all_variants: bool = True) -> list:
    """All findings for the stage as composed, then for each variant switched in turn."""
    findings = _usd_validators(stage)
    for r in RULES:
        findings.extend(r.check(stage))
    if all_variants:
        for path, vs_name, v in _variant_selections(stage):
            session = stage.GetSessionLayer()
            with Usd.EditContext(stage, session):
                stage.GetPrimAtPath(path).GetVariantSets().GetVariantSet(vs_name).SetVariantSelection(v)
            try:
                for r in RULES:
                    if not r.per_variant:
                        continue
                    for f in r.check(stage):
                        findings.append(Finding(f.rule, f.severity, f.path, f.message, f"{vs_name}={v}"))
            finally:
                session.Clear()
    unique = []
    seen = set()
    for f in findings:
        key = (f.rule, f.severity, f.path, f.message, f.variant)
        if key not in seen:
            seen.add(key)
            unique.append(f)
    return unique


def validate_file(path, all_variants: bool = True) -> list:
    """Findings for the USD file at ``path``."""
    return validate_stage(stage_io.open_stage(path), all_variants)
