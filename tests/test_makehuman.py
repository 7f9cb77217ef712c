"""MakeHuman reader and template builder, checked against the rig JSON and closed forms."""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest

from usdbody.types import joint_identifier

from usdbody.errors import ParameterError, SourceError
from usdbody.makehuman.source import (
    Macros,
    MakeHumanSource,
    bone_matrices,
    build_template,
    default_human_points,
    evaluate_placements,
    macro_target_weights,
    prune_weights,
)
from usdbody.method.skinning import forward_kinematics

REPO = Path(__file__).resolve().parents[1]
CANDIDATES = [REPO / "sample_assets" / "makehuman", REPO.parent / "shared" / "makehuman"]


def _mh_root() -> Path:
    for c in CANDIDATES:
        if (c / "3dobjs" / "base.obj").is_file():
            return c
    pytest.skip(f"no MakeHuman assets at {' or '.join(map(str, CANDIDATES))}")


@pytest.fixture(scope="module")
def root() -> Path:
    return _mh_root()


@pytest.fixture(scope="module")
def source(root) -> MakeHumanSource:
    return MakeHumanSource(root)


@pytest.fixture(scope="module")
def templates(source):
    return {rig: build_template(source, rig) for rig in ("game_engine", "default")}


def _rig_json(root, rig):
    return json.loads((root / "rigs" / "standard" / f"rig.{rig}.json").read_text())


def _yup(p):
    p = np.asarray(p, float)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


# ------------------------------------------------------------------ base mesh


def _naive_obj(path):
    """A plain per-line OBJ reader, as a second implementation."""
    v, vt, faces, group = [], [], [], None
    for line in Path(path).read_text().splitlines():
        f = line.split()
        if not f:
            continue
        if f[0] == "v":
            v.append([float(x) for x in f[1:4]])
        elif f[0] == "vt":
            vt.append([float(x) for x in f[1:3]])
        elif f[0] == "g":
            group = f[1]
        elif f[0] == "f" and group == "body":
            faces.append([tuple(int(x) - 1 for x in c.split("/")[:2]) for c in f[1:]])
    return np.array(v), np.array(vt), faces


def test_base_mesh_matches_naive_reader(source, root):
    mesh = source.base_mesh()
    v, vt, faces = _naive_obj(root / "3dobjs" / "base.obj")
    assert mesh.points_obj.shape == (19158, 3) and mesh.n_body == 13380
    np.testing.assert_array_equal(mesh.points_obj, v)
    assert mesh.face_vertex_counts.tolist() == [len(f) for f in faces]
    assert mesh.face_vertex_indices.tolist() == [c[0] for f in faces for c in f]
    np.testing.assert_array_equal(mesh.uvs, vt[[c[1] for f in faces for c in f]].astype(np.float32))
    assert mesh.face_vertex_indices.max() < 13380 and set(mesh.face_vertex_counts.tolist()) == {4}


def test_vertex_groups_are_inclusive_ranges(source, root):
    raw = json.loads((root / "mesh_metadata" / "basemesh_vertex_groups.json").read_text())
    g = source.vertex_groups()
    assert g["body"].tolist() == list(range(13380))
    first, last = raw["joint-pelvis"][0]
    assert g["joint-pelvis"].tolist() == list(range(first, last + 1))


# ------------------------------------------------------------------ macros


def test_macro_weights_closed_form():
    m = Macros(gender=0.2, age=0.75, muscle=0.3, weight=0.9, height=0.8, proportions=0.1,
               african=0.25, asian=0.25, caucasian=0.5)
    w = dict(macro_target_weights(m))
    # male 0.2, old 0.5, averagemuscle 0.6, maxweight 0.8, maxheight 0.6, uncommon 0.8
    assert w["macrodetails/height/male-old-averagemuscle-maxweight-maxheight.target.gz"] == pytest.approx(0.2 * 0.5 * 0.6 * 0.8 * 0.6)
    assert w["macrodetails/proportions/female-young-minmuscle-averageweight-uncommonproportions.target.gz"] == pytest.approx(
        0.8 * 0.5 * 0.4 * 0.2 * 0.8)
    assert w["macrodetails/caucasian-female-old.target.gz"] == pytest.approx(0.5 * 0.8 * 0.5)
    assert not any("minheight" in k or "idealproportions" in k or "maxmuscle" in k for k in w)
    # Each family is a partition of unity over gender x age x muscle x weight (x ethnicity).
    assert sum(v for k, v in w.items() if "/universal-" in k) == pytest.approx(1.0)
    assert sum(v for k, v in w.items() if k.count("-") == 2) == pytest.approx(1.0)
    assert list(w) == sorted(w) and all(v > 0 for v in w.values())


