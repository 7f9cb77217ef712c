"""Tests of usdbody.method.anthropometry against independent truths: the Hodgdon equations' own
numbers, closed-form perimeters of analytic meshes, invariances, and MakeHuman's weight slider."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from usdbody.method.anthropometry import MEASUREMENT_FIELDS, girth, hodgdon_fat_percent, measure
from usdbody.method.landmarks import GIRTH_NAMES, Landmarks, load_landmarks
from usdbody.errors import InputError, ParameterError, TopologyError

REPO = Path(__file__).resolve().parents[1]
IN = 2.54  # cm per inch


# ----------------------------------------------------------------------------- analytic meshes


def tube(profile, heights):
    """A quad-mesh tube: profile (n, 2) closed (x, z) loop, swept along y over heights (m,).
    Returns points (n*m, 3), counts, indices."""
    n, m = len(profile), len(heights)
    pts = np.concatenate([np.column_stack([profile[:, 0], np.full(n, y), profile[:, 1]]) for y in heights])
    faces = []
    for j in range(m - 1):
        for i in range(n):
            i2 = (i + 1) % n
            faces.append([j * n + i, j * n + i2, (j + 1) * n + i2, (j + 1) * n + i])
    faces = np.array(faces)
    return pts, np.full(len(faces), 4), faces.reshape(-1)


def ellipse(a, b, n=512, centre=(0.0, 0.0)):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([centre[0] + a * np.cos(t), centre[1] + b * np.sin(t)])


def ramanujan(a, b):
    h = ((a - b) / (a + b)) ** 2
    return math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))


def test_elliptic_cylinder_matches_ramanujan():
    a, b = 0.16, 0.11
    pts, c, f = tube(ellipse(a, b), np.linspace(-0.2, 0.2, 9))
    g = girth(pts, c, f, [0.0, 0.037, 0.0], [0.0, 1.0, 0.0], seed=[0.0, 0.0, 0.0])
    # A 512-gon inscribed in the ellipse falls short by ~ (2 pi / 512)^2 / 24 of the perimeter.
    assert g == pytest.approx(ramanujan(a, b), rel=2e-5)


def test_tilted_plane_through_circular_cylinder_gives_the_stretched_ellipse():
    r, tilt = 0.1, math.radians(30)
    pts, c, f = tube(ellipse(r, r), np.linspace(-0.3, 0.3, 31))
    normal = [0.0, math.cos(tilt), math.sin(tilt)]  # tilted about x: the z semi-axis grows by 1/cos
    g = girth(pts, c, f, [0.0, 0.01, 0.0], normal, seed=[0.0, 0.01, 0.0])
    assert g == pytest.approx(ramanujan(r, r / math.cos(tilt)), rel=2e-4)


def test_girth_is_the_convex_hull_not_the_loop():
    # A 0.2 m square with a deep notch in one side: a tape bridges the notch.
    s = 0.1
    sq = [(-s, -s), (s, -s), (s, s), (0.02, s), (0.0, 0.0), (-0.02, s), (-s, s)]
    loop = []
    for p, q in zip(sq, sq[1:] + sq[:1]):  # densify so every face is small
        for t in np.linspace(0, 1, 20, endpoint=False):
            loop.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    pts, c, f = tube(np.array(loop), [-0.1, 0.1])
    g = girth(pts, c, f, [0, 0, 0], [0, 1, 0], seed=[0.0, 0.0, -0.05])
    assert g == pytest.approx(8 * s, rel=1e-12)


def two_cylinders(r1=0.08, r2=0.05, d=0.3):
    p1, c1, f1 = tube(ellipse(r1, r1), [-0.1, 0.1])
    p2, c2, f2 = tube(ellipse(r2, r2, centre=(d, 0.0)), [-0.1, 0.1])
    return np.vstack([p1, p2]), np.concatenate([c1, c2]), np.concatenate([f1, f2 + len(p1)])


def test_seed_keeps_only_the_loop_around_it():
    pts, c, f = two_cylinders()
    n = 512
    poly = lambda r: 2 * n * r * math.sin(math.pi / n)  # noqa: E731 - exact perimeter of the n-gon
    assert girth(pts, c, f, [0, 0, 0], [0, 1, 0], seed=[0.0, 0.0, 0.0]) == pytest.approx(poly(0.08), rel=1e-9)
    assert girth(pts, c, f, [0, 0, 0], [0, 1, 0], seed=[0.3, 0.0, 0.01]) == pytest.approx(poly(0.05), rel=1e-9)
    # Outside both loops: the nearest one.
    assert girth(pts, c, f, [0, 0, 0], [0, 1, 0], seed=[0.4, 0.0, 0.0]) == pytest.approx(poly(0.05), rel=1e-9)


def test_no_seed_spans_every_loop_like_a_belt():
    r1, r2, d = 0.08, 0.05, 0.3
    pts, c, f = two_cylinders(r1, r2, d)
    phi = math.asin((r1 - r2) / d)
    belt = 2 * math.sqrt(d * d - (r1 - r2) ** 2) + r1 * (math.pi + 2 * phi) + r2 * (math.pi - 2 * phi)
    assert girth(pts, c, f, [0, 0, 0], [0, 1, 0]) == pytest.approx(belt, rel=1e-4)


def test_region_restricts_the_cut():
    pts, c, f = two_cylinders()
    second = np.arange(512 * 2, 512 * 4)
    g = girth(pts, c, f, [0, 0, 0], [0, 1, 0], region=second)
    assert g == pytest.approx(2 * 512 * 0.05 * math.sin(math.pi / 512), rel=1e-9)


def test_degenerate_section_and_missing_plane_are_input_errors():
    pts, c, f = tube(ellipse(0.1, 0.1, 64), [-0.1, 0.1])
    flat = pts.copy()
    flat[:, 2] = 0.0  # the tube squashed into a plane: its section has no area
    with pytest.raises(InputError, match="encloses"):
        girth(flat, c, f, [0, 0, 0], [0, 1, 0], seed=[0, 0, 0])
    with pytest.raises(InputError, match="encloses"):
        girth(pts, c, f, [0, 0.5, 0], [0, 1, 0])  # above the tube: no section at all
    with pytest.raises(ParameterError, match="plane_normal"):
        girth(pts, c, f, [0, 0, 0], [0, 0, 0])


# ----------------------------------------------------------------------------- Hodgdon


def test_hodgdon_female_worked_example():
    # 65 in tall, waist 28 in, hip 38 in, neck 13 in: 25.9 % by the DoD female equation.
    fat = hodgdon_fat_percent("female", 65 * IN, 13 * IN, waist_cm=28 * IN, hip_cm=38 * IN)
    assert round(fat, 1) == 25.9


def test_hodgdon_male_worked_example():
    # 70 in tall, neck 15 in, abdomen 34 in: 86.010 log10(19) - 70.041 log10(70) + 36.76 = 17.5 %.
    fat = hodgdon_fat_percent("male", 70 * IN, 15 * IN, abdomen_cm=34 * IN)
    assert round(fat, 1) == 17.5


def test_hodgdon_vectorised_by_sex():
    fat = hodgdon_fat_percent(
        ["female", "male"], [65 * IN, 70 * IN], [13 * IN, 15 * IN],
        waist_cm=[28 * IN, 0.0], hip_cm=[38 * IN, 0.0], abdomen_cm=[0.0, 34 * IN],
    )
    assert np.round(fat, 1).tolist() == [25.9, 17.5]


def test_hodgdon_errors():
    with pytest.raises(ParameterError, match="'other'"):
        hodgdon_fat_percent("other", 160, 30, waist_cm=70, hip_cm=95)
    with pytest.raises(ParameterError, match="abdomen_cm"):
        hodgdon_fat_percent("male", 170, 38)
    with pytest.raises(ParameterError, match="abdomen - neck"):
        hodgdon_fat_percent("male", 170, 38, abdomen_cm=30)


# ----------------------------------------------------------------------------- landmarks


def test_landmarks_round_trip_and_cover_every_girth():
    lm = load_landmarks()
    assert lm.n_vertices == 13380 and set(GIRTH_NAMES) <= set(lm.girths)
    assert all(g.description for g in lm.girths.values())
    again = Landmarks.from_json(lm.to_json())
    assert again.to_json() == lm.to_json()
    for name, idx in lm.regions.items():
        assert np.array_equal(again.regions[name], idx)


def test_landmark_errors(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        load_landmarks(tmp_path / "missing.json")
    d = load_landmarks().to_dict()
    d["girths"]["waist"]["pick"] = "median"
    with pytest.raises(ParameterError, match="pick"):
        Landmarks.from_dict(d)
    d = load_landmarks().to_dict()
    d["girths"]["hip"]["region"] = "tail"
    with pytest.raises(ParameterError, match="'tail' unknown"):
        Landmarks.from_dict(d)
    d = load_landmarks().to_dict()
    del d["girths"]["neck"]
    with pytest.raises(ParameterError, match="neck"):
        Landmarks.from_dict(d)


# ----------------------------------------------------------------------------- MakeHuman bodies


WEIGHT_TARGET = "targets/macrodetails/universal-female-young-averagemuscle-maxweight.target.gz"


def _makehuman_root(*needed):
    """The first MakeHuman asset folder holding base.obj and every ``needed`` file, else skip."""
    for root in (REPO / "sample_assets" / "makehuman", REPO.parent / "shared" / "makehuman"):
        if all((root / rel).is_file() for rel in ("3dobjs/base.obj",) + needed):
            return root
    pytest.skip(f"MakeHuman assets with {', '.join(needed)} not found in sample_assets/makehuman "
                "or ../shared/makehuman")


@pytest.fixture(scope="module")
def mh():
    from usdbody.makehuman.source import MakeHumanSource, Macros

    src = MakeHumanSource(_makehuman_root(WEIGHT_TARGET))
    mesh = src.base_mesh()
    n = mesh.n_body

    def bodies(macro_list):
        return np.array([src.body_points(Macros(**m))[:n] for m in macro_list])

    return bodies, mesh.face_vertex_counts, mesh.face_vertex_indices


WEIGHTS = (0.0, 0.25, 0.5, 0.75, 1.0)


@pytest.fixture(scope="module")
def weight_series(mh):
    bodies, c, f = mh
    women = measure(bodies([dict(gender=0.0, weight=w) for w in WEIGHTS]), c, f, "female")
    men = measure(bodies([dict(gender=1.0, weight=w) for w in WEIGHTS]), c, f, "male")
    return women, men


def test_default_young_woman_is_plausible(weight_series):
    r = weight_series[0].as_records()[2]  # weight 0.5
    assert set(MEASUREMENT_FIELDS) <= set(r) and r["sex"] == "female"
    assert r["stature_cm"] == pytest.approx(159.0, abs=1.0)
    assert 60 < r["waist_cm"] < 75 and 88 < r["hip_cm"] < 100 and 75 < r["chest_cm"] < 95
    assert 24 < r["neck_cm"] < 36 and 45 < r["thigh_cm"] < 65 and 20 < r["upper_arm_cm"] < 32
    assert 28 < r["calf_cm"] < 40 and r["waist_cm"] < r["abdomen_cm"] < r["hip_cm"]
    assert r["hip_waist_ratio"] == pytest.approx(r["hip_cm"] / r["waist_cm"])
    assert 23 < r["fat_percent"] < 29  # the method notes measured ~26 % with the natural waist


@pytest.mark.parametrize("field", ["waist_cm", "hip_cm", "abdomen_cm", "fat_percent"])
def test_rise_along_the_weight_slider(weight_series, field):
    for m in weight_series:
        assert np.all(np.diff(m.column(field)) > 0), (m.sexes[0], field, m.column(field))


def test_fat_percent_spans_the_expected_ranges(mh, weight_series):
    women = weight_series[0].fat_percent
    assert women.min() <= 20 and women.max() >= 33  # notes: ~19 / 26 / 33 % at weight 0 / 0.5 / 1
    bodies, c, f = mh
    men = measure(bodies([dict(gender=1.0, weight=w, muscle=m) for w in (0.0, 1.0) for m in (0.0, 0.5)]), c, f, "male")
    allmen = np.concatenate([weight_series[1].fat_percent, men.fat_percent])
    assert allmen.min() <= 10 and allmen.max() >= 25


def _rotate_y(p, angle):
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    return p @ rot.T


def test_invariant_to_translation_and_rotation_about_up(mh):
    bodies, c, f = mh
    p = bodies([dict(gender=0.0, weight=0.8, muscle=0.3), dict(gender=1.0, weight=0.4, muscle=0.7)])
    ref = measure(p, c, f, ["female", "male"])
    moved = _rotate_y(p, 0.7) + np.array([1.3, -0.4, 2.1])
    got = measure(moved, c, f, ["female", "male"])
    for field in MEASUREMENT_FIELDS:
        np.testing.assert_allclose(got.column(field), ref.column(field), rtol=1e-9, err_msg=field)


def test_single_body_names_and_records(mh):
    bodies, c, f = mh
    p = bodies([dict(gender=0.0)])[0]
    m = measure(p, c, f, "female", names=["ada"])
    assert m.names == ("ada",) and len(m) == 1 and m.as_records()[0]["name"] == "ada"
    with pytest.raises(ParameterError, match="bmi"):
        m.column("bmi")


def test_body_errors_name_the_body(mh):
    bodies, c, f = mh
    p = bodies([dict(gender=0.0)])
    with pytest.raises(TopologyError, match=r"'scan_7'.*\(13380, 3\)"):
        measure(p[:, :13000], c, f, "female", names=["scan_7"])
    with pytest.raises(ParameterError, match=r"'scan_7'.*'unknown'.*female"):
        measure(p, c, f, "unknown", names=["scan_7"])
    flat = p.copy()
    flat[..., 2] = 0.0  # squashed front to back: every cross-section has zero area
    with pytest.raises(InputError, match=r"'scan_7'.*cross-section"):
        measure(flat, c, f, "female", names=["scan_7"])
    with pytest.raises(TopologyError, match="face_vertex_indices"):
        measure(p, c, np.asarray(f) + 20000, "female")


def test_population_sample_sets_span_the_fat_ranges():
    from usdbody.makehuman.source import MakeHumanSource
    from usdbody.makehuman.population import sample_population

    src = MakeHumanSource(_makehuman_root(WEIGHT_TARGET, "targets/target.json"))
    mesh = src.base_mesh()
    for sex, lo, hi in (("female", 20.0, 33.0), ("male", 10.0, 25.0)):
        bodies = sample_population(src, 60, sex, 0)
        fat = measure(bodies.points, mesh.face_vertex_counts, mesh.face_vertex_indices, bodies.sexes,
                      names=bodies.names).fat_percent
        assert fat.min() <= lo and fat.max() >= hi, (sex, fat.min(), fat.max())


def test_loop_running_into_an_excluded_part_is_flagged_open():
    from usdbody.method.anthropometry import _cut, _region_mesh

    pts, c, f = tube(ellipse(0.1, 0.1, 64), np.linspace(-0.1, 0.1, 11))
    # Exclude a flank of the tube's upper half, as an arm is excluded at the armpit.
    region = np.nonzero(~((pts[:, 0] > 0.05) & (pts[:, 1] > 0.0)))[0]
    sec = _cut(pts[None], _region_mesh(c, f, region), np.array([[0.0, 1.0, 0.0]]),
               np.array([[-0.05, 0.05]]), np.zeros((1, 2, 3)))
    assert sec.open.tolist() == [[False, True]]
    assert sec.perimeter[0, 1] < sec.perimeter[0, 0]


def test_one_body_at_a_time_measures_as_the_batch(mh):
    """Measuring bodies one by one (as `modify` measures each variant, its own fast path) gives the
    batch's values, for all fields and for the model's few: to rounding, as the hulls' angle keys
    (group * 8 + angle) of a batch's later groups are coarser and may order two near-equal angles
    the other way round, summing the same perimeter in another order."""
    bodies, c, f = mh
    pts = bodies([dict(gender=0.0, weight=0.3), dict(gender=1.0, weight=0.7, muscle=0.8),
                  dict(gender=0.0, weight=0.9, height=0.2)])
    sexes = ("female", "male", "female")
    for fields in (None, ("fat_percent", "hip_waist_ratio", "stature_cm")):
        batch = measure(pts, c, f, sexes, fields=fields)
        for i, sex in enumerate(sexes):
            one = measure(pts[i], c, f, sex, fields=fields)
            for name in fields or MEASUREMENT_FIELDS:  # a mixed batch measures more girths than one body needs
                a, b = one.column(name)[0], batch.column(name)[i]
                assert abs(a - b) <= 1e-14 * abs(b) or (np.isnan(a) and np.isnan(b)), (i, name, a, b)
