"""glTF 2.0 binary (.glb) of one skinned body: mesh, skin, blend shapes as morph targets, and a clip.

glTF has one vertex per (position, UV) pair, so the body's face-varying UVs split vertices along
UV seams; every split copy keeps its source vertex's position, normal and skin. Conventions
(glTF 2.0 spec, section 3): metres, Y up, right-handed, counter-clockwise front faces (usdbody's
frame and UsdGeom's rightHanded orientation, so nothing is mirrored), column-vector matrices
stored column-major (usdbody's row-vector matrices stored row-major are the same 16 numbers),
quaternions as (x, y, z, w), texture v pointing down (v_glTF = 1 - v_USD).

Normals. The USD body is a Catmull-Clark cage and carries no normals; glTF has no subdivision, and
a glTF reader without normals draws flat facets. So the export authors area-weighted vertex
normals of the rest cage, smooth across UV seams. glTF skins NORMAL with the same joint matrices
as POSITION, so the normals follow the skeleton; morph targets carry position offsets only, so a
dialled blend shape keeps the rest normals (engines recompute them, or live with the small error).

The document is written with pygltflib; the arrays are packed here, 4-byte aligned, into one
buffer. Same inputs give the same bytes.
"""

from __future__ import annotations

import numpy as np

from .errors import ComputationError

GLTF_FLOAT, GLTF_UBYTE, GLTF_USHORT, GLTF_UINT = 5126, 5121, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963


def split_vertices(face_vertex_indices: np.ndarray, uvs: np.ndarray | None) -> tuple:
    """One glTF vertex per distinct (vertex, UV) pair.

    face_vertex_indices : (n_corners,) int ; uvs : (n_corners, 2) float32 or None.
    Returns (source (n_gl,) int64: the mesh vertex of each glTF vertex, gl_uvs (n_gl, 2) or None,
    corner_to_gl (n_corners,) int64).
    """
    fvi = np.asarray(face_vertex_indices, dtype=np.int64)
    if uvs is None:
        source = np.unique(fvi)
        remap = np.full(int(fvi.max()) + 1, -1, dtype=np.int64)
        remap[source] = np.arange(len(source))
        return source, None, remap[fvi]
    uv_values, uv_index = np.unique(np.asarray(uvs, dtype=np.float32), axis=0, return_inverse=True)
    key = fvi * len(uv_values) + uv_index.reshape(-1)
    keys, corner_to_gl = np.unique(key, return_inverse=True)
    return keys // len(uv_values), uv_values[keys % len(uv_values)], corner_to_gl.reshape(-1)


