"""Bodies from any input a command accepts: rigged assets, variant assets, correspondence sets, mesh files."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from ..errors import InputError, ParameterError, UsdFormatError
from ..types import SEXES, Template
from . import examples as examples_io
from . import skel as skel_io
from . import stage as stage_io

DEFAULT_VARIANT_SET = "bodyShape"


@dataclass(frozen=True, eq=False)
class LoadedBody:
    """One body read from a file.

    points : (n_vertices, 3) float64 metres Y-up, dress pose
    rigged : the body's own Template when the input was a UsdSkel asset, else None
    """

    name: str
    sex: str
    points: np.ndarray
    variant: str = ""
    rigged: Template | None = None
    provenance: dict = field(default_factory=dict)
    face_vertex_counts: np.ndarray | None = None
    face_vertex_indices: np.ndarray | None = None
    what: str = ""  # the body in messages: file, prim or body name, variant


def _sex(value, override, what):
    sex = override or (str(value) if value else "")
    if not sex:
        raise ParameterError(f"{what}: its sex is not recorded; pass --sex female or --sex male")
    if sex not in SEXES:
        raise ParameterError(f"{what}: sex {sex!r}, expected one of {', '.join(SEXES)}")
    return sex


VARIANT_ORDER = "usdBody:variantOrder"  # the variants in the order they were made


def ordered_variants(root: Usd.Prim, names) -> list:
    """``names`` in the order recorded in usdBody:variantOrder (original first), others after by name."""
    attr = root.GetAttribute(VARIANT_ORDER)
    recorded = [str(n) for n in attr.Get()] if attr and attr.HasAuthoredValue() else []
    rank = {n: i for i, n in enumerate(recorded)}
    return sorted(names, key=lambda n: (rank.get(n, len(rank)), n))


def variant_names(stage: Usd.Stage, root: Usd.Prim, variant_set: str = DEFAULT_VARIANT_SET) -> list:
    """The variant set's variants in the order they were made (usdBody:variantOrder), else by name."""
    vsets = root.GetVariantSets()
    if not vsets.HasVariantSet(variant_set):
        return []
    return ordered_variants(root, vsets.GetVariantSet(variant_set).GetVariantNames())


@contextlib.contextmanager
def variant_selected(stage: Usd.Stage, root: Usd.Prim, variant: str | None, variant_set: str = DEFAULT_VARIANT_SET):
    """Within the block the stage shows ``variant`` (None: as authored), selected in the session layer,
    which is cleared afterwards, so the file's own selection is untouched."""
    session = stage.GetSessionLayer()
    if variant is not None:
        with Usd.EditContext(stage, session):
            root.GetVariantSets().GetVariantSet(variant_set).SetVariantSelection(variant)
    try:
        yield
    finally:
        session.Clear()


def read_variant(stage: Usd.Stage, root: Usd.Prim, variant: str, variant_set: str = DEFAULT_VARIANT_SET) -> Template:
    """The template-like body of one variant, composed through a session-layer selection."""
    names = variant_names(stage, root, variant_set)
    if variant not in names:
        raise UsdFormatError(f"{stage.GetRootLayer().identifier}: {root.GetPath()} has no variant {variant!r} in "
                             f"{variant_set!r} (variants: {', '.join(names) or 'none'})")
    session = stage.GetSessionLayer()
    with Usd.EditContext(stage, session):
        root.GetVariantSets().GetVariantSet(variant_set).SetVariantSelection(variant)
    try:
        return skel_io.template_from_prim(stage, root)
    finally:
        session.Clear()


def _plain_mesh_prim(stage: Usd.Stage, prim_path: str | None):
    """The Mesh to read as an unrigged body: the one ``prim_path`` names outside any SkelRoot, or,
    without ``prim_path``, the stage's only Mesh when it has no SkelRoot. None when not such a case."""
    if prim_path:
        p = stage.GetPrimAtPath(prim_path)
        if p and p.IsA(UsdGeom.Mesh) and not UsdSkel.Root.Find(p):
            return p
        return None
    if any(p.IsA(UsdSkel.Root) for p in stage.Traverse()):
        return None
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    return meshes[0] if len(meshes) == 1 else None


def _load_plain_mesh(stage: Usd.Stage, prim: Usd.Prim, template: Template | None, sex, what: str) -> LoadedBody:
    """A Mesh prim as a body: world-space points (its transforms applied) in metres, Y up."""
    mesh = UsdGeom.Mesh(prim)
    pts = mesh.GetPointsAttr().Get()
    if pts is None:
        raise UsdFormatError(f"{what}: the mesh has no points")
    # An unskinned mesh is where its transforms put it: any affine map keeps it a mesh.
    frame = stage_io.check_affine(stage_io.local_to_internal(stage, prim, what), what,
                                  "world transform (with the stage's units and up axis)")
    pts = stage_io.transform_points(np.asarray(pts, dtype=np.float64), frame)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int32)
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int32)
    if template is not None:
        skel_io.check_topology(template, pts, counts, indices, what)
    if not np.isfinite(pts).all():
        raise UsdFormatError(f"{what}: the mesh has non-finite points")
    attr = prim.GetAttribute("usdbody:sex")
    recorded = str(attr.Get()) if attr and attr.HasAuthoredValue() else None
    return LoadedBody(prim.GetName(), _sex(recorded, sex, what), pts, face_vertex_counts=counts,
                      face_vertex_indices=indices, what=what)


def bake_geom_bind(t: Template) -> Template:
    """The same skinned body with its points in skeleton space and an identity geomBindTransform.

    Bodies are measured, decomposed and modified in skeleton space (where the joints live), so a
    mesh authored in other units or axes through geomBindTransform must be brought there first.
    """
    g = np.asarray(t.geom_bind_transform, dtype=np.float64)
    if np.array_equal(g, np.eye(4)):
        return t
    return t.replace(points=t.points @ g[:3, :3] + g[3, :3], geom_bind_transform=np.eye(4))


