"""The plausibility guard: wrong units, axes and vertex orders are refused with the likely cause."""

from __future__ import annotations

import numpy as np
import pytest

from usdbody import plausibility as P
from usdbody.errors import ImplausibleBodyError, InputError


@pytest.fixture(scope="module")
def faces(sample_template):
    return dict(counts=sample_template.face_vertex_counts, indices=sample_template.face_vertex_indices)


def test_the_sample_bodies_are_plausible(sample_template, female_set, faces):
    P.check_body(sample_template.points, "template", sex="female", reference=sample_template.points, **faces)
    for p in female_set.points[:5]:
        P.check_body(p, "body", sex="female", reference=sample_template.points, **faces)


def test_error_class_is_an_input_error():
    assert issubclass(ImplausibleBodyError, InputError) and ImplausibleBodyError.exit_code == 2


@pytest.mark.parametrize("scale, hints, needle", [
    (100.0, P.MESH_OPTIONS, "looks like centimetres: pass --mesh-scale 0.01"),
    (100.0, P.IMPORT_OPTIONS, "looks like centimetres: pass --scale 0.01"),
    (1000.0, P.MESH_OPTIONS, "looks like millimetres: pass --mesh-scale 0.001"),
    (1 / 0.0254, P.MESH_OPTIONS, "looks like inches: pass --mesh-scale 0.0254"),
    (100.0, P.USD_INPUT, "looks like centimetres: the file's metersPerUnit or a transform"),
    (0.01, P.USD_INPUT, "scales it by 0.01"),
    (0.01, P.MESH_OPTIONS, "already in metres"),
])
def test_wrong_units_name_the_fix(sample_template, scale, hints, needle):
    with pytest.raises(ImplausibleBodyError) as e:
        P.check_body(sample_template.points * scale, "anna.obj", hints=hints)
    msg = str(e.value)
    assert msg.startswith("anna.obj: is ") and needle in msg and "\n" not in msg


def test_lying_along_z_names_mesh_up(sample_template):
    p = sample_template.points
    z_up = np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)  # what a Z-up file holds
    with pytest.raises(ImplausibleBodyError, match="the body lies along Z: pass --mesh-up z"):
        P.check_body(z_up, "anna.obj", hints=P.MESH_OPTIONS)
    with pytest.raises(ImplausibleBodyError, match="lies along Z: the file's upAxis"):
        P.check_body(z_up, "anna.usda:/anna")
    on_side = p[:, [1, 0, 2]]
    with pytest.raises(ImplausibleBodyError, match="along X"):
        P.check_body(on_side, "x")


def test_upside_down_needs_the_reference(sample_template):
    p = sample_template.points * np.array([1.0, -1.0, 1.0])
    assert P.geometry_problem(p) is None  # without correspondence a flipped body looks fine
    with pytest.raises(ImplausibleBodyError, match="upside down"):
        P.check_body(p, "x", reference=sample_template.points)


def test_stature_limits(sample_template):
    p = sample_template.points
    h = np.ptp(p[:, 1])
    assert P.geometry_problem(p * (0.51 / h)) is None and P.geometry_problem(p * (2.49 / h)) is None
    assert "0.49 m tall" in P.geometry_problem(p * (0.49 / h))
    assert "2.51 m tall" in P.geometry_problem(p * (2.51 / h))


def test_non_finite_points(sample_template):
    p = sample_template.points.copy()
    p[17, 1] = np.nan
    assert P.geometry_problem(p) == "vertex 17 has a non-finite coordinate"


def test_scrambled_vertex_order_fails_the_measurements(sample_template, faces):
    p = sample_template.points[np.random.default_rng(0).permutation(sample_template.n_vertices)]
    assert P.geometry_problem(p) is None  # the same cloud of points: only measuring can tell
    with pytest.raises(ImplausibleBodyError, match="girth of .* cm .physical range"):
        P.check_body(p, "scrambled", sex="female", **faces)


def test_measurement_ranges_are_checked_field_by_field():
    ok = {"neck_cm": 33, "waist_cm": 70, "hip_cm": 100, "hip_waist_ratio": 1.4, "fat_percent": 24}
    assert P.measurement_problem(ok) is None
    assert "310 % body fat" in P.measurement_problem({**ok, "fat_percent": 310.0})
    assert "-60.7 % body fat" in P.measurement_problem({**ok, "fat_percent": -60.7})
    assert "waist girth of 4420 cm" in P.measurement_problem({**ok, "waist_cm": 4420.0})
    assert "hip-to-waist ratio of nan" in P.measurement_problem({**ok, "hip_waist_ratio": float("nan")})


def test_check_measurements_names_the_body(sample_template, female_set, faces):
    from usdbody.method.anthropometry import measure

    pts = np.stack([female_set.points[0], female_set.points[1] * np.array([1.0, 1.0, 30.0])])
    m = measure(pts, faces["counts"], faces["indices"], ["female"] * 2, names=["a", "b"])
    with pytest.raises(ImplausibleBodyError, match="^b: measures"):
        P.check_measurements(m)


def test_turned_bodies_are_refused_only_beyond_the_limit(sample_template):
    from scipy.spatial.transform import Rotation

    p = sample_template.points
    for deg, refused in ((10, False), (35, True)):
        r = Rotation.from_euler("y", deg, degrees=True).as_matrix()
        why = P.geometry_problem(p @ r.T + [3.0, 0.5, -2.0], reference=p)
        assert (why is not None) == refused, why
        if refused:
            assert f"turned {deg} degrees (mostly about Y)" in why
    np.testing.assert_allclose(P.best_rotation(p, p @ r.T), r.T, atol=1e-9)