def fan_triangles(face_vertex_counts: np.ndarray) -> np.ndarray:
    """(n_triangles, 3) corner indices of a fan triangulation of every face (kept winding)."""
    counts = np.asarray(face_vertex_counts, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    per_face = counts - 2
    first = np.repeat(starts, per_face)
    k = np.arange(int(per_face.sum())) - np.repeat(np.cumsum(per_face) - per_face, per_face) + 1
    return np.stack([first, first + k, first + k + 1], axis=1)


def vertex_normals(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals. points : (n, 3) ; triangles : (m, 3) vertex indices."""
    p = np.asarray(points, dtype=np.float64)
    face = np.cross(p[triangles[:, 1]] - p[triangles[:, 0]], p[triangles[:, 2]] - p[triangles[:, 0]])
    n = np.zeros_like(p)
    for c in range(3):  # |cross| is twice the area: summing unnormalised crosses weights by area
        np.add.at(n, triangles[:, c], face)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(length > 0, n / np.where(length > 0, length, 1.0), [0.0, 1.0, 0.0])


def decompose(local: np.ndarray) -> tuple:
    """Row-vector (..., 4, 4) transforms -> translations (..., 3), quaternions (..., 4) xyzw, scales (..., 3).

    Raises ComputationError for a mirrored or degenerate joint (glTF TRS cannot hold it).
    """
    from scipy.spatial.transform import Rotation

    m = np.asarray(local, dtype=np.float64)
    lin = m[..., :3, :3]
    scale = np.linalg.norm(lin, axis=-1)  # row i is basis vector i, scaled, then rotated
    if not (scale > 1e-12).all() or not (np.linalg.det(lin) > 0).all():
        raise ComputationError("a joint transform is mirrored or degenerate; glTF's TRS cannot represent it")
    rot = lin / scale[..., :, None]
    quat = Rotation.from_matrix(np.swapaxes(rot, -1, -2).reshape(-1, 3, 3)).as_quat().reshape(scale.shape[:-1] + (4,))
    return m[..., 3, :3].copy(), quat, scale


def continuous_quaternions(q: np.ndarray) -> np.ndarray:
    """(T, n, 4) quaternions with signs flipped so consecutive frames lie on the same hemisphere
    (glTF clients slerp between keys; q and -q are the same rotation), starting with w >= 0."""
    q = np.array(q, dtype=np.float64)
    q[0] *= np.where(q[0, :, 3:4] < 0, -1.0, 1.0)
    for t in range(1, len(q)):
        q[t] *= np.where((q[t] * q[t - 1]).sum(-1, keepdims=True) < 0, -1.0, 1.0)
    return q


class _Packer:
    """Arrays -> one little-endian buffer, one bufferView and accessor each."""

    def __init__(self):
        import pygltflib

        self.g = pygltflib
        self.blob = bytearray()
        self.views, self.accessors = [], []

    def add(self, array: np.ndarray, kind: str, component: int, target: int | None = None,
            bounds: bool = False) -> int:
        dtype = {GLTF_FLOAT: "<f4", GLTF_UBYTE: "u1", GLTF_USHORT: "<u2", GLTF_UINT: "<u4"}[component]
        a = np.ascontiguousarray(array, dtype=dtype)
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        offset = len(self.blob)
        self.blob.extend(a.tobytes())
        self.views.append(self.g.BufferView(buffer=0, byteOffset=offset, byteLength=a.nbytes, target=target))
        flat = a.reshape(len(a), -1)
        acc = self.g.Accessor(bufferView=len(self.views) - 1, componentType=component, count=len(a), type=kind)
        if bounds:
            acc.min = [float(x) for x in flat.min(0)]
            acc.max = [float(x) for x in flat.max(0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def build_glb(body, *, name: str, blend_shapes: dict | None = None, local: np.ndarray | None = None,
              seconds: np.ndarray | None = None, generator: str = "usdbody", extras: dict | None = None) -> bytes:
    """The .glb bytes of ``body`` (a usdbody Template: metres, Y up) with an optional clip.

    blend_shapes : name -> (n_vertices, 3) offsets, metres (become morph targets, weights 0).
    local : (T, n_joints, 4, 4) parent-local joint transforms, metres ; seconds : (T,) key times.
    """
    import pygltflib as g

    rig = body.rig
    n_joints = len(rig.joint_paths)
    gb = np.asarray(body.geom_bind_transform, dtype=np.float64)
    points = np.asarray(body.points, dtype=np.float64) @ gb[:3, :3] + gb[3, :3]  # UsdSkel skins bind-space points
    source, gl_uvs, corner_to_gl = split_vertices(body.face_vertex_indices, body.uvs)
    corners = fan_triangles(body.face_vertex_counts)
    fvi = np.asarray(body.face_vertex_indices, dtype=np.int64)
    normals = vertex_normals(points, fvi[corners])[source]
    indices = corner_to_gl[corners].reshape(-1)

    pk = _Packer()
    attrs = g.Attributes(POSITION=pk.add(points[source], "VEC3", GLTF_FLOAT, ARRAY_BUFFER, bounds=True),
                         NORMAL=pk.add(normals, "VEC3", GLTF_FLOAT, ARRAY_BUFFER))
    if gl_uvs is not None:
        attrs.TEXCOORD_0 = pk.add(np.stack([gl_uvs[:, 0], 1.0 - gl_uvs[:, 1]], 1), "VEC2", GLTF_FLOAT, ARRAY_BUFFER)
    ji = np.asarray(body.joint_indices, dtype=np.int64)[source]
    jw = np.asarray(body.joint_weights, dtype=np.float64)[source]
    width = -(-ji.shape[1] // 4) * 4
    ji = np.pad(np.where(jw > 0, ji, 0), ((0, 0), (0, width - ji.shape[1])))
    jw = np.pad(jw, ((0, 0), (0, width - jw.shape[1])))
    jtype = GLTF_UBYTE if n_joints <= 256 else GLTF_USHORT
    for s in range(width // 4):
        setattr(attrs, f"JOINTS_{s}", pk.add(ji[:, 4 * s:4 * s + 4], "VEC4", jtype, ARRAY_BUFFER))
        setattr(attrs, f"WEIGHTS_{s}", pk.add(jw[:, 4 * s:4 * s + 4], "VEC4", GLTF_FLOAT, ARRAY_BUFFER))
    prim = g.Primitive(attributes=attrs, indices=pk.add(indices, "SCALAR", GLTF_UINT, ELEMENT_ARRAY_BUFFER),
                       mode=4)
    mesh = g.Mesh(name=name, primitives=[prim])
    if blend_shapes:
        names = list(blend_shapes)
        prim.targets = [{"POSITION": pk.add(np.asarray(blend_shapes[n], dtype=np.float64)[source] @ gb[:3, :3],
                                            "VEC3", GLTF_FLOAT, ARRAY_BUFFER, bounds=True)} for n in names]
        mesh.weights = [0.0] * len(names)
        mesh.extras = {"targetNames": names}  # the convention Blender, three.js and Babylon read

    t, q, s = decompose(rig.rest_transforms)
    nodes = []
    children = [[] for _ in range(n_joints)]
    for j, p in enumerate(rig.parents):
        if p >= 0:
            children[p].append(j)
    for j in range(n_joints):
        node = g.Node(name=rig.joint_names[j], translation=t[j].tolist(), rotation=q[j].tolist(),
                      scale=s[j].tolist())
        if children[j]:
            node.children = children[j]
        nodes.append(node)
    roots = [j for j, p in enumerate(rig.parents) if p < 0]
    mesh_node = len(nodes)
    nodes.append(g.Node(name=f"{name}_mesh", mesh=0, skin=0))
    nodes.append(g.Node(name=name, children=roots))  # the armature; the skinned mesh is a root (glTF 3.7.3)
    ibm = np.linalg.inv(np.asarray(rig.bind_transforms, dtype=np.float64)).reshape(n_joints, 16)
    skin = g.Skin(name=f"{name}_skin", joints=list(range(n_joints)), skeleton=roots[0] if len(roots) == 1 else None,
                  inverseBindMatrices=pk.add(ibm, "MAT4", GLTF_FLOAT))

    animations = []
    if local is not None:
        local = np.asarray(local, dtype=np.float64)
        secs = np.asarray(seconds, dtype=np.float64)
        if local.ndim != 4 or local.shape[1:] != (n_joints, 4, 4) or secs.shape != (len(local),):
            raise ComputationError(f"animation has shape {local.shape} for {len(secs)} key times, "
                                   f"expected (T, {n_joints}, 4, 4) and T times")
        at, aq, as_ = decompose(local)
        aq = continuous_quaternions(aq)
        time_acc = pk.add(secs, "SCALAR", GLTF_FLOAT, bounds=True)
        channels, samplers = [], []
        for j in range(n_joints):
            for path, values, kind in (("translation", at[:, j], "VEC3"), ("rotation", aq[:, j], "VEC4"),
                                       ("scale", as_[:, j], "VEC3")):
                samplers.append(g.AnimationSampler(input=time_acc, output=pk.add(values, kind, GLTF_FLOAT),
                                                   interpolation="LINEAR"))
                channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                                   target=g.AnimationChannelTarget(node=j, path=path)))
        animations.append(g.Animation(name=f"{name}_clip", channels=channels, samplers=samplers))

    doc = g.GLTF2(asset=g.Asset(version="2.0", generator=generator), scene=0,
                  scenes=[g.Scene(name=name, nodes=[len(nodes) - 1, mesh_node])], nodes=nodes, meshes=[mesh], skins=[skin],
                  animations=animations, accessors=pk.accessors, bufferViews=pk.views,
                  buffers=[g.Buffer(byteLength=len(pk.blob))])
    if extras:
        doc.extras = extras
    pk.blob.extend(b"\0" * (-len(pk.blob) % 4))
    doc.buffers[0].byteLength = len(pk.blob)
    doc.set_binary_blob(bytes(pk.blob))
    return b"".join(doc.save_to_bytes())
