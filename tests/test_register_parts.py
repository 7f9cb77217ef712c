"""The registration's parts: posing against UsdSkel-convention skinning, the prior, scan files, landmarks."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from conftest import SAMPLE
from usdbody.errors import InputError
from usdbody.registration import fit_prior, register_surface
from usdbody.registration.landmarks import NAMES, landmark_pairs, read_landmark_file, template_landmarks
from usdbody.registration.posing import Skinning, rotation_matrix, rotation_vector
from usdbody.registration.synthetic import raise_arms, remesh
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io
from usdbody.usdio.scans import read_scan


@pytest.fixture(scope="module")
def template():
    return skel_io.read_template(SAMPLE / "template.usda")


@pytest.fixture(scope="module")
def women(template):
    return examples_io.read_examples(SAMPLE / "examples_female.usdc", template)


def test_posing_matches_usdskel_skinning_of_the_rigged_body(template, women):
    body = women.points[3]
    skin = Skinning.from_template(template)
    local = np.broadcast_to(np.eye(3), (skin.n_joints, 3, 3)).copy()
    names = template.rig.joint_names
    centres = skin.joints(body)
    for side in ("l", "r"):
        j = names.index(f"upperarm_{side}")
        up = 1.0 if centres[names.index(f"hand_{side}"), 0] > centres[j, 0] else -1.0
        local[j] = rotation_matrix(np.array([0.0, 0.0, np.radians(8.0) * up]))
    posed, (a, b, *_rest) = skin.pose(body, local)
    reference = raise_arms(template, body, 8.0)  # usdbody.method.bodyvector.rig_body + usdbody.method.skinning
    assert np.abs(posed - reference).max() < 1e-9
    assert np.abs(skin.unpose(posed, a, b) - body).max() < 1e-9


def test_rotation_jacobian_matches_finite_differences(template, women):
    body = women.points[0]
    skin = Skinning.from_template(template)
    rng = np.random.default_rng(5)
    local = rotation_matrix(rng.normal(0, 0.05, (skin.n_joints, 3)))
    posed, (_, _, g, t, c) = skin.pose(body, local)
    jac = skin.rotation_jacobian(body, g, t, c)  # (n, 3, p, 3)
    eps = 1e-6
    for i in (0, 3, 7):
        for axis in range(3):
            delta = np.zeros((len(skin.posed), 3))
            delta[i, axis] = eps
            moved, _ = skin.pose(body, skin.apply_increments(local, g, delta))
            assert np.abs((moved - posed) / eps - jac[:, :, i, axis]).max() < 1e-4


def test_rotation_vector_inverts_rotation_matrix():
    rng = np.random.default_rng(1)
    v = rng.normal(0, 1, (50, 3))
    v *= (rng.uniform(0, 0.9 * np.pi, 50) / np.linalg.norm(v, axis=1))[:, None]
    assert np.allclose(rotation_vector(rotation_matrix(v)), v, atol=1e-9)


def test_prior_with_all_components_reconstructs_its_examples(women):
    prior = fit_prior(women.points[:12], n_components=11)
    basis = prior.basis.reshape(11, -1)
    assert np.allclose(basis @ basis.T, np.eye(11), atol=1e-10)
    for body in women.points[:12]:
        c = basis @ (body - prior.mean).ravel()
        assert np.abs(prior.shape(c) - body).max() < 1e-9
    with pytest.raises(InputError, match="at least 2"):
        fit_prior(women.points[:1])


def test_usd_scan_honours_units_axes_and_transforms(tmp_path, women, template):
    from pxr import Gf, Usd, UsdGeom, Vt

    from usdbody.meshfiles import fan_triangles

    pts = women.points[0]
    tris = fan_triangles(template.face_vertex_counts, template.face_vertex_indices)
    ply = tmp_path / "a.ply"
    trimesh.Trimesh(pts, tris, process=False).export(str(ply))
    stage = Usd.Stage.CreateNew(str(tmp_path / "a.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    xf = UsdGeom.Xform.Define(stage, "/World")
    xf.AddTranslateOp().Set(Gf.Vec3d(10.0, 20.0, 0.0))
    xf.AddRotateZOp().Set(30.0)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Scan")
    # Stage-space points: centimetres, Z up, undone by the parent's transform.
    z_up = np.stack([pts[:, 0], -pts[:, 2], pts[:, 1]], axis=1) * 100.0
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    rz = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])  # row-vector rotation by +30 deg about Z
    local = (z_up - [10.0, 20.0, 0.0]) @ np.linalg.inv(rz)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(tris), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tris.ravel().astype(np.int32)))
    stage.Save()
    from_usd = read_scan(tmp_path / "a.usda")
    from_ply = read_scan(ply)
    assert np.abs(from_usd.points - from_ply.points).max() < 1e-5
    assert np.array_equal(from_usd.triangles, from_ply.triangles)
    cm = tmp_path / "cm.obj"
    trimesh.Trimesh(z_up, tris, process=False).export(str(cm))
    assert np.abs(read_scan(cm, 0.01, "z").points - pts).max() < 1e-6


def test_template_landmarks_are_where_their_names_say(template):
    lm = template_landmarks(template)
    p = template.points
    assert set(lm) == set(NAMES)
    assert lm["head_top"] == int(np.argmax(p[:, 1]))
    assert p[lm["hand_l"], 0] * p[lm["hand_r"], 0] < 0 and p[lm["toe_l"], 0] * p[lm["toe_r"], 0] < 0
    assert p[lm["toe_l"], 1] < p[:, 1].min() + 0.08 and p[lm["toe_l"], 2] > p[:, 2].mean()
    assert p[:, 1].min() + 0.3 < p[lm["crotch"], 1] < p[lm["head_top"], 1] - 0.6


def test_landmark_files(tmp_path):
    f = tmp_path / "lm.json"
    f.write_text(json.dumps({"head_top": [0, 1.7, 0], "hand_l": [0.5, 0.8, 0], "hand_r": [-0.5, 0.8, 0]}))
    assert set(read_landmark_file(f)[""]) == {"head_top", "hand_l", "hand_r"}
    f.write_text(json.dumps({"anna": {"head_top": [0, 1.7, 0], "toe_l": [0, 0, 0.1], "toe_r": [0.1, 0, 0.1]}}))
    assert set(read_landmark_file(f)) == {"anna"}
    for bad, msg in (({"nose": [0, 0, 0]}, "unknown landmark"), ({"head_top": [0, 0]}, "three finite numbers"),
                     ({"head_top": [0, 1, 0]}, "at least 3")):
        f.write_text(json.dumps(bad))
        with pytest.raises(InputError, match=msg):
            read_landmark_file(f)
    f.write_text("{")
    with pytest.raises(InputError, match="not a JSON"):
        read_landmark_file(f)


def test_register_surface_with_landmarks_on_a_clean_remesh(template, women):
    """The library API on a noise-free surface of another topology (a rig's rest shape, say)."""
    from usdbody.meshfiles import fan_triangles

    truth = women.points[7]
    prior = fit_prior(women.points[np.arange(60) != 7], 40)  # the body itself is held out
    v, f = remesh(truth, fan_triangles(template.face_vertex_counts, template.face_vertex_indices), pitch=0.01)
    rot = rotation_matrix(np.array([0.0, 2.0, 0.0]))
    scan = v @ rot.T + [0.3, 0.79, -0.2]
    idx = template_landmarks(template)
    given = {n: truth[i] @ rot.T + [0.3, 0.79, -0.2] for n, i in idx.items()}
    res = register_surface(template, scan, f, prior, landmarks=landmark_pairs(template, given))
    # The prior lives in the template's frame; a held-out body's own origin is known to it only roughly.
    offset = (res.points - truth).mean(axis=0)
    assert np.linalg.norm(offset) < 0.03
    err = np.linalg.norm(res.points - offset - truth, axis=1)
    assert err.mean() < 0.008 and res.quality.scan_share > 0.95
    assert np.allclose(res.placement[:3, :3], rot, atol=0.02)


def test_the_sample_scan_rebuilds_byte_for_byte(tmp_path):
    import importlib.util

    from conftest import REPO

    spec = importlib.util.spec_from_file_location("build_sample_scan", REPO / "tools" / "build_sample_scan.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert tool.build(tmp_path / "anna.ply").read_bytes() == (SAMPLE / "scans" / "anna.ply").read_bytes()