def test_macro_weights_child_rule_and_range():
    w = dict(macro_target_weights(Macros(age=0.3, gender=0.0)))
    young = (0.3 - 0.1875) * 3.2
    assert w["macrodetails/universal-female-young-averagemuscle-averageweight.target.gz"] == pytest.approx(young)
    assert w["macrodetails/universal-female-child-averagemuscle-averageweight.target.gz"] == pytest.approx(1 - young)
    with pytest.raises(ParameterError, match="weight=1.5"):
        Macros(weight=1.5)


def test_young_female_stature_matches_readme(source):
    # README: a young female (gender 0, others 0.5) is about 159 cm tall.
    pts = source.body_points(Macros(gender=0.0))[:13380]
    assert 100 * np.ptp(pts[:, 1]) == pytest.approx(159.0, abs=1.5)


# ------------------------------------------------------------------ placements


@pytest.mark.parametrize("rig", ["game_engine", "default"])
def test_cube_placements_reproduce_default_position(source, root, rig):
    raw = _rig_json(root, rig)
    spec = source.rig_spec(rig)
    heads, tails = evaluate_placements(spec, default_human_points(source), source.vertex_groups())
    n_cube = 0
    for i, b in enumerate(spec.bone_names):
        for end, got in (("head", heads[i]), ("tail", tails[i])):
            if raw[b][end]["strategy"] == "CUBE":
                np.testing.assert_allclose(got, _yup(raw[b][end]["default_position"]), atol=1e-6, err_msg=f"{b}.{end}")
                n_cube += 1
            else:
                # Some vertex rules of the authored rig are off by up to ~2 mm (see report).
                assert np.abs(got - _yup(raw[b][end]["default_position"])).max() < 2.5e-3
    assert n_cube >= 100


def test_game_engine_joints_reproduce_default_position(templates, root):
    raw = _rig_json(root, "game_engine")
    tpl, report = templates["game_engine"]
    assert tpl.n_vertices == 13380 and tpl.n_joints == 53 == report.n_joints
    ref = np.array([_yup(raw[p.rsplit("/", 1)[-1]]["head"]["default_position"]) for p in tpl.rig.joint_paths])
    np.testing.assert_allclose(tpl.rig.bind_positions, ref, atol=1e-6)


