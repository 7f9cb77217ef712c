"""Validation: USD's own validators (pxr.UsdValidation) plus the project's UsdSkel rules."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, UsdValidation

from . import stage as stage_io

ERROR, WARNING = "error", "warning"
WEIGHT_SUM_TOLERANCE = 1e-5  # jointWeights are float32 in USD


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


RULES: list[Rule] = []


def rule(description: str):
    def register(fn):
        RULES.append(Rule(fn.__name__, description, fn))
        return fn

    return register


def _f(name, path, message, severity=ERROR):
    return Finding(name, severity, str(path), message)


@rule("The stage names a defaultPrim, an upAxis and metersPerUnit.")
def stage_metadata(stage):
    out = []
    layer = stage.GetRootLayer()
    if not layer.defaultPrim or not stage.GetDefaultPrim():
        out.append(_f("stage_metadata", "/", "no valid defaultPrim"))
    if not stage.HasAuthoredMetadata(UsdGeom.Tokens.upAxis):
        out.append(_f("stage_metadata", "/", "upAxis is not authored"))
    if not stage.HasAuthoredMetadata(UsdGeom.Tokens.metersPerUnit):
        out.append(_f("stage_metadata", "/", "metersPerUnit is not authored"))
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


def _usd_validators(stage) -> list:
    registry = UsdValidation.ValidationRegistry()
    validators = [v for v in registry.GetOrLoadAllValidators()
                  # These need package or material context that body assets do not have.
                  if not str(v.GetMetadata().name).startswith(("usdUtilsValidators:Usdz", "usdUtilsValidators:RootPackage"))]
    out = []
    for e in UsdValidation.ValidationContext(validators).Validate(stage):
        if e.HasNoError():
            continue
        sites = [str(s.GetPrim().GetPath()) if s.IsPrim() else (str(s.GetProperty().GetPath()) if s.IsProperty() else "/")
                 for s in e.GetSites()] or ["/"]
        sev = ERROR if e.GetType() == UsdValidation.ValidationErrorType.Error else WARNING
        out.append(Finding(str(e.GetValidator().GetMetadata().name), sev, sites[0], e.GetMessage()))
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
