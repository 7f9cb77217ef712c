"""Template and rigged-body assets <-> UsdSkel: one SkelRoot, one Skeleton, one skinned Mesh."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pxr import Gf, Kind, Sdf, Usd, UsdGeom, UsdSkel, Vt

from ..errors import TopologyError, UsdFormatError
from ..rigcheck import check_bind_transforms, check_template
from ..types import FrozenCache, JointRegressor, Rig, Template
from . import stage as stage_io

SKELETON_NAME = "Skeleton"
MESH_NAME = "Body"
BLEND_SHAPES = "BlendShapes"  # a Scope under the Mesh holding its BlendShape prims
SUBDIVISION_SCHEME = UsdGeom.Tokens.catmullClark
REGRESSOR_INDICES = "usdbody:jointRegressor:indices"
REGRESSOR_WEIGHTS = "usdbody:jointRegressor:weights"


def _matrix_array(m: np.ndarray) -> Vt.Matrix4dArray:
    return Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(m, dtype=np.float64))


def _extent(points: np.ndarray) -> Vt.Vec3fArray:
    p = np.asarray(points, dtype=np.float32)
    return Vt.Vec3fArray.FromNumpy(np.stack([p.min(axis=0), p.max(axis=0)]))


def _plain(value):
    """customData-safe copy of a mapping (nested dicts, str, numbers, lists)."""
    if isinstance(value, dict) or hasattr(value, "items"):
        return {str(k): _plain(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    if isinstance(value, (np.floating, float)):
        return float(value)
    if isinstance(value, (np.integer, int)) and not isinstance(value, bool):
        return int(value)
    return value


# --- authoring -----------------------------------------------------------------


def author_skeleton_static(skel: UsdSkel.Skeleton, rig: Rig) -> None:
    """Joint names: the part of a skeleton that never varies between body shapes."""
    skel.CreateJointsAttr(Vt.TokenArray(list(rig.joint_paths)))
    skel.CreateJointNamesAttr(Vt.TokenArray(list(rig.joint_names)))


def author_skeleton_pose(skel: UsdSkel.Skeleton, rig: Rig) -> None:
    """Bind and rest transforms: what a body shape changes."""
    skel.CreateBindTransformsAttr(_matrix_array(rig.bind_transforms))
    skel.CreateRestTransformsAttr(_matrix_array(rig.rest_transforms))


def author_mesh_static(mesh: UsdGeom.Mesh, template: Template) -> None:
    """Topology, UVs and the mesh's joint order, shared by every shape of the body.

    The body is declared a Catmull-Clark cage (MakeHuman's base mesh is an all-quad subdivision
    cage), so renderers derive normals from the skinned, blend-shaped surface: no authored normals
    go stale when a variant, a blend shape or the skeleton moves the points.
    """
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(template.face_vertex_counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(template.face_vertex_indices))
    mesh.CreateSubdivisionSchemeAttr(SUBDIVISION_SCHEME)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    if template.uvs is not None:
        author_st(mesh, template.uvs)
    # skel:joints is optional in UsdSkel, but glTF converters and game-engine importers rely on it.
    UsdSkel.BindingAPI.Apply(mesh.GetPrim()).CreateJointsAttr(Vt.TokenArray(list(template.rig.joint_paths)))


def unique_rows(a: np.ndarray) -> tuple:
    """np.unique(a, axis=0, return_inverse=True) of a (n, k) array: rows in lexicographic order,
    and (n,) indices into them. A stable lexsort, a tenth of np.unique's time on the body's UVs
    (which sorts the rows as structured records)."""
    a = np.asarray(a)
    order = np.lexsort(a.T[::-1])
    s = a[order]
    new = np.ones(len(s), dtype=bool)
    new[1:] = np.any(s[1:] != s[:-1], axis=1)
    inverse = np.empty(len(a), dtype=np.intp)
    inverse[order] = np.cumsum(new) - 1
    return s[new], inverse


def _read_st(st: UsdGeom.Primvar, n_corners: int, where: str) -> np.ndarray | None:
    """(n_corners, 2) float32 face-varying UVs, flattened through their indices; None when not authored.

    UsdGeom returns nothing when the indices point outside the values, and plain unpacking would
    then give a 0-d array; that, a count other than one per face corner, or non-finite values are
    refused in words."""
    if not st or not st.HasAuthoredValue():
        return None
    with stage_io.quiet_usd():
        flat = st.ComputeFlattened()
    uvs = np.array(flat, dtype=np.float32) if flat is not None else np.zeros((0,), np.float32)
    if uvs.ndim != 2 or uvs.shape[1] != 2 or not np.all(np.isfinite(uvs)):
        raise UsdFormatError(f"{where}: primvars:st cannot be read as finite 2-D texture coordinates "
                             f"(indices outside its values, or a corrupt array)")
    if len(uvs) != n_corners:
        raise UsdFormatError(f"{where}: primvars:st has {len(uvs)} values for {n_corners} face corners; "
                             f"expected faceVarying texture coordinates, one per corner")
    return uvs


def author_st(mesh: UsdGeom.Mesh, uvs: np.ndarray) -> None:
    """Face-varying ``primvars:st``, indexed when that stores fewer bytes.

    uvs : (n_face_vertices, 2) float32, one per entry of faceVertexIndices.
    """
    uvs = np.ascontiguousarray(uvs, dtype=np.float32)
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
    values, inverse = _unique_uvs(uvs)
    if values.nbytes + inverse.size * 4 < uvs.nbytes:
        st.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(values)))
        st.SetIndices(Vt.IntArray.FromNumpy(np.ascontiguousarray(inverse.reshape(-1), dtype=np.int32)))
    else:
        st.Set(Vt.Vec2fArray.FromNumpy(uvs))


_UV_ROWS = FrozenCache(8)


def _unique_uvs(uvs: np.ndarray) -> tuple:
    """unique_rows(uvs), cached for a Template's read-only UVs: every variant asset of a batch
    writes the same ones."""
    return _UV_ROWS.get((uvs,), lambda: unique_rows(uvs))


def author_skel_root_extent(root: Usd.Prim, times=None) -> Vt.Vec3fArray | None:
    """The SkelRoot's extent as UsdSkel itself computes it, at the current edit target.

    UsdSkel bounds a SkelRoot by its posed joints padded by how far the skinned points reach from
    them (``UsdGeomBoundable::ComputeExtentFromPlugins``), which is what validators compare
    against. times : time codes of an animation; each gets a sample, and the default value
    becomes the union over them, a box for the whole clip. Call it after the mesh's extent and
    the skeleton are authored. Returns the default value (None when UsdSkel finds no skeleton).
    """
    boundable = UsdGeom.Boundable(root)
    attr = boundable.CreateExtentAttr()
    if times is None or not len(times):
        ext = boundable.ComputeExtentFromPlugins(boundable, Usd.TimeCode.Default())
        if ext is None or not len(ext):
            return None
        attr.Set(ext)
        return ext
    boxes = []
    for t in times:
        tc = Usd.TimeCode(float(t))
        ext = boundable.ComputeExtentFromPlugins(boundable, tc)
        if ext is None or not len(ext):
            raise UsdFormatError(f"{root.GetPath()}: UsdSkel computes no extent at time {float(t)}")
        boxes.append(np.array(ext, dtype=np.float32))
    # Set the samples after computing them all: UsdSkel's compute reads the mesh's extent, not this.
    for t, b in zip(times, boxes):
        attr.Set(Vt.Vec3fArray.FromNumpy(b), Usd.TimeCode(float(t)))
    boxes = np.array(boxes)
    union = Vt.Vec3fArray.FromNumpy(np.stack([boxes[:, 0].min(0), boxes[:, 1].max(0)]))
    attr.Set(union)
    return union


def author_mesh_shape(mesh: UsdGeom.Mesh, skel_path: Sdf.Path, points: np.ndarray, joint_indices: np.ndarray,
                      joint_weights: np.ndarray, geom_bind: np.ndarray) -> None:
    """Points, extent and joint influences: authored together so a variant owns all of them."""
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points, dtype=np.float32)))
    mesh.CreateExtentAttr(_extent(points))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel_path])
    n_inf = int(joint_indices.shape[1])
    ji = binding.CreateJointIndicesPrimvar(False, n_inf)
    ji.Set(Vt.IntArray.FromNumpy(np.ascontiguousarray(joint_indices, dtype=np.int32).ravel()))
    jw = binding.CreateJointWeightsPrimvar(False, n_inf)
    jw.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(joint_weights, dtype=np.float32).ravel()))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(*np.asarray(geom_bind, dtype=np.float64).ravel().tolist()))


def author_regressor(skel_prim: Usd.Prim, regressor: JointRegressor) -> None:
    k = int(regressor.indices.shape[1])
    a = skel_prim.CreateAttribute(REGRESSOR_INDICES, Sdf.ValueTypeNames.IntArray, custom=True)
    a.Set(Vt.IntArray.FromNumpy(np.ascontiguousarray(regressor.indices, dtype=np.int32).ravel()))
    a.SetCustomDataByKey("elementSize", k)
    b = skel_prim.CreateAttribute(REGRESSOR_WEIGHTS, Sdf.ValueTypeNames.DoubleArray, custom=True)
    b.Set(Vt.DoubleArray.FromNumpy(np.ascontiguousarray(regressor.weights, dtype=np.float64).ravel()))
    b.SetCustomDataByKey("elementSize", k)


def author_template(stage: Usd.Stage, template: Template, root_name: str | None = None) -> Usd.Prim:
    """Author a template or rigged body as ``/<name>`` (SkelRoot) with Skeleton and Mesh children."""
    name = root_name or template.name
    if not stage_io.valid_identifier(name):
        raise UsdFormatError(f"prim name {name!r} is not a valid USD identifier")
    root = UsdSkel.Root.Define(stage, f"/{name}")
    Usd.ModelAPI(root.GetPrim()).SetKind(Kind.Tokens.component)
    stage.SetDefaultPrim(root.GetPrim())
    if template.info:
        root.GetPrim().SetCustomDataByKey("usdbody", _plain(dict(template.info)))
        root.GetPrim().SetAssetInfoByKey("name", name)
    skel = UsdSkel.Skeleton.Define(stage, root.GetPath().AppendChild(SKELETON_NAME))
    author_skeleton_static(skel, template.rig)
    author_skeleton_pose(skel, template.rig)
    if template.joint_regressor is not None:
        author_regressor(skel.GetPrim(), template.joint_regressor)
    mesh = UsdGeom.Mesh.Define(stage, root.GetPath().AppendChild(MESH_NAME))
    author_mesh_static(mesh, template)
    author_mesh_shape(mesh, skel.GetPath(), template.points, template.joint_indices, template.joint_weights,
                      template.geom_bind_transform)
    author_skel_root_extent(root.GetPrim())
    return root.GetPrim()


def write_template(template: Template, path, root_name: str | None = None) -> Path:
    """Write a template (or rigged body) asset to ``path`` atomically."""
    path = stage_io.check_output_path(path)
    stage = stage_io.new_stage()
    author_template(stage, template, root_name)
    return stage_io.save_stage(stage, path)


# --- reading -------------------------------------------------------------------


def find_skel_root(stage: Usd.Stage, prim_path: str | None = None) -> Usd.Prim:
    """The SkelRoot at ``prim_path``, else the defaultPrim, else the only SkelRoot."""
    where = stage.GetRootLayer().identifier
    if prim_path:
        prim = stage.GetPrimAtPath(prim_path)
        if not prim or not prim.IsValid():
            raise UsdFormatError(f"{where}: no prim at {prim_path}")
        if prim.IsA(UsdSkel.Root):
            return prim
        p = prim
        while p and not p.IsPseudoRoot():
            if p.IsA(UsdSkel.Root):
                return p
            p = p.GetParent()
        raise UsdFormatError(f"{where}: {prim_path} is not inside a SkelRoot")
    prim = stage.GetDefaultPrim()
    if prim and prim.IsA(UsdSkel.Root):
        return prim
    roots = [p for p in stage.Traverse() if p.IsA(UsdSkel.Root)]
    if len(roots) == 1:
        return roots[0]
    if not roots:
        raise UsdFormatError(f"{where}: no SkelRoot found (expected a UsdSkel asset with a skinned mesh)")
    raise UsdFormatError(f"{where}: {len(roots)} SkelRoots found; pick one with --prim "
                         f"({', '.join(str(r.GetPath()) for r in roots[:5])})")


def _skinned_mesh(root: Usd.Prim, where: str) -> UsdGeom.Mesh:
    meshes = [p for p in Usd.PrimRange(root) if p.IsA(UsdGeom.Mesh) and p.HasAPI(UsdSkel.BindingAPI)
              and UsdSkel.BindingAPI(p).GetJointIndicesPrimvar().IsDefined()]
    if not meshes:
        raise UsdFormatError(f"{where}: {root.GetPath()} has no skinned Mesh (no primvars:skel:jointIndices); "
                             f"a template needs skin weights")
    if len(meshes) > 1:
        raise UsdFormatError(f"{where}: {root.GetPath()} has {len(meshes)} skinned meshes, expected one")
    return UsdGeom.Mesh(meshes[0])


def _array(attr, where, what, dtype) -> np.ndarray:
    value = attr.Get() if attr else None
    if value is None:
        raise UsdFormatError(f"{where}: {attr.GetPath() if attr else what} has no value (expected {what})")
    return np.array(value, dtype=dtype)


def read_rig(skel: UsdSkel.Skeleton, frame: np.ndarray, where: str) -> Rig:
    """The skeleton's joints, bind and rest transforms, carried into a frame.

    frame : (4, 4) row-vector similarity from skeleton space to the wanted frame (the stage's
        :func:`~usdbody.usdio.stage.stage_to_metres_yup`, or a skeleton's composed world transform
        from :func:`~usdbody.usdio.stage.local_to_internal`).
    """
    joints = skel.GetJointsAttr().Get()
    if not joints:
        raise UsdFormatError(f"{where}: {skel.GetPath()} has no joints")
    joints = [str(j) for j in joints]
    topo = UsdSkel.Topology(Vt.TokenArray(joints))
    ok, why = topo.Validate()
    if not ok:
        raise UsdFormatError(f"{where}: {skel.GetPath()}.joints is not a valid joint hierarchy ({why})")
    parents = np.array(topo.GetParentIndices(), dtype=np.int64)
    bind = _array(skel.GetBindTransformsAttr(), where, "bindTransforms", np.float64)
    rest_attr = skel.GetRestTransformsAttr()
    if bind.shape != (len(joints), 4, 4):
        raise UsdFormatError(f"{where}: {skel.GetPath()}.bindTransforms has {len(bind)} entries, expected {len(joints)}")
    if rest_attr.HasAuthoredValue():
        rest = _array(rest_attr, where, "restTransforms", np.float64)
        if rest.shape != (len(joints), 4, 4):
            raise UsdFormatError(f"{where}: {skel.GetPath()}.restTransforms has {len(rest)} entries, expected {len(joints)}")
    else:
        from ..method.skinning import local_from_world

        rest = local_from_world(bind, parents)
    return Rig(joints, parents, stage_io.joint_matrices_to_frame(bind, frame),
               stage_io.local_matrices_to_frame(rest, parents, frame))


def _read_regressor(skel_prim: Usd.Prim) -> JointRegressor | None:
    a, b = skel_prim.GetAttribute(REGRESSOR_INDICES), skel_prim.GetAttribute(REGRESSOR_WEIGHTS)
    if not (a and b and a.HasAuthoredValue() and b.HasAuthoredValue()):
        return None
    k = int(a.GetCustomDataByKey("elementSize") or 1)
    idx, w = np.array(a.Get(), dtype=np.int32), np.array(b.Get(), dtype=np.float64)
    if k < 1 or idx.size != w.size or idx.size % k:
        raise UsdFormatError(f"{skel_prim.GetStage().GetRootLayer().identifier}:{skel_prim.GetPath()}: the joint regressor has {idx.size} indices and {w.size} "
                             f"weights, not rows of elementSize {k}")
    return JointRegressor(idx.reshape(-1, k), w.reshape(-1, k))


def _unplain(value):
    if isinstance(value, dict):
        return {k: _unplain(v) for k, v in value.items()}
    if isinstance(value, str) and value[:1] == "[":
        try:
            return json.loads(value)
        except ValueError:
            return value
    return value


# A rest pose this far (metres, or radians) from the bind pose is a different pose, not float noise.
REST_POSE_TOLERANCE = 1e-4


def _skeleton_of(stage: Usd.Stage, root: Usd.Prim, mesh: UsdGeom.Mesh, where: str) -> Usd.Prim:
    binding = UsdSkel.BindingAPI(mesh.GetPrim())
    rel = binding.GetSkeletonRel()
    targets = rel.GetForwardedTargets() if rel else []
    if not targets:
        # skel:skeleton is inherited: the nearest binding on the mesh or an ancestor wins.
        p = mesh.GetPrim().GetParent()
        while p and not targets and p != root.GetParent():
            r = UsdSkel.BindingAPI(p).GetSkeletonRel()
            targets = r.GetForwardedTargets() if r else []
            p = p.GetParent()
    skel_prim = stage.GetPrimAtPath(targets[0]) if targets else None
    if not skel_prim or not skel_prim.IsA(UsdSkel.Skeleton):
        skels = [p for p in Usd.PrimRange(root) if p.IsA(UsdSkel.Skeleton)]
        if len(skels) != 1:
            raise UsdFormatError(f"{where}: {mesh.GetPath()} is bound to no Skeleton")
        skel_prim = skels[0]
    return skel_prim


def _pose_at_rest(points, ji, jw, rig: Rig, where: str) -> tuple:
    """(points, rig) as UsdSkel shows them with no animation: skinned by the rest pose, which then
    becomes the bind pose. Untouched when the rest pose is the bind pose (up to float noise)."""
    from ..method.skinning import forward_kinematics, linear_blend_skinning, skinning_transforms

    for name, m in (("bindTransforms", rig.bind_transforms), ("restTransforms", rig.rest_transforms)):
        bad = ~np.isfinite(m).all(axis=(1, 2))
        if bad.any():
            raise UsdFormatError(f"{where}: {name} of joint {rig.joint_paths[int(np.argmax(bad))]} is not finite")
    world = forward_kinematics(rig.rest_transforms, rig.parents)
    if np.abs(world - rig.bind_transforms).max() <= REST_POSE_TOLERANCE:
        return points, rig
    det = np.linalg.det(rig.bind_transforms[:, :3, :3])
    if not (np.abs(det) > 1e-12).all():
        raise UsdFormatError(f"{where}: bindTransforms of joint {rig.joint_paths[int(np.argmin(np.abs(det)))]} "
                             f"is singular, so its rest pose cannot skin the mesh")
    skinned = linear_blend_skinning(points, ji, jw, skinning_transforms(world, rig.bind_transforms))
    return skinned, Rig(rig.joint_paths, rig.parents, world, rig.rest_transforms)


def template_from_prim(stage: Usd.Stage, root: Usd.Prim) -> Template:
    """Read the skinned body under a SkelRoot as UsdSkel shows it at rest, in metres, Y-up.

    Skinning happens in skeleton space: points go through geomBindTransform into it (the Mesh's own
    transform does not apply to a skinned mesh), and skeleton space goes to the world through the
    Skeleton's and its ancestors' transforms; then metersPerUnit and upAxis. Points, bind and rest
    transforms come back in that one frame with an identity geomBindTransform. A rest pose that
    differs from the bind pose is applied to the points (what usdview shows) and becomes the bind pose.
    """
    where = stage.GetRootLayer().identifier
    mesh = _skinned_mesh(root, where)
    binding = UsdSkel.BindingAPI(mesh.GetPrim())
    skel_prim = _skeleton_of(stage, root, mesh, where)
    frame = stage_io.local_to_internal(stage, skel_prim, f"{where}:{skel_prim.GetPath()}")
    stage_io.check_similarity(frame, f"{where}:{skel_prim.GetPath()}",
                              "world transform (its own and its parents', with the stage's units and up axis)")
    rig = read_rig(UsdSkel.Skeleton(skel_prim), frame, where)
    check_bind_transforms(rig, f"{where}:{skel_prim.GetPath()}")  # before anything inverts them
    points = _array(mesh.GetPointsAttr(), where, "points", np.float64)
    counts = _array(mesh.GetFaceVertexCountsAttr(), where, "faceVertexCounts", np.int32)
    indices = _array(mesh.GetFaceVertexIndicesAttr(), where, "faceVertexIndices", np.int32)
    ji_pv, jw_pv = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    n_inf = ji_pv.GetElementSize()
    ji = _array(ji_pv.GetAttr(), where, "primvars:skel:jointIndices", np.int32)
    jw = _array(jw_pv.GetAttr(), where, "primvars:skel:jointWeights", np.float64)
    if ji_pv.GetInterpolation() == UsdGeom.Tokens.constant:
        ji, jw = np.tile(ji, len(points)), np.tile(jw, len(points))
    if ji.size != len(points) * n_inf or jw.size != ji.size:
        raise UsdFormatError(f"{where}: {mesh.GetPath()} has {ji.size} joint indices and {jw.size} weights, "
                             f"expected {len(points)} x {n_inf}")
    # Mesh joint order may be a subset or reordering of the skeleton's (skel:joints).
    mesh_joints = binding.GetJointsAttr().Get() if binding.GetJointsAttr() else None
    ji = ji.reshape(len(points), n_inf)
    jw = jw.reshape(len(points), n_inf)
    if mesh_joints:
        lookup = {j: i for i, j in enumerate(rig.joint_paths)}
        try:
            remap = np.array([lookup[str(j)] for j in mesh_joints], dtype=np.int32)
        except KeyError as exc:
            raise UsdFormatError(f"{where}: {mesh.GetPath()} skel:joints names {exc} which the skeleton lacks") from None
        if ji.size and (ji.min() < 0 or ji.max() >= len(remap)):
            raise UsdFormatError(f"{where}: {mesh.GetPath()} has joint indices outside 0..{len(remap) - 1} "
                                 f"(its skel:joints)")
        ji = remap[ji]
    if ji.size and (ji.min() < 0 or ji.max() >= rig.n_joints):
        raise UsdFormatError(f"{where}: {mesh.GetPath()} has joint indices outside 0..{rig.n_joints - 1}")
    gb_attr = binding.GetGeomBindTransformAttr()
    gb = np.array(gb_attr.Get(stage_io.REST_TIME), dtype=np.float64) if gb_attr and gb_attr.HasAuthoredValue() \
        else np.eye(4)
    stage_io.check_affine(gb, f"{where}:{mesh.GetPath()}", "geomBindTransform")
    to_frame = frame if np.array_equal(gb, np.eye(4)) else gb @ frame
    points = stage_io.transform_points(points, to_frame)
    points, rig = _pose_at_rest(points, ji, jw, rig, f"{where}:{skel_prim.GetPath()}")
    uvs = _read_st(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st"), len(indices), f"{where}:{mesh.GetPath()}")
    info = root.GetCustomDataByKey("usdbody") or {}
    t = Template(points=points, face_vertex_counts=counts, face_vertex_indices=indices, uvs=uvs, rig=rig,
                 joint_indices=ji, joint_weights=jw, geom_bind_transform=np.eye(4), name=root.GetName(),
                 info=_unplain(dict(info)), joint_regressor=_read_regressor(skel_prim))
    check_template(t, f"{where}:{root.GetPath()}")  # corrupt rigs stop here, before any computation
    return t


def read_template(path, prim_path: str | None = None, check: bool = True) -> Template:
    """Read a template or rigged-body asset (any transforms, metersPerUnit, upAxis) into metres, Y-up.

    check : refuse (ImplausibleBodyError) a body that is not a plausible human in that frame.
    """
    from ..plausibility import check_body

    stage = stage_io.open_stage(path)
    root = find_skel_root(stage, prim_path)
    template = template_from_prim(stage, root)
    if check:
        check_body(template.points, f"{path}:{root.GetPath()}")
    return template


def check_topology(template: Template, points: np.ndarray, counts=None, indices=None, what: str = "body") -> None:
    """TopologyError naming ``what`` when vertex count or faces differ from the template's."""
    n = np.asarray(points).shape[-2] if np.ndim(points) >= 2 else -1
    if n != template.n_vertices:
        raise TopologyError(f"{what}: has {n} vertices, the template has {template.n_vertices}")
    if counts is not None and (len(counts) != len(template.face_vertex_counts)
                               or not np.array_equal(counts, template.face_vertex_counts)
                               or not np.array_equal(indices, template.face_vertex_indices)):
        raise TopologyError(f"{what}: faces differ from the template's ({len(counts)} faces vs "
                            f"{len(template.face_vertex_counts)})")
