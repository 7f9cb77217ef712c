"""adopt-template on a Blender-made studio rig (tests/fixtures/rig/, made by tools/make_blender_rig.py)."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from usdbody.adopt.carry import surface_regressor
from usdbody.adopt.register import part_labels
from usdbody.adopt.surface import closest_points, triangulate
from usdbody.method.anthropometry import measure
from usdbody.method.landmarks import Landmarks, template_landmarks
from usdbody.cli import main
from usdbody.usdio import skel as skel_io
from usdbody.usdio.surface_map import read_surface_maps

from conftest import REPO, SAMPLE

RIG = REPO / "tests" / "fixtures" / "rig" / "char_rig.usdc"
TEMPLATE = SAMPLE / "template.usda"


def _tool():
    spec = importlib.util.spec_from_file_location("adopt_check", REPO / "tools" / "adopt_check.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def adopted(tmp_path_factory):
    """(adopted template path, sample women transferred onto it) through the CLI."""
    return _tool().adopted(tmp_path_factory.mktemp("adopt"))


@pytest.fixture(scope="module")
def rig_in():
    return skel_io.read_template(RIG)


@pytest.fixture(scope="module")
def reference():
    return skel_io.read_template(TEMPLATE)


def test_closest_points_agree_with_an_exhaustive_search(reference):
    tris = triangulate(reference.face_vertex_counts, reference.face_vertex_indices)
    rng = np.random.default_rng(3)
    q = reference.points[rng.choice(reference.n_vertices, 60, replace=False)] + rng.normal(0, 0.01, (60, 3))
    idx, bary, dist = closest_points(reference.points, tris, q)
    assert np.all(bary >= -1e-12) and np.allclose(bary.sum(1), 1)
    assert np.allclose(np.linalg.norm(np.einsum("ik,ikc->ic", bary, reference.points[idx]) - q, axis=1), dist)
    # Exhaustive reference: every triangle, by dense sampling of barycentric coordinates near the winner
    # is not independent, so instead the minimum over all triangles of the closed-form distance.
    from usdbody.adopt.surface import _closest_on_triangles

    a, b, c = (reference.points[tris[:, k]] for k in range(3))
    for i in range(len(q)):
        qi = np.repeat(q[i][None], len(tris), 0)
        bb = _closest_on_triangles(qi, a, b, c)
        d = np.linalg.norm(bb[:, :1] * a + bb[:, 1:2] * b + bb[:, 2:] * c - qi, axis=1)
        assert dist[i] == pytest.approx(d.min(), abs=1e-12)
    # and the closed form against brute-force sampling of one triangle
    s = np.stack(np.meshgrid(np.linspace(0, 1, 201), np.linspace(0, 1, 201)), -1).reshape(-1, 2)
    s = s[s.sum(1) <= 1]
    tri = reference.points[tris[100]]
    p = tri.mean(0) + np.array([0.004, 0.003, -0.002])
    samples = tri[0] + s[:, :1] * (tri[1] - tri[0]) + s[:, 1:] * (tri[2] - tri[0])
    bb = _closest_on_triangles(p[None], *(tri[k][None] for k in range(3)))[0]
    assert np.linalg.norm(bb @ tri - p) <= np.linalg.norm(samples - p, axis=1).min() + 1e-9


def test_the_rig_is_kept_and_carries_maps(adopted, rig_in, reference):
    tpl, _ = adopted
    t = skel_io.read_template(tpl)
    assert t.rig.joint_paths == rig_in.rig.joint_paths and t.rig.joint_names[1] == "char_pelvis"
    assert np.array_equal(t.rig.parents, rig_in.rig.parents)
    assert np.array_equal(t.face_vertex_indices, rig_in.face_vertex_indices)
    assert np.array_equal(t.joint_indices, rig_in.joint_indices)
    assert np.allclose(t.joint_weights, rig_in.joint_weights, atol=1e-7)
    assert np.allclose(t.uvs, rig_in.uvs)
    assert np.allclose(t.points, rig_in.points, atol=1e-6)
    assert t.info["sex"] == "female" and len(t.info["joint_matches"]) == 53
    maps = read_surface_maps(tpl)
    assert maps.from_reference.target_vertices == t.n_vertices == 7359
    assert maps.to_reference.target_vertices == reference.n_vertices
    # Both maps put each surface on the other: the reference mapped onto the rig is the rig's rest shape.
    assert np.abs(maps.from_reference(reference.points) - t.points).max() < 2e-3
    assert np.linalg.norm(maps.to_reference(t.points) - reference.points, axis=1).mean() < 2e-4
    # The regressor gives the rig's own joints on its rest shape.
    assert np.linalg.norm(t.joint_regressor(t.points) - t.rig.bind_positions, axis=1).max() < 3e-3


def test_the_adopted_rig_measures_like_its_source(adopted, reference):
    tpl, _ = adopted
    m = _tool().measurements(tpl)
    assert abs(m["stature_cm"][2]) <= 0.5
    assert abs(m["waist_cm"][2]) <= 2 and abs(m["hip_cm"][2]) <= 2
    assert abs(m["neck_cm"][2]) <= 4


def test_landmarks_round_trip_with_weights(adopted):
    t = skel_io.read_template(adopted[0])
    lm = template_landmarks(t)
    assert lm.n_vertices == 7359 and lm.girths["waist"].weights
    again = Landmarks.from_json(lm.to_json())
    for g in lm.girths:
        for f, w in lm.girths[g].weights.items():
            assert np.array_equal(again.girths[g].weights[f], w)
    # A weighted set's mean is the plain mean of the reference's set, read through the map.
    maps = read_surface_maps(adopted[0])
    ref_lm = template_landmarks(None)
    ref = skel_io.read_template(TEMPLATE)
    body = maps.to_reference(t.points)  # the reference's vertices on the rig's surface
    for g in ("waist", "neck"):
        a = lm.girths[g].set_mean(t.points[None], "from_vertices")[0]
        b = ref.points[ref_lm.girths[g].from_vertices].mean(0)
        c = body[ref_lm.girths[g].from_vertices].mean(0)
        assert np.linalg.norm(a - c) < 1e-9 and np.linalg.norm(a - b) < 1e-3


def test_joints_land_where_makehumans_rules_put_them(adopted):
    e, names = _tool().joint_errors(adopted[0], 5)
    assert len(names) == 53 and e.shape == (10, 53)
    assert e.mean() <= 3e-3 and np.percentile(e, 95) <= 8e-3


def test_a_model_on_transferred_women_modifies_toward_the_heavier_twin(adopted):
    r = _tool().modification(*adopted, 8)
    assert r[:, 1].mean() <= 0.7 * r[:, 0].mean()


def test_the_pipeline_runs_on_the_adopted_rig(adopted, tmp_path, capsys):
    tpl, women = adopted
    model, rigged, shapes = tmp_path / "m.usdc", tmp_path / "f.usda", tmp_path / "fs.usda"
    assert main(["fit", "--template", str(tpl), "--examples", str(women), "--out", str(model)]) == 0
    assert main(["rig", str(women), "--body", "female_007", "--template", str(tpl), "--out", str(rigged)]) == 0
    assert main(["modify", str(model), str(rigged), "--variant", "heavy:fat_percent=32", "--out", str(shapes)]) == 0
    walk = tmp_path / "w.usda"
    # The bundled walk names MakeHuman's joints; it plays through the adopted rig's joint matches.
    assert main(["animate", str(shapes), "--animation", str(SAMPLE / "motions" / "walk_procedural.usda"),
                 "--out", str(walk)]) == 0
    assert "53 of 53 joints driven" in capsys.readouterr().out
    flat = tmp_path / "heavy.usda"
    assert main(["export-variant", str(shapes), "--variant", "heavy", "--out", str(flat)]) == 0
    assert main(["validate", str(walk)]) == 0
    # The rigged body measures on its own (it carries the rig's landmarks), like the set entry with --template.
    capsys.readouterr()
    assert main(["measure", str(rigged), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)["bodies"][0]
    assert main(["measure", str(women), "--body", "female_007", "--template", str(tpl), "--json"]) == 0
    b = json.loads(capsys.readouterr().out)["bodies"][0]
    assert a["waist_cm"] == pytest.approx(b["waist_cm"], abs=0.05)
    assert main(["measure", str(flat), "--sex", "female", "--json"]) == 0
    heavy = json.loads(capsys.readouterr().out)["bodies"][0]
    assert heavy["fat_percent"] > a["fat_percent"] + 5
    h = skel_io.read_template(flat)
    assert h.n_vertices == 7359 and h.rig.joint_names[0] == "char_Root"


def test_transfer_back_and_refusals(adopted, tmp_path, capsys):
    tpl, women = adopted
    back = tmp_path / "back.usdc"
    capsys.readouterr()
    assert main(["transfer", str(women), "--to", str(tpl), "--json", "--out", str(back)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "usdbody.transfer/1" and doc["direction"] == "to_reference" and doc["vertices"] == 13380
    from usdbody.usdio.examples import read_examples

    orig = read_examples(SAMPLE / "examples_female.usdc")
    b = read_examples(back)
    err = np.linalg.norm(b.points - orig.points, axis=2)
    assert b.names == orig.names and err.mean() < 1e-3
    assert np.allclose(b.reference_joints, orig.reference_joints)
    capsys.readouterr()
    out = tmp_path / "x.usdc"
    assert main(["transfer", str(SAMPLE / "examples_female.usdc"), "--to", str(TEMPLATE), "--out", str(out)]) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and "no surface map" in line and not out.exists()
    assert main(["measure", str(women), "--body", "female_000"]) == 2
    assert "adopt-template" in capsys.readouterr().err


def _refused(capsys, argv, out, *needles):
    capsys.readouterr()
    assert main(["adopt-template", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    assert not out.exists()
    return err


def test_bad_rigs_are_refused(tmp_path, capsys, reference):
    out = tmp_path / "t.usda"
    # A raised left arm: the arm's vertices turned 70 degrees up about the shoulder.
    names = reference.rig.joint_names
    dom = reference.joint_indices[np.arange(reference.n_vertices), np.argmax(reference.joint_weights, 1)]
    arm = np.isin(dom, [i for i, lab in enumerate(part_labels(names)) if lab == "left arm"])
    shoulder = reference.rig.bind_positions[names.index("upperarm_l")]
    side = np.sign(shoulder[0])
    a = np.radians(70) * side
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    pts = reference.points.copy()
    pts[arm] = (pts[arm] - shoulder) @ rz.T + shoulder
    skel_io.write_template(reference.replace(points=pts, joint_regressor=None), tmp_path / "raised.usdc")
    err = _refused(capsys, [str(tmp_path / "raised.usdc")], out, "left arm", "dress pose")
    assert "right arm" not in err and "leg" not in err
    # Not a body: a standing column of the template's height.
    col = reference.points.copy()
    h = (col[:, 1] - col[:, 1].min()) / np.ptp(col[:, 1])
    ang = np.arctan2(col[:, 2], col[:, 0])
    col[:, 0], col[:, 2] = 0.25 * np.cos(ang) * (0.5 + h), 0.25 * np.sin(ang) * (0.5 + h)
    skel_io.write_template(reference.replace(points=col, joint_regressor=None), tmp_path / "column.usdc")
    _refused(capsys, [str(tmp_path / "column.usdc"), "--sex", "female"], out, "column.usdc")
    # A joint map naming a joint the rig does not have.
    jm = tmp_path / "map.txt"
    jm.write_text("char_pelvis pelvis\nchar_tail pelvis\n")
    _refused(capsys, [str(RIG), "--joint-map", str(jm)], out, "map.txt", "char_tail")
    jm.write_text(json.dumps({"char_pelvis": "tailbone"}))
    _refused(capsys, [str(RIG), "--joint-map", str(jm)], out, "tailbone", "reference")


def test_joints_without_a_match_follow_the_surface(rig_in, reference):
    from usdbody.adopt.adopt import adopt

    a = adopt(rig_in, reference, joint_map={"char_spine_02": None, "char_head": "head"})
    assert "char_spine_02" not in a.matches and a.matches["char_head"] == "head"
    j = rig_in.rig.joint_names.index("char_spine_02")
    reg = a.template.joint_regressor
    assert reg.weights[j].sum() == pytest.approx(1.0)
    assert np.linalg.norm(reg(rig_in.points)[j] - rig_in.rig.bind_positions[j]) < 1e-9
    idx, w = surface_regressor(rig_in.points, np.array([0.0, 0.3, 0.0]))
    assert w @ rig_in.points[idx] == pytest.approx([0.0, 0.3, 0.0], abs=1e-9)
    # Affine: it commutes with a rigid motion of the body.
    rz = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert np.allclose(reg(rig_in.points @ rz.T + 0.5)[j], reg(rig_in.points)[j] @ rz.T + 0.5)


def test_adopting_is_deterministic(adopted, tmp_path):
    again = tmp_path / "again.usda"
    assert main(["adopt-template", str(RIG), "--sex", "female", "--out", str(again)]) == 0
    assert again.read_bytes() == adopted[0].read_bytes()


def test_a_rig_unlike_the_reference_is_registered_through_the_shape_prior(tmp_path, reference, capsys):
    """A held-back MakeHuman man as the "studio rig": his true correspondence with the reference is
    known (same vertex order), so the surface map must come out close to the identity."""
    from usdbody.commands.rig import rig_loaded
    from usdbody.makehuman.source import MakeHumanSource
    from usdbody.makehuman.population import sample_population
    from usdbody.usdio.bodies import LoadedBody

    held = sample_population(MakeHumanSource(SAMPLE / "makehuman"), 1, "male", 778, template=reference)
    rig = rig_loaded(reference, LoadedBody("held", "male", held.points[0])).replace(joint_regressor=None, info={})
    skel_io.write_template(rig, tmp_path / "held.usda")
    out = tmp_path / "held_template.usda"
    assert main(["adopt-template", str(tmp_path / "held.usda"), "--sex", "male", "--json", "--out", str(out)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["schema"] == "usdbody.adopt-template/1"
    assert rep["registration"].startswith("scan registration") and rep["matched_joints"] == 53
    maps = read_surface_maps(out)
    slide = np.linalg.norm(maps.from_reference(reference.points) - reference.points, axis=1)
    assert slide.mean() < 4e-3
    t = skel_io.read_template(out)
    a = measure(t.points, t.face_vertex_counts, t.face_vertex_indices, "male", template_landmarks(t)).as_records()[0]
    b = measure(held.points[0], reference.face_vertex_counts, reference.face_vertex_indices, "male").as_records()[0]
    for k, tol in (("stature_cm", 0.5), ("waist_cm", 2), ("hip_cm", 2), ("neck_cm", 4)):
        assert abs(a[k] - b[k]) <= tol / 100 * b[k], (k, a[k], b[k])


def test_register_puts_scans_straight_onto_the_adopted_rig(adopted, tmp_path, reference):
    """usdbody register with the adopted template and a prior of the transferred women: a synthetic
    scan of a held-back woman lands on the rig's topology where her true body, mapped, lies."""
    import trimesh

    from usdbody.makehuman.source import MakeHumanSource
    from usdbody.makehuman.population import sample_population
    from usdbody.registration.synthetic import make_scan
    from usdbody.usdio.examples import read_examples

    tpl, women = adopted
    held = sample_population(MakeHumanSource(SAMPLE / "makehuman"), 1, "female", 779, template=reference)
    v, f, _, _ = make_scan(held.points[0], reference.face_vertex_counts, reference.face_vertex_indices,
                           np.random.default_rng(0), pitch=0.006)
    scan = tmp_path / "scan.ply"
    trimesh.Trimesh(v, f, process=False).export(scan)
    out = tmp_path / "scan_on_rig.usdc"
    assert main(["register", "--template", str(tpl), "--examples", str(women), "--sex", "female", str(scan),
                 "--out", str(out)]) == 0
    got = read_examples(out).points[0]
    truth = read_surface_maps(tpl).from_reference(held.points[0])
    assert got.shape == (7359, 3)
    # Registering onto the MakeHuman template and transferring gives the same (both about 7 mm on
    # this scan with issue #14's registration at the time of writing).
    assert np.linalg.norm(got - truth, axis=1).mean() < 1e-2