@pytest.mark.parametrize("rig,n", [("game_engine", 53), ("default", 163)])
def test_template_acceptance(source, templates, rig, n):
    tpl, report = templates[rig]
    spec = source.rig_spec(rig)
    assert tpl.points.shape == (13380, 3) and tpl.n_joints == n
    heads, tails = evaluate_placements(spec, default_human_points(source), source.vertex_groups())
    names = tpl.rig.joint_names
    assert names == tuple(joint_identifier(b) for b in spec.bone_names) and len(set(names)) == n
    np.testing.assert_allclose(tpl.rig.bind_positions, heads, atol=1e-6)
    y = tpl.rig.bind_transforms[:, 1, :3]
    d = (tails - heads) / np.linalg.norm(tails - heads, axis=1, keepdims=True)
    np.testing.assert_allclose(y, d, atol=1e-6)
    np.testing.assert_allclose(tpl.joint_weights.sum(axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(forward_kinematics(tpl.rig.rest_transforms, tpl.rig.parents), tpl.rig.bind_transforms, atol=1e-9)
    for path, p in zip(tpl.rig.joint_paths, tpl.rig.parents):
        assert path.rsplit("/", 1)[0] == tpl.rig.joint_paths[p] if p >= 0 else "/" not in path
    assert np.all(tpl.rig.parents < np.arange(n))
    assert tpl.info["rig"] == rig and tpl.info["n_vertices"] == 13380 and "CC0" in tpl.info["credit"]
    assert tpl.face_vertex_indices.shape == (4 * 13378,) and tpl.uvs.shape == (4 * 13378, 2)
    np.testing.assert_array_equal(tpl.geom_bind_transform, np.eye(4))
    assert 0.0 <= report.dropped_weight_share < 0.05 and report.n_unweighted == 0


def test_template_weights_against_naive_pruning(source, templates):
    tpl, report = templates["default"]
    spec = source.rig_spec("default")
    index = {b: i for i, b in enumerate(spec.bone_names)}
    per_vertex: dict[int, list] = {}
    for bone, (v, w) in source.weights("default").items():
        for vi, wi in zip(v.tolist(), w.tolist()):
            if vi < 13380 and wi > 0:
                per_vertex.setdefault(vi, []).append((-wi, index[bone]))
    dropped = total = 0.0
    for vi in range(13380):
        infl = sorted(per_vertex[vi])
        total += -sum(w for w, _ in infl)
        dropped += -sum(w for w, _ in infl[4:])
        keep = infl[:4]
        s = -sum(w for w, _ in keep)
        want_j = [j for _, j in keep] + [0] * (4 - len(keep))
        want_w = [-w / s for w, _ in keep] + [0.0] * (4 - len(keep))
        if vi % 97 == 0 or len(infl) > 4:
            assert tpl.joint_indices[vi].tolist() == want_j, vi
            np.testing.assert_allclose(tpl.joint_weights[vi], want_w, atol=1e-12)
    assert report.dropped_weight_share == pytest.approx(dropped / total, rel=1e-9)


def test_prune_weights_ties_padding_and_unweighted():
    v = np.array([0, 0, 0, 2, 2])
    j = np.array([5, 3, 1, 4, 2])
    w = np.array([0.25, 0.25, 0.5, 0.1, 0.3])
    idx, wts, dropped, unweighted = prune_weights(v, j, w, 3, 2)
    assert idx[0].tolist() == [1, 3]  # tie between joints 3 and 5: lower index wins
    np.testing.assert_allclose(wts[0], [0.5 / 0.75, 0.25 / 0.75])
    assert idx[2].tolist() == [2, 4] and unweighted.tolist() == [False, True, False]
    assert idx[1].tolist() == [0, 0] and wts[1].tolist() == [0.0, 0.0]
    assert dropped == pytest.approx(0.25 / 1.4)


def test_unweighted_vertices_bind_to_nearest_weighted_joint(root, tmp_path):
    mh = _copy_source(root, tmp_path)
    wfile = mh / "rigs/standard/weights.game_engine.json"
    raw = json.loads(wfile.read_text())
    removed = {v for v, _ in raw["weights"]["head"]}
    raw["weights"]["head"] = []
    for bone, lst in raw["weights"].items():
        raw["weights"][bone] = [p for p in lst if p[0] not in removed]
    wfile.unlink()
    wfile.write_text(json.dumps(raw))
    tpl, report = build_template(MakeHumanSource(mh), "game_engine")
    lost = sorted(v for v in removed if v < 13380)
    assert report.n_unweighted == len(lost) > 0 and report.warnings
    carriers = sorted({int(j) for j in np.unique(tpl.joint_indices[tpl.joint_weights > 0])} - {tpl.rig.joint_names.index("head")})
    heads = tpl.rig.bind_positions
    for vi in lost[:: max(1, len(lost) // 20)]:
        d = np.linalg.norm(heads[carriers] - tpl.points[vi], axis=1)
        assert tpl.joint_indices[vi, 0] == carriers[int(np.argmin(d))]
        assert tpl.joint_weights[vi].tolist() == [1.0, 0.0, 0.0, 0.0]


# ------------------------------------------------------------------ bone matrices


def _rodrigues(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _blender_to_yup_matrix():
    return np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # columns: images of Blender x, y, z


def test_bone_matrices_roll_zero_is_minimal_rotation_from_blender_y():
    rng = np.random.default_rng(0)
    d_b = rng.normal(size=(200, 3))
    d_b /= np.linalg.norm(d_b, axis=1, keepdims=True)
    d_b = d_b[d_b[:, 1] > -0.9]  # away from Blender's special-cased -Y
    c = _blender_to_yup_matrix()
    heads = rng.normal(size=(len(d_b), 3))
    tails = heads + 0.3 * (d_b @ c.T)
    m = bone_matrices(heads, tails, np.zeros(len(d_b)))
    for k, d in enumerate(d_b):
        axis = np.cross([0.0, 1.0, 0.0], d)
        r = _rodrigues(axis, math.acos(np.clip(d[1], -1, 1)))  # maps Blender +Y onto d
        want_axes = (c @ r).T  # rows: Blender X, Y, Z of the bone, expressed in Y-up
        np.testing.assert_allclose(m[k, :3, :3], want_axes, atol=1e-9)
    np.testing.assert_allclose(m[:, 3, :3], heads)


def test_bone_matrices_hand_case_and_roll():
    # A bone pointing up (Blender +Z = Y-up +Y) with roll 0: Blender gives X=(1,0,0), Z=(0,-1,0)_b.
    m = bone_matrices([[0.0, 0, 0]], [[0.0, 1, 0]], [0.0])[0]
    np.testing.assert_allclose(m[:3, :3], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], atol=1e-12)
    rng = np.random.default_rng(1)
    heads, tails = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    rolls = rng.uniform(-3, 3, 50)
    m0 = bone_matrices(heads, tails, np.zeros(50))
    m1 = bone_matrices(heads, tails, rolls)
    c, s = np.cos(rolls)[:, None], np.sin(rolls)[:, None]
    x0, y0, z0 = m0[:, 0, :3], m0[:, 1, :3], m0[:, 2, :3]
    np.testing.assert_allclose(m1[:, 1, :3], y0, atol=1e-12)
    np.testing.assert_allclose(m1[:, 0, :3], c * x0 - s * z0, atol=1e-12)  # right-handed about Y
    np.testing.assert_allclose(m1[:, 2, :3], c * z0 + s * x0, atol=1e-12)
    r = m1[:, :3, :3]
    np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    d = (tails - heads) / np.linalg.norm(tails - heads, axis=1, keepdims=True)
    np.testing.assert_allclose(r[:, 1], d, atol=1e-12)
    np.testing.assert_array_equal(m1[:, :3, 3], 0.0)
    np.testing.assert_array_equal(m1[:, 3, 3], 1.0)


def test_bone_matrices_near_blender_minus_y_stays_orthonormal():
    # Blender -Y is Y-up +Z; include the exact singularity and its neighbourhood.
    tails = np.array([[0, 0, 1.0], [1e-5, 0, 1.0], [3e-3, 2e-3, 1.0], [0.2, 0, 1.0]])
    r = bone_matrices(np.zeros((4, 3)), tails, np.array([0.0, 0.3, -1.0, 2.0]))[:, :3, :3]
    np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.broadcast_to(np.eye(3), r.shape), atol=1e-6)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-6)
    np.testing.assert_allclose(r[:, 1], tails / np.linalg.norm(tails, axis=1, keepdims=True), atol=1e-9)


# ------------------------------------------------------------------ errors


def _copy_source(root: Path, tmp_path: Path) -> Path:
    """A private copy: symlinks for every file, so tests can replace single files."""
    dst = tmp_path / "mh"
    for f in root.rglob("*"):
        if f.is_file():
            t = dst / f.relative_to(root)
            t.parent.mkdir(parents=True, exist_ok=True)
            t.symlink_to(f)
    return dst


def _replace(path: Path, text: str | bytes):
    path.unlink()
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)


def _one_line(excinfo):
    msg = str(excinfo.value)
    assert "\n" not in msg
    return msg


def test_missing_folder_and_layout(tmp_path):
    with pytest.raises(SourceError) as e:
        MakeHumanSource(tmp_path / "nowhere")
    assert "nowhere" in _one_line(e)
    (tmp_path / "rigs" / "standard").mkdir(parents=True)
    with pytest.raises(SourceError) as e:
        MakeHumanSource(tmp_path)
    assert "3dobjs/base.obj" in _one_line(e)


def test_unknown_rig_lists_rigs(source):
    with pytest.raises(SourceError) as e:
        build_template(source, "nope")
    msg = _one_line(e)
    assert "'nope'" in msg and "game_engine" in msg and "default" in msg
    with pytest.raises(ParameterError, match="max_influences=0"):
        build_template(source, "game_engine", max_influences=0)


def _obj_lines(root):
    return (root / "3dobjs" / "base.obj").read_text().split("\n")


@pytest.mark.parametrize("case", ["bad_face", "non_numeric", "truncated", "short_vertex"])
def test_malformed_obj_names_file_and_line(root, tmp_path, case):
    mh = _copy_source(root, tmp_path)
    lines = _obj_lines(root)
    first_v = next(i for i, ln in enumerate(lines) if ln.startswith("v "))
    first_f = next(i for i, ln in enumerate(lines) if ln.startswith("f "))
    if case == "bad_face":
        lines[first_f + 5] = "f 1/1 2/2 99999/3 4/4"
        want = f"line {first_f + 6}"
    elif case == "non_numeric":
        lines[first_v + 7] = "v 0.1 abc 0.3"
        want = f"line {first_v + 8}"
    elif case == "short_vertex":
        lines[first_v + 9] = "v 0.1 0.2"
        want = f"line {first_v + 10}"
    else:
        lines = lines[: first_v + 10000]
        want = "10000 vertices"
    _replace(mh / "3dobjs" / "base.obj", "\n".join(lines))
    with pytest.raises(SourceError) as e:
        MakeHumanSource(mh).base_mesh()
    msg = _one_line(e)
    assert "base.obj" in msg and want in msg, msg


def test_malformed_json_names_file_and_position_or_key(root, tmp_path):
    mh = _copy_source(root, tmp_path)
    rig = mh / "rigs/standard/rig.game_engine.json"
    text = (root / "rigs/standard/rig.game_engine.json").read_text()
    _replace(rig, text[: len(text) // 2])
    with pytest.raises(SourceError) as e:
        MakeHumanSource(mh).rig_spec("game_engine")
    assert "rig.game_engine.json" in _one_line(e) and "line" in str(e.value) and "column" in str(e.value)

    raw = json.loads(text)
    del raw["calf_l"]["head"]
    _replace(rig, json.dumps(raw))
    with pytest.raises(SourceError) as e:
        MakeHumanSource(mh).rig_spec("game_engine")
    assert "'calf_l.head'" in _one_line(e)

    raw = json.loads(text)
    raw["calf_l"]["parent"] = "no_such_bone"
    _replace(rig, json.dumps(raw))
    with pytest.raises(SourceError, match="calf_l.parent"):
        MakeHumanSource(mh).rig_spec("game_engine")

    _replace(rig, text)
    _replace(mh / "rigs/standard/weights.game_engine.json", json.dumps({"version": 1}))
    with pytest.raises(SourceError, match="weights.game_engine.json.*'weights'"):
        build_template(MakeHumanSource(mh), "game_engine")


def test_malformed_target_names_file_and_line(root, tmp_path):
    mh = _copy_source(root, tmp_path)
    rel = "macrodetails/caucasian-female-young.target.gz"
    lines = gzip.decompress((root / "targets" / rel).read_bytes()).decode().split("\n")
    lines[41] = "42 0.1 zz 0.3"
    _replace(mh / "targets" / rel, gzip.compress("\n".join(lines).encode()))
    with pytest.raises(SourceError) as e:
        MakeHumanSource(mh).target(rel)
    msg = _one_line(e)
    assert "caucasian-female-young.target.gz" in msg and "line 42" in msg
    assert MakeHumanSource(mh).target("macrodetails/does-not-exist") is None


def test_template_from_subset_equals_template_from_full_folder(root):
    other = [c for c in CANDIDATES if c != root and (c / "3dobjs" / "base.obj").is_file()]
    if not other:
        pytest.skip("only one MakeHuman folder available")
    a, _ = build_template(MakeHumanSource(root), "game_engine")
    b, _ = build_template(MakeHumanSource(other[0]), "game_engine")
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.rig.bind_transforms, b.rig.bind_transforms)
    np.testing.assert_array_equal(a.joint_weights, b.joint_weights)

