"""export-gltf: the .glb read back (trimesh and pygltflib) agrees with the USD variant and with UsdSkel."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdSkel
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from conftest import SAMPLE
from test_animate import _variant_asset
from usdbody.cli import main
from usdbody.usdio.animation import usd_skinned_points

pygltflib = pytest.importorskip("pygltflib")
trimesh = pytest.importorskip("trimesh")
WALK = SAMPLE / "motions" / "walk_procedural.usda"
DTYPES = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


@pytest.fixture(scope="module")
def walked(tmp_path_factory, sample_template):
    d = tmp_path_factory.mktemp("gltf")
    shapes = _variant_asset(sample_template, d / "person_shapes.usdc", {"tall": 1.1, "wide": [1.1, 1.0, 1.05]})
    walk = d / "person_walk.usdc"
    assert main(["animate", str(shapes), "--animation", str(WALK), "--out", str(walk)]) == 0
    glb = d / "tall_walk.glb"
    assert main(["export-gltf", str(walk), "--variant", "tall", "--animation", "--out", str(glb)]) == 0
    return {"dir": d, "shapes": shapes, "walk": walk, "glb": glb}


def _accessor(doc, blob, index) -> np.ndarray:
    a = doc.accessors[index]
    view = doc.bufferViews[a.bufferView]
    n = WIDTH[a.type]
    data = np.frombuffer(blob, dtype=DTYPES[a.componentType], count=a.count * n,
                         offset=(view.byteOffset or 0) + (a.byteOffset or 0))
    return data.reshape(a.count, n).astype(np.float64)


def _usd_variant(path, variant):
    stage = Usd.Stage.Open(str(path))
    root = stage.GetDefaultPrim()
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        root.GetVariantSets().GetVariantSet("bodyShape").SetVariantSelection(variant)
    return stage, root


def _trs(t, q, s) -> np.ndarray:
    """glTF node TRS -> row-vector 4x4 (usdbody's convention)."""
    m = np.eye(4)
    m[:3, :3] = np.diag(s) @ Rotation.from_quat(q).as_matrix().T
    m[3, :3] = t
    return m


def test_glb_matches_the_variant_and_usdskel(walked):
    stage, root = _usd_variant(walked["walk"], "tall")
    mesh = stage.GetPrimAtPath(root.GetPath().AppendChild("Body"))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(root.GetPath().AppendChild("Skeleton")))
    rest = np.array(mesh.GetAttribute("points").Get(), dtype=np.float64)

    # Positions at rest, read by trimesh: after merging split vertices, the variant's points to 1e-5 m.
    scene = trimesh.load(str(walked["glb"]), force="scene", process=False)
    (geom,) = scene.geometry.values()
    gl = np.asarray(geom.vertices, dtype=np.float64)
    dist, nearest = cKDTree(rest).query(gl)
    assert dist.max() < 1e-5
    assert len(np.unique(nearest)) == len(rest)  # every vertex is there; UV seams only add copies
    assert len(gl) > len(rest)
    merged = np.unique(np.round(gl / 1e-5).astype(np.int64), axis=0)
    assert len(merged) == len(np.unique(np.round(rest / 1e-5).astype(np.int64), axis=0))

    doc = pygltflib.GLTF2().load(str(walked["glb"]))
    blob = doc.binary_blob()
    (skin,) = doc.skins
    names = [doc.nodes[j].name for j in skin.joints]
    joints = [str(j) for j in skel.GetJointsAttr().Get()]
    assert len(names) == len(joints) == 53
    assert names == [j.rsplit("/", 1)[-1] for j in joints]
    # Inverse bind matrices (column-major, column vectors) against the variant's bindTransforms.
    ibm = _accessor(doc, blob, skin.inverseBindMatrices).reshape(-1, 4, 4)  # = row-vector inverse, row-major
    bind = np.array(skel.GetBindTransformsAttr().Get(), dtype=np.float64)
    np.testing.assert_allclose(np.linalg.inv(ibm), bind, atol=1e-5)
    original_stage = _usd_variant(walked["walk"], "original")[0]
    original_bind = np.array(UsdSkel.Skeleton(original_stage.GetPrimAtPath(skel.GetPath())).GetBindTransformsAttr().Get())
    assert np.abs(original_bind[:, 3, :3] - bind[:, 3, :3]).max() > 0.05  # the tall variant's, not the original's

    # The clip: one key per USD time code.
    (anim,) = doc.animations
    times = sorted(UsdSkel.Animation(stage.GetPrimAtPath(
        skel.GetPrim().GetRelationship("skel:animationSource").GetForwardedTargets()[0])).GetTranslationsAttr()
        .GetTimeSamples())
    keys = _accessor(doc, blob, anim.samplers[0].input).ravel()
    assert len(times) == 28 and len(keys) == len(times)
    np.testing.assert_allclose(keys, np.array(times) / 24.0, atol=1e-6)
    assert len(anim.channels) == 3 * len(joints)

    # Skin the glTF as a glTF client does (node TRS from the channels, joint matrix = global x IBM)
    # and compare with UsdSkel's skinning of the same variant.
    prim = doc.meshes[0].primitives[0]
    pos = _accessor(doc, blob, prim.attributes.POSITION)
    ji = _accessor(doc, blob, prim.attributes.JOINTS_0).astype(np.int64)
    jw = _accessor(doc, blob, prim.attributes.WEIGHTS_0)
    parent = {c: i for i, n in enumerate(doc.nodes) for c in (n.children or [])}
    for frame in (0, 13, 27):
        trs = {j: [np.array(doc.nodes[j].translation), np.array(doc.nodes[j].rotation), np.array(doc.nodes[j].scale)]
               for j in skin.joints}
        for ch in anim.channels:
            value = _accessor(doc, blob, anim.samplers[ch.sampler].output)[frame]
            trs[ch.target.node][("translation", "rotation", "scale").index(ch.target.path)] = value
        world = {}
        for j in skin.joints:  # parents come first in a UsdSkel joint order
            local = _trs(*trs[j])
            world[j] = local @ world[parent[j]] if parent.get(j) in world else local
        jm = np.array([ibm[i] @ world[j] for i, j in enumerate(skin.joints)])
        homog = np.c_[pos, np.ones(len(pos))]
        skinned = np.einsum("vk,vkij,vi->vj", jw, jm[ji], homog)[:, :3]
        usd = usd_skinned_points(stage, mesh.GetPath(), Usd.TimeCode(times[frame]))
        assert np.abs(usd[nearest] - skinned).max() < 1e-4, frame
        if frame:
            assert np.abs(usd - rest).max() > 0.1  # the walk really moves the body

    # Blend shapes become morph targets with the same offsets.
    (target,) = prim.targets
    bulge = np.array(stage.GetPrimAtPath(mesh.GetPath().AppendChild("BlendShapes").AppendChild("bulge"))
                     .GetAttribute("offsets").Get())
    np.testing.assert_allclose(_accessor(doc, blob, target["POSITION"]), bulge[nearest], atol=1e-7)
    assert doc.meshes[0].extras["targetNames"] == ["bulge"] and doc.meshes[0].weights == [0.0]
    # Normals: unit length, and the vertex normals trimesh computes for the same triangles (at rest).
    normals = _accessor(doc, blob, prim.attributes.NORMAL)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
    tris = _accessor(doc, blob, prim.indices).astype(np.int64).reshape(-1, 3)
    ref = trimesh.Trimesh(rest, nearest[tris], process=False).vertex_normals[nearest]
    cos = np.einsum("ij,ij->i", normals, ref)
    assert np.median(cos) > 0.999 and (cos > 0.9).mean() > 0.99, np.percentile(cos, [1, 50])
    # ...and they point outwards: the surface's signed volume with these windings is positive.
    p = pos[tris]
    assert np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6 > 0.03


