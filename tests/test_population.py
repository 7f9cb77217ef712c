"""Population generator: slider statistics, determinism, provenance round trip, adult statures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from usdbody.errors import ParameterError, SourceError
from usdbody.makehuman.source import Macros, MakeHumanSource, build_template, evaluate_placements
from usdbody.makehuman.population import (
    RANGES,
    REGIONS,
    body_from_provenance,
    copula_rho,
    draw_macros,
    local_modifier_names,
    sample_population,
)

REPO = Path(__file__).resolve().parents[1]
FULL = REPO.parent / "shared" / "makehuman"
SUBSET = REPO / "sample_assets" / "makehuman"


@pytest.fixture(scope="module")
def source():
    # The vendored subset carries every target the generator uses; ../shared is the fallback.
    for root in (SUBSET, FULL):
        if (root / "targets" / "target.json").is_file():
            return MakeHumanSource(root)
    pytest.skip(f"the population needs the MakeHuman body targets ({SUBSET} or {FULL})")


@pytest.fixture(scope="module")
def women(source):
    return sample_population(source, 60, "female", seed=11)


@pytest.fixture(scope="module")
def men(source):
    return sample_population(source, 60, "male", seed=12)


# ------------------------------------------------------------------ sliders (no mesh needed)


@pytest.mark.parametrize("skew", [-0.6, 0.0, 0.35])
def test_copula_gives_requested_slider_correlation(skew):
    ms = draw_macros(np.random.default_rng(5), 20000, "female", skew)
    h = np.array([m.height for m in ms])
    w = np.array([m.weight for m in ms])
    assert np.corrcoef(h, w)[0, 1] == pytest.approx(skew, abs=0.02)
    # Uniform marginals: weight over [0, 1], height over the sex's range.
    assert w.mean() == pytest.approx(0.5, abs=0.01) and w.std() == pytest.approx(np.sqrt(1 / 12), abs=0.01)
    lo, hi = RANGES["female"]["height"]
    assert lo <= h.min() and h.max() <= hi and w.min() < 0.01 and w.max() > 0.99


def test_copula_rho_inverts_the_uniform_correlation_formula():
    for r in (-0.9, -0.6, 0.0, 0.4):
        assert 6 / np.pi * np.arcsin(copula_rho(r) / 2) == pytest.approx(r, abs=1e-12)


def test_draw_macros_are_adult_and_sexed():
    for sex, g in (("female", 0.0), ("male", 1.0)):
        ms = draw_macros(np.random.default_rng(0), 500, sex)
        assert all(m.gender == g and m.age >= 0.5 for m in ms)
        eth = np.array([[m.african, m.asian, m.caucasian] for m in ms])
        np.testing.assert_allclose(eth.sum(axis=1), 1.0)


# ------------------------------------------------------------------ modifiers


def test_local_modifier_adds_its_target_exactly(source):
    name = "legs/upperleg-fat-decr-incr"
    pos, neg = source.modifiers()[name]
    assert len(pos) == 2 and all("incr" in p for p in pos) and all("decr" in n for n in neg)
    base = source.body_points(Macros())
    for v, rels in ((0.3, pos), (-0.7, neg)):
        want = base.copy()
        for rel in rels:
            idx, off = source.target(rel)
            want[idx] += abs(v) * 0.1 * off
        np.testing.assert_allclose(source.body_points(Macros(), {name: v}), want, atol=1e-12)
    with pytest.raises(ParameterError, match="1.5"):
        source.body_points(Macros(), {name: 1.5})
    with pytest.raises(ParameterError, match="no-such"):
        source.body_points(Macros(), {"legs/no-such": 0.1})


def test_eligible_modifiers(source):
    f, m = local_modifier_names(source, "female"), local_modifier_names(source, "male")
    for names in (f, m):
        assert names == sorted(names) and len(names) >= 40
        assert {n.split("/")[0] for n in names} <= set(REGIONS)
        assert not any("-trans-" in n or "pregnant" in n for n in names)
    assert any(n.startswith("breast/") for n in f) and not any(n.startswith("breast/") for n in m)


# ------------------------------------------------------------------ populations


def test_same_seed_same_bodies_and_provenance_round_trip(source):
    a = sample_population(source, 4, "female", seed=3)
    b = sample_population(source, 4, "female", seed=3)
    c = sample_population(source, 4, "female", seed=4)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.reference_joints, b.reference_joints)
    assert [dict(p) for p in a.provenance] == [dict(p) for p in b.provenance]
    assert not np.allclose(a.points, c.points)
    assert a.names == ("female_000", "female_001", "female_002", "female_003") == tuple(sorted(a.names))
    assert a.sexes == ("female",) * 4 and a.points.shape == (4, 13380, 3)
    for i, p in enumerate(a.provenance):
        json.dumps(dict(p))  # JSON-serialisable
        assert p["seed"] == 3 and p["index"] == i and len(p["local"]) == 12
        np.testing.assert_array_equal(body_from_provenance(source, p), a.points[i])
        full = body_from_provenance(source, p, full=True)
        want = evaluate_placements(source.rig_spec("game_engine"), full, source.vertex_groups())[0]
        np.testing.assert_array_equal(a.reference_joints[i], want)


def _volume(points, quads):
    """Enclosed volume by the divergence theorem over the triangulated quads."""
    tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    return np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0


def test_same_person_heavier(source):
    p = sample_population(source, 1, "female", seed=8).provenance[0]
    light = body_from_provenance(source, p, weight=0.1)
    heavy = body_from_provenance(source, p, weight=0.9)
    quads = source.base_mesh().face_vertex_indices.reshape(-1, 4)
    # The body mesh is closed enough that its volume does not depend on the origin.
    assert _volume(light, quads) == pytest.approx(_volume(light - 0.3, quads), rel=1e-3)
    assert _volume(heavy, quads) > 1.2 * _volume(light, quads)
    assert abs(np.ptp(heavy[:, 1]) - np.ptp(light[:, 1])) < 0.01  # same stature within 1 cm
    np.testing.assert_array_equal(body_from_provenance(source, p, weight=p["macros"]["weight"]),
                                  body_from_provenance(source, p))
    with pytest.raises(ParameterError, match="wieght"):
        body_from_provenance(source, p, wieght=0.5)


def _check_set(bs, span, within):
    st = 100 * np.ptp(bs.points[:, :, 1], axis=1)
    assert st.min() <= span[0] and st.max() >= span[1], (st.min(), st.max())
    assert within[0] <= st.min() and st.max() <= within[1], (st.min(), st.max())
    p = bs.points
    d = np.array([np.linalg.norm(p[i] - p[:i], axis=2).mean(axis=1).min() for i in range(1, len(p))])
    assert d.min() > 0.005
    w = np.array([q["macros"]["weight"] for q in bs.provenance])
    h = np.array([q["macros"]["height"] for q in bs.provenance])
    assert w.min() < 0.1 and w.max() > 0.9
    assert np.corrcoef(h, w)[0, 1] == pytest.approx(-0.6, abs=0.25)
    np.testing.assert_allclose(st, [q["stature_cm"] for q in bs.provenance])


def test_women_are_adult_and_individual(women):
    _check_set(women, (150, 178), (140, 195))


def test_men_are_adult_and_individual(men):
    _check_set(men, (162, 190), (150, 205))
    assert 100 * np.median(np.ptp(men.points[:, :, 1], axis=1)) > 165


def test_reference_joints_follow_the_template_rig(source):
    tpl, _ = build_template(source, "default")
    bs = sample_population(source, 2, "male", seed=1, template=tpl)
    assert bs.reference_joints.shape == (2, 163, 3)
    full = body_from_provenance(source, bs.provenance[0], full=True)
    spec = source.rig_spec("default")
    heads = evaluate_placements(spec, full, source.vertex_groups())[0]
    order = [tpl.rig.joint_paths.index(p) for p in spec.joint_paths]
    order = np.argsort(order)  # spec bone order -> template joint order (here the same)
    np.testing.assert_array_equal(bs.reference_joints[0], heads[order])


def test_bad_arguments(source):
    with pytest.raises(ParameterError, match="sex='other'"):
        sample_population(source, 2, "other", seed=0)
    with pytest.raises(ParameterError, match="count=0"):
        sample_population(source, 0, "female", seed=0)
    with pytest.raises(ParameterError, match="skew=1.5"):
        sample_population(source, 2, "female", seed=0, skew=1.5)


def test_source_without_body_targets_is_refused(tmp_path):
    if not (SUBSET / "3dobjs" / "base.obj").is_file():
        pytest.skip(f"no vendored subset at {SUBSET}")
    import shutil

    # A folder with only what the default human needs (no height/weight or region targets).
    lean = tmp_path / "mh"
    shutil.copytree(SUBSET, lean, ignore=shutil.ignore_patterns("height", "proportions", "arms", "breast", "buttocks",
                                                                 "hip", "legs", "neck", "pelvis", "stomach", "torso",
                                                                 "target.json", "universal-*-m*weight*", "*-old*"))
    with pytest.raises(SourceError, match="full MakeHuman targets"):
        sample_population(MakeHumanSource(lean), 2, "female", seed=0)