def test_the_pose_check_passes_bodies_unlike_the_reference_and_refuses_turned_limbs(reference):
    """MakeHuman bodies over wide slider ranges are in the reference's dress pose; a leg turned 15
    degrees out is not."""
    from usdbody.adopt.register import pose_problem, refine_similarity, similarity
    from usdbody.method.jointregressor import wide_bodies
    from usdbody.makehuman.source import MakeHumanSource

    tris = triangulate(reference.face_vertex_counts, reference.face_vertex_indices)

    def problem(p):
        s, t = refine_similarity(reference.points, p, tris, *similarity(reference.points, p))
        return pose_problem(reference, reference.points * s + t, p, tris, "body")

    # Of these 8, number 6 is heavy (weight slider 0.84) and number 7's arms lie a median 5 cm off the reference's: with a
    # 5 cm tolerance both were refused.
    wide = wide_bodies(MakeHumanSource(SAMPLE / "makehuman"), reference, 8, 31337)
    assert [problem(wide.points[i]) for i in (0, 6, 7)] == [None] * 3
    names = reference.rig.joint_names
    leg = np.isin(reference.joint_indices[np.arange(reference.n_vertices), np.argmax(reference.joint_weights, 1)],
                  [i for i, lab in enumerate(part_labels(names)) if lab == "right leg"])
    hip = reference.rig.bind_positions[names.index("thigh_r")]
    a = np.radians(15) * np.sign(hip[0])
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    p = reference.points.copy()
    p[leg] = (p[leg] - hip) @ rz.T + hip
    why = problem(p)
    assert why is not None and "right leg" in why and "arm" not in why


