"""`usdbody register` on scans made from held-back MakeHuman bodies (not in the sample sets).

Scans: voxel remesh (8 mm here for speed; 4 mm in the opt-in run and the benchmark), Taubin
smoothing, 0.7 mm noise along the normals, no soles, a 3.5 cm hole, shuffled vertices, random
heading and place on the floor. One scan also lacks the top of its head; one has both arms raised
by 8 degrees (posed with usdbody's own rig and UsdSkel-convention skinning). Truth is compared
after a rigid alignment (Kabsch) only; measurements come from usdbody.method.anthropometry on both bodies.

Budget: about 35 s on an idle 2-core machine. `pytest -m slow tests/test_register.py` runs 6 more
bodies (women and men) at 4 mm instead.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from conftest import SAMPLE
from usdbody.method.anthropometry import measure
from usdbody.cli import main
from usdbody.makehuman.source import MakeHumanSource
from usdbody.makehuman.population import sample_population
from usdbody.registration.synthetic import make_scan, raise_arms
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io

TEMPLATE = SAMPLE / "template.usda"
HELD_BACK_SEED = 777  # the sample sets use seeds 1 and 2, the held-back modifier check 4242


@pytest.fixture(scope="module")
def template():
    return skel_io.read_template(TEMPLATE)


def kabsch_error(a, b):
    """Per-vertex distances (n,) after the best rigid alignment of a onto b."""
    ac, bc = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ac).T @ (b - bc))
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag([1.0, 1.0, d]) @ vt
    return np.linalg.norm((a - ac) @ r + bc - b, axis=1)


def write_scans(folder, template, sex, count, seed, pitch, raised=(-1,)):
    """Scans as PLY files; returns (paths, true bodies (count, n, 3), rigid maps)."""
    source = MakeHumanSource(SAMPLE / "makehuman")
    truth = sample_population(source, count, sex, seed, template=template).points
    paths, maps = [], []
    for i, body in enumerate(truth):
        rng = np.random.default_rng(seed * 100 + i)
        shaped = raise_arms(template, body, 8.0) if i in [r % count for r in raised] else body
        # Scan 1 also lacks the top of its head (5 cm), as scans often do.
        v, f, rot, trans = make_scan(shaped, template.face_vertex_counts, template.face_vertex_indices, rng,
                                     pitch=pitch, head_hole=0.05 if i == 1 else 0.0)
        path = folder / f"{sex}_scan_{i}.ply"
        trimesh.Trimesh(v, f, process=False).export(str(path))
        paths.append(path)
        maps.append((rot, trans))
    return paths, truth, maps


def run_cli(*argv):
    return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def registered(tmp_path_factory, template):
    folder = tmp_path_factory.mktemp("register")
    paths, truth, maps = write_scans(folder, template, "female", 3, HELD_BACK_SEED, 0.008)
    out = folder / "registered.usdc"
    assert run_cli("register", "--template", TEMPLATE, *paths, "--jobs", "2", "--out", out) == 0
    return paths, truth, maps, out


@pytest.fixture(scope="module")
def female_model(tmp_path_factory):
    model = tmp_path_factory.mktemp("model") / "model.usdc"
    assert run_cli("fit", "--template", TEMPLATE, "--examples", SAMPLE / "examples_female.usdc", "--out", model) == 0
    return model


def check_accuracy(template, bodies, truth, sexes):
    m_reg = measure(bodies.points, template.face_vertex_counts, template.face_vertex_indices, sexes)
    m_true = measure(truth, template.face_vertex_counts, template.face_vertex_indices, sexes)
    for i in range(len(truth)):
        e = kabsch_error(bodies.points[i], truth[i])
        assert e.mean() <= 0.010, (bodies.names[i], e.mean())
        assert np.percentile(e, 95) <= 0.025, (bodies.names[i], np.percentile(e, 95))
        assert abs(m_reg.stature_cm[i] - m_true.stature_cm[i]) <= 1.0
        assert abs(m_reg.waist_cm[i] / m_true.waist_cm[i] - 1) <= 0.02
        assert abs(m_reg.hip_cm[i] / m_true.hip_cm[i] - 1) <= 0.02


def test_registered_scans_match_the_true_bodies(registered, template):
    paths, truth, _, out = registered
    bodies = examples_io.read_examples(out, template)
    assert bodies.names == tuple(p.stem for p in paths)
    check_accuracy(template, bodies, truth, bodies.sexes)


def test_provenance_records_source_settings_placement_and_quality(registered, template):
    paths, truth, maps, out = registered
    bodies = examples_io.read_examples(out, template)
    for i, prov in enumerate(bodies.provenance):
        assert prov["source_file"] == paths[i].name
        assert prov["source_sha256"] == hashlib.sha256(paths[i].read_bytes()).hexdigest()
        assert prov["settings"]["fit"]["pose_sd_deg"] > 0 and prov["prior"]["components"] == 40
        q = prov["quality"]
        assert 0 < q["surface_distance_mean_mm"] <= q["surface_distance_p95_mm"] <= q["surface_distance_max_mm"]
        assert 0.9 <= q["scan_share_used"] <= 1.0
        # The placement takes the scan's points into the template frame: they land on the body.
        scan = trimesh.load(str(paths[i]), process=False)
        placement = np.array(prov["placement"]["scan_to_template"])
        assert np.allclose(placement[:3, :3] @ placement[:3, :3].T, np.eye(3), atol=1e-6)
        moved = np.asarray(scan.vertices) @ placement[:3, :3] + placement[3, :3]
        # (nearest body vertex: the body's vertices are about 1 cm apart)
        d, _ = cKDTree(bodies.points[i]).query(moved)
        assert np.median(d) < 0.01
        # Its rotation is the scan's heading (the synthetic scan turned the body by maps[i][0]).
        rot = maps[i][0]
        angle = np.degrees(np.arccos(np.clip((np.trace(placement[:3, :3].T @ rot) - 1) / 2, -1, 1)))
        assert angle < 3.0


def test_one_scan_alone_gives_the_same_body_and_a_set_that_needs_no_body_option(registered, template, tmp_path,
                                                                                female_model):
    paths, _, _, out = registered
    one = tmp_path / "one.usdc"
    assert run_cli("register", "--template", TEMPLATE, paths[0], "--out", one) == 0
    single = examples_io.read_examples(one, template)
    many = examples_io.read_examples(out, template)
    # Worker processes and a serial run give the same numbers.
    assert np.array_equal(single.points[0], many.points[0])
    assert run_cli("measure", one) == 0
    assert run_cli("rig", one, "--template", TEMPLATE, "--out", tmp_path / "rig.usda") == 0
    assert run_cli("modify", female_model, one, "--variant", "heavier:fat_percent=33", "--out", tmp_path / "v.usda") == 0


def test_registered_set_fits_a_model(registered, tmp_path):
    *_, out = registered
    assert run_cli("fit", "--template", TEMPLATE, "--examples", out, "--params", "stature_cm",
                   "--max-components", "2", "--out", tmp_path / "m.usdc") == 0


def test_a_bad_scan_in_a_batch_is_named_and_nothing_is_written_unless_skip_bad(registered, template, tmp_path, capsys,
                                                                              female_model):
    paths, *_ = registered
    bad = tmp_path / "flat.obj"
    trimesh.creation.box(extents=(0.6, 0.3, 1.8)).subdivide().subdivide().subdivide().export(str(bad))
    out = tmp_path / "set.usdc"
    assert run_cli("register", "--template", TEMPLATE, paths[1], bad, "--json", "--progress", "--out", out) == 2
    captured = capsys.readouterr()
    assert not out.exists()
    assert "flat.obj" in captured.err and "--mesh-up" in captured.err
    assert "register:" in captured.err and "/2" in captured.err  # the progress bar, on stderr only
    report = json.loads(captured.out)  # stdout holds the JSON document and nothing else
    assert report["schema"] == "usdbody.register/1"
    assert [s["ok"] for s in report["scans"]] == [True, False] and report["written"] is None
    # --skip-bad writes the good one; here with the prior taken from a fitted model's bodies.
    assert run_cli("register", "--template", TEMPLATE, paths[1], bad, "--skip-bad", "--model", female_model,
                   "--out", out) == 0
    bodies = examples_io.read_examples(out, template)
    assert bodies.names == (paths[1].stem,)
    assert "model" in bodies.provenance[0]["prior"]["source"]
    _, truth, *_ = registered
    assert kabsch_error(bodies.points[0], truth[1]).mean() <= 0.010


def test_landmarks_given_in_the_scan_files_coordinates(registered, template, tmp_path):
    from usdbody.registration.landmarks import template_landmarks

    paths, truth, maps, _ = registered  # scan 0 is in the dress pose, so its true landmarks are known
    rot, trans = maps[0]
    points = {name: (truth[0][v] @ rot.T + trans).tolist() for name, v in template_landmarks(template).items()}
    lm = tmp_path / "landmarks.json"
    lm.write_text(json.dumps({paths[0].stem: points}))
    out = tmp_path / "lm.usdc"
    assert run_cli("register", "--template", TEMPLATE, paths[0], "--landmarks", lm, "--out", out) == 0
    bodies = examples_io.read_examples(out, template)
    assert bodies.provenance[0]["landmarks"] is True
    assert kabsch_error(bodies.points[0], truth[0]).mean() <= 0.010
    lm.write_text(json.dumps({"someone_else": points}))
    assert run_cli("register", "--template", TEMPLATE, paths[0], "--landmarks", lm, "--out", out) == 2


@pytest.mark.slow
@pytest.mark.parametrize("sex,seed", [("female", 778), ("male", 779)])
def test_registration_at_4_mm(tmp_path, template, sex, seed):
    paths, truth, _ = write_scans(tmp_path, template, sex, 3, seed, 0.004, raised=(0,))
    out = tmp_path / "set.usdc"
    assert run_cli("register", "--template", TEMPLATE, *paths, "--sex", sex, "--jobs", "2", "--out", out) == 0
    bodies = examples_io.read_examples(out, template)
    check_accuracy(template, bodies, truth, bodies.sexes)