CHECKS = ("full", "geometry", "none")


def guard(bodies: list, check: str, template: Template | None, hints=None) -> list:
    """Refuse (ImplausibleBodyError) the first LoadedBody that is not a plausible human, and return them.

    check : "full" (shape in space and measured girths and fat %), "geometry" (shape only: for
    commands that measure anyway and check the measurements themselves) or "none".
    """
    from .. import plausibility

    if check not in CHECKS:
        raise ParameterError(f"check {check!r}: expected one of {', '.join(CHECKS)}")
    if check == "none":
        return bodies
    for b in bodies:
        full = check == "full" and b.face_vertex_counts is not None
        plausibility.check_body(b.points, b.what, sex=b.sex if full else None,
                                counts=b.face_vertex_counts if full else None,
                                indices=b.face_vertex_indices if full else None,
                                hints=hints or plausibility.USD_INPUT,
                                reference=None if template is None else template.points)
    return bodies


def load_bodies(path, *, body: str | None = None, prim: str | None = None, template: Template | None = None,
                sex: str | None = None, variant: str | None = None, all_variants: bool = False,
                variant_set: str = DEFAULT_VARIANT_SET, mesh_scale: float = 1.0, mesh_up: str = "y",
                check: str = "full") -> list:
    """Every body a command should act on, as LoadedBody records, each checked by the plausibility guard.

    path : a template or rigged body, a variant asset (its selected variant, ``variant``, or each
        with ``all_variants``), a correspondence set (all bodies or ``body``), or an OBJ/PLY file
        in template order (needs ``template``; ``mesh_scale`` metres per file unit, ``mesh_up``).
    check : see :func:`guard`.
    """
    if check not in CHECKS:
        raise ParameterError(f"check {check!r}: expected one of {', '.join(CHECKS)}")
    from .. import plausibility

    hints = plausibility.MESH_OPTIONS if Path(path).suffix.lower() in (".obj", ".ply") else plausibility.USD_INPUT
    return guard(_load_bodies(path, body, prim, template, sex, variant, all_variants, variant_set, mesh_scale,
                              mesh_up), check, template, hints)


def _load_bodies(path, body, prim, template, sex, variant, all_variants, variant_set, mesh_scale, mesh_up):
    path = Path(path)
    if path.suffix.lower() in (".obj", ".ply"):
        if template is None:
            raise InputError(f"{path}: a mesh file needs --template to check its vertex order and faces")
        from ..meshfiles import read_mesh_points

        pts = read_mesh_points(path, template, scale=mesh_scale, up=mesh_up)
        return [LoadedBody(path.stem, _sex(None, sex, str(path)), pts, face_vertex_counts=template.face_vertex_counts,
                           face_vertex_indices=template.face_vertex_indices, what=str(path))]
    stage = stage_io.open_stage(path)
    if examples_io.is_example_set(stage):
        if variant or all_variants:
            raise InputError(f"{path}: a correspondence set has no variants")
        if prim:
            if body:
                raise InputError(f"{path}: give --body or --prim, not both")
            p = stage.GetPrimAtPath(prim)
            if not p or p.GetParent() != stage.GetDefaultPrim() or not p.IsA(UsdGeom.Mesh):
                raise UsdFormatError(f"{path}: {prim} is not a body of this correspondence set")
            a = p.GetAttribute("usdbody:name")
            body = str(a.Get()) if a and a.HasAuthoredValue() else p.GetName()
        bodies = examples_io.examples_from_stage(stage, template, [body] if body else None)
        counts, indices = examples_io.topology_from_stage(stage)
        return [LoadedBody(n, _sex(s, sex, f"{path}:{n}"), bodies.points[i], provenance=dict(bodies.provenance[i]),
                           face_vertex_counts=counts, face_vertex_indices=indices, what=f"{path}:{n}")
                for i, (n, s) in enumerate(zip(bodies.names, bodies.sexes))]
    if body:
        raise InputError(f"{path}: --body names a body of a correspondence set; this file is a rigged asset "
                         f"(use --prim for a prim path)")
    plain = _plain_mesh_prim(stage, prim)
    if plain is not None:
        if variant or all_variants:
            raise InputError(f"{path}: {plain.GetPath()} is a plain mesh; it has no body-shape variants")
        return [_load_plain_mesh(stage, plain, template, sex, f"{path}:{plain.GetPath()}")]
    root = skel_io.find_skel_root(stage, prim)
    names = variant_names(stage, root, variant_set)
    if (variant or all_variants) and not names:
        have = list(root.GetVariantSets().GetNames())
        raise UsdFormatError(f"{path}: {root.GetPath()} has no variant set {variant_set!r}"
                             + (f" (it has {', '.join(have)}; pass --variant-set)" if have else " (it has no variants)"))
    chosen = names if all_variants else ([variant] if variant else [None])
    out = []
    for v in chosen:
        t = bake_geom_bind(read_variant(stage, root, v, variant_set) if v else skel_io.template_from_prim(stage, root))
        if template is not None:
            skel_io.check_topology(template, t.points, t.face_vertex_counts, t.face_vertex_indices,
                                   f"{path}:{root.GetPath()}")
        what = f"{path}:{root.GetPath()}" + (f" variant {v}" if v else "")
        out.append(LoadedBody(root.GetName(), _sex(dict(t.info).get("sex"), sex, what), t.points,
                              variant=v or "", rigged=t, face_vertex_counts=t.face_vertex_counts,
                              face_vertex_indices=t.face_vertex_indices, what=what))
    return out