def test_a_3k_vertex_rig_measures_like_its_source(reference):
    """The same Blender rig decimated to 2,945 vertices (tools/make_blender_rig.py --ratio 0.22)."""
    from usdbody.adopt.adopt import adopt

    rig = skel_io.read_template(RIG.with_name("char_rig_3k.usdc"))
    a = adopt(rig, reference, sex="female")
    t = a.template
    m = measure(t.points, t.face_vertex_counts, t.face_vertex_indices, "female", template_landmarks(t)).as_records()[0]
    m0 = measure(reference.points, reference.face_vertex_counts, reference.face_vertex_indices, "female").as_records()[0]
    for k, tol in (("stature_cm", 0.5), ("waist_cm", 2), ("hip_cm", 2), ("neck_cm", 4), ("chest_cm", 2),
                   ("abdomen_cm", 2), ("thigh_cm", 2), ("upper_arm_cm", 2), ("calf_cm", 2)):
        assert abs(m[k] - m0[k]) <= tol / 100 * m0[k], (k, m[k], m0[k])


@pytest.mark.slow
def test_demo_runs_on_the_adopted_rig(adopted, tmp_path, capsys):
    """The whole demo on the studio rig (about 30 s): every output has the rig's joints and vertices."""
    out = tmp_path / "demo"
    assert main(["demo", "--template", str(adopted[0]), "--out", str(out)]) == 0
    shapes = sorted(out.glob("*_shapes.usdc"))
    assert len(shapes) == 2 and (out / "examples_female_on_template.usdc").is_file()
    from usdbody.usdio.bodies import load_bodies

    for b in load_bodies(str(shapes[0]), all_variants=True):
        assert b.points.shape == (7359, 3) and b.rigged.rig.joint_names[1] == "char_pelvis"