def test_rest_export_is_deterministic_and_picks_the_selection(walked, capsys):
    a, b = walked["dir"] / "a.glb", walked["dir"] / "b.glb"
    assert main(["export-gltf", str(walked["shapes"]), "--out", str(a)]) == 0
    assert main(["export-gltf", str(walked["shapes"]), "--variant", "original", "--out", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()  # the file's selection is "original"
    assert "rest pose only" in capsys.readouterr().out
    doc = pygltflib.GLTF2().load(str(a))
    assert not doc.animations and len(doc.buffers) == 1
    for view in doc.bufferViews:
        assert view.buffer == 0 and view.byteOffset + view.byteLength <= doc.buffers[0].byteLength


def test_bad_input_exits_2_and_writes_nothing(walked, capsys):
    from conftest import assert_cli_fails

    d = walked["dir"]
    out = d / "bad.glb"
    assert_cli_fails(["export-gltf", str(walked["shapes"]), "--variant", "nope", "--out", str(out)], out, capsys,
                     "no variant 'nope'")
    assert_cli_fails(["export-gltf", str(walked["shapes"]), "--animation", "--out", str(out)], out, capsys,
                     "no joint animation")
    assert_cli_fails(["export-gltf", str(walked["shapes"]), "--out", str(d / "x.gltf")], d / "x.gltf", capsys,
                     "must end in .glb")
    assert_cli_fails(["export-gltf", str(d / "missing.usdc"), "--out", str(out)], out, capsys, "no such file")
    assert_cli_fails(["export-gltf", str(walked["shapes"]), "--out", str(walked["shapes"])], None, capsys,
                     "must end in .glb")


def test_blender_files_in_centimetres_export_like_metres(tmp_path):
    """Blender's export of a variant asset, default (metres, Z up) and in centimetres (/root scaled 100):
    the same glTF positions and morph targets (offsets go through the reader's frame, not just the units)."""
    fixtures = SAMPLE.parent / "tests" / "fixtures" / "blender"
    if not (fixtures / "variant_cm.usdc").is_file():
        pytest.skip("no Blender fixtures in this checkout")
    docs = {}
    for name in ("variant_default", "variant_cm"):
        out = tmp_path / f"{name}.glb"
        assert main(["export-gltf", str(fixtures / f"{name}.usdc"), "--out", str(out)]) == 0
        doc = pygltflib.GLTF2().load(str(out))
        blob = doc.binary_blob()
        prim = doc.meshes[0].primitives[0]
        docs[name] = [_accessor(doc, blob, prim.attributes.POSITION)] + \
            [_accessor(doc, blob, t["POSITION"]) for t in prim.targets]
    assert len(docs["variant_cm"]) == len(docs["variant_default"]) > 1
    for a, b in zip(docs["variant_cm"], docs["variant_default"]):
        np.testing.assert_allclose(a, b, atol=1e-5)
    assert np.abs(docs["variant_default"][1:]).max() > 0.05  # the morph targets are not empty


def test_blend_shapes_on_a_rest_pose_apart_from_bind_are_refused(tmp_path, capsys):
    from conftest import assert_cli_fails, make_tiny_template, rot
    from usdbody.types import Rig, Template
    from usdbody.usdio import variants as variants_io

    t = make_tiny_template()
    rest = t.rig.rest_transforms.copy()
    rest[1] = rot("x", 0.4) @ rest[1]  # the file's rest pose bends a joint away from the bind pose
    posed = Template(**{**t.__dict__, "rig": Rig(t.rig.joint_paths, t.rig.parents, t.rig.bind_transforms, rest)})
    path = variants_io.write_variant_asset(tmp_path / "bent.usdc", posed, [variants_io.ShapeVariant("original", posed)],
                                           blend_shapes={"bulge": np.full(t.points.shape, 0.01)})
    out = tmp_path / "bent.glb"
    assert_cli_fails(["export-gltf", str(path), "--out", str(out)], out, capsys, "rest pose apart from its bind pose")