def test_a_joint_map_pairs_a_joint_the_positions_do_not(rig_in, reference):
    """A studio knee placed 5 cm from MakeHuman's: by position it is nobody's and keeps its own place;
    through --joint-map it lands where MakeHuman's calf_l would, on any body."""
    from usdbody.adopt.adopt import adopt
    from usdbody.types import Rig

    j = rig_in.rig.joint_names.index("char_calf_l")
    bind = rig_in.rig.bind_transforms.copy()
    bind[j, 3, :3] += [0.0, 0.0, 0.05]
    moved = rig_in.replace(rig=Rig(rig_in.rig.joint_paths, rig_in.rig.parents, bind, rig_in.rig.rest_transforms))
    by_position = adopt(moved, reference)
    assert "char_calf_l" not in by_position.matches and len(by_position.matches) == 52
    reg = by_position.template.joint_regressor
    assert np.linalg.norm(reg(moved.points)[j] - bind[j, 3, :3]) < 1e-9
    mapped = adopt(moved, reference, joint_map={"char_calf_l": "calf_l"})
    assert mapped.matches["char_calf_l"] == "calf_l"
    k = reference.rig.joint_names.index("calf_l")
    body = reference.points * [1.05, 1.0, 0.95]  # another body, mapped onto the rig
    on_rig = mapped.from_reference(body)
    got = mapped.template.joint_regressor(on_rig)[j]
    assert np.linalg.norm(got - reference.joint_regressor(body)[k]) < 2e-3


def test_inputs_and_their_layers_are_never_overwritten(adopted, tmp_path, capsys):
    import shutil

    tpl, women = adopted
    before, set_before = tpl.read_bytes(), women.read_bytes()
    ref = tmp_path / "reference.usda"
    shutil.copy(TEMPLATE, ref)
    capsys.readouterr()
    assert main(["adopt-template", str(RIG), "--reference", str(ref), "--out", str(ref)]) == 2
    assert main(["transfer", str(women), "--to", str(tpl), "--out", str(tpl)]) == 2
    # A set that only sublayers the transferred one: writing over the layer it pulls in is refused too.
    wrapper = tmp_path / "wrapper.usda"
    wrapper.write_text(f'#usda 1.0\n(\n    defaultPrim = "Examples"\n    subLayers = [@{women}@]\n)\n')
    assert main(["transfer", str(wrapper), "--to", str(tpl), "--out", str(women)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all("input" in e for e in err), err
    assert tpl.read_bytes() == before and women.read_bytes() == set_before
    assert ref.read_bytes() == TEMPLATE.read_bytes()
