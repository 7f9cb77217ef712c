"""Property-based fuzzing of every reader and numeric entry point: any input gives a result or a usdbody error.

The property is the README's promise for bad input: a reader or computation either returns or raises
a ``UsdBodyError`` (an ``InputError`` for what the user gave), never another exception, and never
lets USD print its C++ diagnostics. Inputs are valid files mutated at the byte, line and token level,
hand-written grammars (BVH, target lines, calibration specs) and numbers at the edges of float64.

Budget: the ``ci`` profile (default) runs 5,000+ examples, derandomised so CI is reproducible, in
about 30 s on an idle machine. ``HYPOTHESIS_PROFILE=long pytest tests/test_fuzz.py`` runs 20 times as
many, randomised, for local hunting.
"""

from __future__ import annotations

import gzip
import json
import os
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from conftest import SAMPLE, make_tiny_template  # noqa: E402
from usdbody.errors import InputError, UsdBodyError  # noqa: E402

settings.register_profile("ci", derandomize=True, deadline=None, database=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                                 HealthCheck.filter_too_much])
settings.register_profile("long", deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                                 HealthCheck.filter_too_much])
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
settings.load_profile(PROFILE)
SCALE = 20 if PROFILE == "long" else 1


def examples(n: int):
    """Examples for one test: ``n`` in CI, 20 n with the long profile."""
    return settings(max_examples=n * SCALE)


# --- mutations -------------------------------------------------------------------


@st.composite
def mutated_bytes(draw, data: bytes, max_edits: int = 4):
    """``data`` with a few byte-level edits: truncation, deletion, insertion, byte flips, duplication."""
    b = bytearray(data)
    for _ in range(draw(st.integers(1, max_edits))):
        op = draw(st.sampled_from(["truncate", "delete", "insert", "flip", "duplicate", "nul", "high"]))
        if not b:
            b = bytearray(draw(st.binary(max_size=16)))
            continue
        i = draw(st.integers(0, len(b) - 1))
        if op == "truncate":
            del b[i:]
        elif op == "delete":
            del b[i:i + draw(st.integers(1, 32))]
        elif op == "insert":
            b[i:i] = draw(st.binary(min_size=1, max_size=16))
        elif op == "flip":
            b[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "duplicate":
            j = min(len(b), i + draw(st.integers(1, 64)))
            b[i:i] = b[i:j]
        elif op == "nul":
            b[i] = 0
        else:
            b[i] = draw(st.sampled_from([0xE9, 0xFF, 0xC3, 0x80]))
    return bytes(b)


NASTY_NUMBERS = st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "1e39", "3e38", "-0", "0", "1e-320",
                                 "999999999", "-1", "1e6", "0x10", "1_0", "", "--1", "1e", "NaN"])


@st.composite
def mutated_lines(draw, text: str, max_edits: int = 3):
    """``text`` with a few line- or token-level edits: lines dropped, repeated, swapped, or a token replaced
    by a nasty number or word."""
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, max_edits))):
        if not lines:
            lines = [""]
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["drop", "repeat", "swap", "token", "token", "token"]))
        if op == "drop":
            del lines[i]
        elif op == "repeat":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        else:
            toks = lines[i].split(" ")
            k = draw(st.integers(0, len(toks) - 1))
            toks[k] = draw(NASTY_NUMBERS | st.sampled_from(["{", "}", "JOINT", "End", "f", "v", "#", "g"]))
            lines[i] = " ".join(toks)
    return "\n".join(lines)


_COUNTER = iter(range(10**9))


def fresh(tmp_path_factory, name: str):
    """A new file path per example: USD caches and memory-maps layers, so a file must never be rewritten
    under a layer that is still open (a rewritten .usdc under a live mapping is a bus error)."""
    d = tmp_path_factory.getbasetemp() / "fuzz_files"
    d.mkdir(exist_ok=True)
    return d / f"{next(_COUNTER)}_{name}"


def expect_usdbody_error(fn, *args, allowed=UsdBodyError, **kwargs):
    """Call ``fn``: its result, or None when it raised ``allowed``. Any other exception fails the test, and
    so does a RuntimeWarning (numpy overflow, invalid value), which the CLI would print as noise."""
    from usdbody.method.calibration import CalibrationWarning

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        warnings.simplefilter("ignore", CalibrationWarning)  # negative weights: warned on purpose
        try:
            return fn(*args, **kwargs)
        except allowed:
            return None


# --- BVH -----------------------------------------------------------------------------

from test_bad_input import _bvh  # noqa: E402

VALID_BVH = _bvh(4, frames=3, names=["pelvis", "spine_01", "spine_02", "neck"])


@examples(700)
@given(text=mutated_lines(VALID_BVH, 4))
def test_bvh_token_mutations(text):
    from usdbody.motion import parse_bvh

    m = expect_usdbody_error(parse_bvh, text, "fuzz.bvh")
    if m is not None:
        assert np.isfinite(m.local).all() and np.isfinite(m.rest_local).all()


@examples(400)
@given(data=mutated_bytes(VALID_BVH.encode()), scale=st.floats(allow_nan=True, allow_infinity=True))
def test_bvh_byte_corruption_and_any_scale(tmp_path_factory, data, scale):
    from usdbody.motion import read_bvh

    p = tmp_path_factory.getbasetemp() / "fuzz.bvh"
    p.write_bytes(data)
    m = expect_usdbody_error(read_bvh, p, scale=scale)
    if m is not None:
        assert np.isfinite(m.local).all()


# --- MakeHuman targets, JSON and OBJ ---------------------------------------------------------

TARGET_LINE = st.tuples(st.integers(-5, 20_000) | NASTY_NUMBERS,
                        *[st.floats(allow_nan=True, allow_infinity=True, width=64) | NASTY_NUMBERS] * 3)


@examples(500)
@given(rows=st.lists(TARGET_LINE, max_size=12), comment=st.booleans(), gz=st.booleans(),
       corrupt=st.booleans(), data=st.data())
def test_makehuman_targets(tmp_path_factory, rows, comment, gz, corrupt, data):
    from usdbody.makehuman.files import read_target

    text = ("# fuzz\n" if comment else "") + "\n".join(" ".join(str(v) for v in r) for r in rows) + "\n"
    raw = text.encode()
    if corrupt:
        raw = data.draw(mutated_bytes(raw))
    if gz:
        raw = gzip.compress(raw, mtime=0)
        if corrupt:
            raw = data.draw(mutated_bytes(raw, 2))
    p = tmp_path_factory.getbasetemp() / ("fuzz.target.gz" if gz else "fuzz.target")
    p.write_bytes(raw)
    out = expect_usdbody_error(read_target, p, allowed=InputError)
    if out is not None:
        idx, off = out
        assert len(idx) == len(off) and (idx >= 0).all() and np.isfinite(off).all()


JSON = st.recursive(st.none() | st.booleans() | st.integers(-2**40, 2**40) | st.floats() | st.text(max_size=5),
                    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=5), c, max_size=4),
                    max_leaves=12)


@examples(500)
@given(raw=JSON | st.dictionaries(st.sampled_from(["body", "helper-tongue", "joint-pelvis"]),
                                  st.lists(st.lists(st.integers(-3, 2**62), min_size=0, max_size=3), max_size=3)))
def test_makehuman_vertex_group_json(tmp_path_factory, raw):
    from usdbody.makehuman.files import _groups_from_ranges

    groups = expect_usdbody_error(_groups_from_ranges, raw, tmp_path_factory.getbasetemp() / "groups.json",
                                  allowed=InputError)
    if groups is not None:
        assert all(g.dtype.kind == "i" and (g >= 0).all() for g in groups.values())


@examples(300)
@given(data=mutated_bytes(json.dumps({"body": [[0, 7]], "joint-x": [[2, 3], [5, 5]]}).encode()))
def test_makehuman_json_bytes(tmp_path_factory, data):
    from usdbody.makehuman.files import _groups_from_ranges, _read_json

    p = tmp_path_factory.getbasetemp() / "groups.json"
    p.write_bytes(data)
    raw = expect_usdbody_error(_read_json, p, allowed=InputError)
    if raw is not None:
        expect_usdbody_error(_groups_from_ranges, raw, p, allowed=InputError)


SMALL_OBJ = ("# cube\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
             "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\ng body\n"
             "f 1/1 2/2 3/3 4/4\nf 5/1 8/4 7/3 6/2\nf 1/1 5/2 6/3 2/4\nf 2/1 6/2 7/3 3/4\nf 3/1 7/2 8/3 4/4\n"
             "f 5/1 1/2 4/3 8/4\ng helper\nf 1 2 3\n")


@examples(400)
@given(data=mutated_bytes(SMALL_OBJ.encode()) | mutated_lines(SMALL_OBJ).map(str.encode))
def test_makehuman_base_obj(tmp_path_factory, data):
    from usdbody.makehuman.files import read_obj

    p = tmp_path_factory.getbasetemp() / "base.obj"
    p.write_bytes(data)
    mesh = expect_usdbody_error(read_obj, p, n_body=8, allowed=InputError)
    if mesh is not None:
        assert np.isfinite(mesh.points_obj).all() and mesh.face_vertex_indices.max() < 8


# --- OBJ / PLY bodies (trimesh) ------------------------------------------------------------

TINY = make_tiny_template(4, 5)


def _ply(points, counts, indices) -> bytes:
    head = (f"ply\nformat ascii 1.0\nelement vertex {len(points)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(counts)}\nproperty list uchar int vertex_indices\nend_header\n")
    body = "".join(f"{x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in points)
    starts = np.concatenate([[0], np.cumsum(counts)])
    body += "".join(f"{c} " + " ".join(map(str, indices[a:b])) + "\n" for c, a, b in zip(counts, starts, starts[1:]))
    return (head + body).encode()


def _obj(points, counts, indices) -> bytes:
    starts = np.concatenate([[0], np.cumsum(counts)])
    return ("".join(f"v {x:.6g} {y:.6g} {z:.6g}\n" for x, y, z in points)
            + "".join("f " + " ".join(str(i + 1) for i in indices[a:b]) + "\n"
                      for a, b in zip(starts, starts[1:]))).encode()


VALID_OBJ = _obj(TINY.points, TINY.face_vertex_counts, TINY.face_vertex_indices)
VALID_PLY = _ply(TINY.points, TINY.face_vertex_counts, TINY.face_vertex_indices)


@examples(350)
@given(data=st.data(), suffix=st.sampled_from([".obj", ".ply"]),
       scale=st.floats(min_value=1e-6, max_value=1e6) | st.sampled_from([1e300, 3e38]))
def test_mesh_files(tmp_path_factory, data, suffix, scale):
    from usdbody.meshfiles import read_mesh_points

    valid = VALID_OBJ if suffix == ".obj" else VALID_PLY
    raw = data.draw(mutated_bytes(valid) | mutated_lines(valid.decode()).map(str.encode))
    p = tmp_path_factory.getbasetemp() / f"body{suffix}"
    p.write_bytes(raw)
    pts = expect_usdbody_error(read_mesh_points, p, TINY, scale=scale, allowed=InputError)
    if pts is not None:
        assert pts.shape == TINY.points.shape and np.isfinite(pts).all()


# --- USD ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_usd(tmp_path_factory):
    from usdbody.usdio import skel as skel_io

    d = tmp_path_factory.mktemp("fuzz_usd")
    return {s: skel_io.write_template(TINY, d / f"tiny{s}").read_bytes() for s in (".usda", ".usdc")}


def _read_usd(path):
    """What `usdbody validate` and a reader do with a file; USD's own errors become what the CLI reports."""
    from usdbody.usdio import skel as skel_io
    from usdbody.usdio.stage import usd_error
    from usdbody.usdio.validate import validate_file

    try:
        t = skel_io.read_template(path, check=False)
        assert np.isfinite(t.points).all() and np.isfinite(t.rig.bind_transforms).all()
        validate_file(path, all_variants=False)
    except RuntimeError as exc:
        err = usd_error(exc)
        if err is None:
            raise
        raise err from None
    return t


@examples(450)
@given(data=st.data())
def test_usda_text_corruption(tiny_usd, tmp_path_factory, capfd, data):
    text = tiny_usd[".usda"].decode()
    raw = data.draw(mutated_lines(text, 3).map(str.encode) | mutated_bytes(text.encode(), 3))
    p = fresh(tmp_path_factory, "fuzz.usda")
    p.write_bytes(raw)
    capfd.readouterr()
    expect_usdbody_error(_read_usd, p, allowed=InputError)
    assert "Warning" not in capfd.readouterr().err


@examples(80)  # few: USD takes seconds on some corrupt crate headers (it sizes arrays from them)
@given(data=st.data())
def test_usdc_byte_corruption(tiny_usd, tmp_path_factory, capfd, data):
    raw = data.draw(mutated_bytes(tiny_usd[".usdc"], 2))
    p = fresh(tmp_path_factory, "fuzz.usdc")
    p.write_bytes(raw)
    capfd.readouterr()
    expect_usdbody_error(_read_usd, p, allowed=InputError)
    assert "Warning" not in capfd.readouterr().err


ARCS = st.lists(st.tuples(st.sampled_from(["sub", "ref", "payload"]), st.sampled_from("abcm")), max_size=3)


@examples(200)
@given(graph=st.fixed_dictionaries({k: ARCS for k in "abc"}))
def test_layer_graphs_with_missing_and_cyclic_arcs(tiny_usd, tmp_path_factory, capfd, graph):
    """Files a, b, c sublayer, reference or pay-load each other, the tiny body, or a missing file m."""
    from usdbody.usdio.stage import input_files, open_stage

    d = fresh(tmp_path_factory, "graph")
    d.mkdir()
    (d / "t.usda").write_bytes(tiny_usd[".usda"])
    for name, arcs in graph.items():
        subs = [f"@./{t if t != 'm' else 'missing'}.usda@" for kind, t in arcs if kind == "sub"] + ["@./t.usda@"]
        refs = [(kind, f"@./{t if t != 'm' else 'missing'}.usda@") for kind, t in arcs if kind != "sub"]
        prim = "".join(f'def "R{i}" ({"references" if k == "ref" else "payload"} = {a}) {{}}\n'
                       for i, (k, a) in enumerate(refs))
        (d / f"{name}.usda").write_text(f"#usda 1.0\n(\n    subLayers = [{', '.join(subs)}]\n)\n{prim}")
    capfd.readouterr()
    for name in "abc":
        assert str(d / f"{name}.usda") in input_files(d / f"{name}.usda")
        stage = expect_usdbody_error(open_stage, d / f"{name}.usda", allowed=InputError)
        if stage is not None:
            assert not stage.GetCompositionErrors()
    assert capfd.readouterr().err == ""


# --- numeric entry points ------------------------------------------------------------------

FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)
EDGY = st.floats(min_value=-1e6, max_value=1e6) | FLOATS | st.sampled_from([0.0, 1e-300, 1e300, -1e300])


@st.composite
def calibration_inputs(draw):
    n = draw(st.integers(1, 30))
    names = ["stature_cm", "fat_percent", "hip_waist_ratio"]
    base = np.random.default_rng(draw(st.integers(0, 2**16))).normal(size=(3, n)) * [[10], [5], [0.05]] + \
        [[160], [28], [1.45]]
    data = {k: base[i] for i, k in enumerate(names)}
    for _ in range(draw(st.integers(0, 3))):
        k = draw(st.sampled_from(names))
        i = draw(st.integers(0, n - 1))
        data[k][i] = draw(EDGY)
    if draw(st.booleans()):
        k = draw(st.sampled_from(names))
        data[k] = np.full(n, draw(st.floats(-100, 100)))
    number = st.sampled_from(["0", "-0.5", "1e308", "1e30", "inf", "nan", "1e-300", "-3", "2.5e2"]) | \
        st.floats(-1e3, 1e3).map(repr)
    spec = draw(st.sampled_from(names)) + "~" + "+".join(draw(st.lists(st.sampled_from(names + ["waist_cm"]),
                                                                       min_size=1, max_size=2)))
    spec += "=" + ",".join(draw(st.lists(number, min_size=1, max_size=2)))
    if draw(st.booleans()):
        spec += "@" + draw(number)
    if draw(st.integers(0, 9)) == 0:
        spec = draw(st.text(max_size=20))
    bounds = draw(st.none() | st.tuples(EDGY, EDGY) | st.just((0.1, 10.0)))
    return data, spec, bounds


@examples(600)
@given(args=calibration_inputs())
def test_calibration(args):
    from usdbody.method.calibration import calibrate

    data, spec, bounds = args
    result = expect_usdbody_error(calibrate, data, spec, bounds)
    if result is not None:
        assert np.isfinite(result.weights).all()
        assert abs(result.weights.mean() - 1) < 1e-9


@st.composite
def regression_inputs(draw):
    n = draw(st.integers(0, 25))
    p = draw(st.integers(1, 3))
    r = draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    x = rng.normal(size=(n, p)) * draw(st.sampled_from([1.0, 1e-8, 1e8]))
    y = rng.normal(size=(n, r))
    w = draw(st.none() | st.just(np.ones(n)) | st.just(rng.uniform(-0.5, 3, n)) | st.just(np.zeros(n)))
    for arr in (x, y) + ((w,) if w is not None else ()):
        for _ in range(draw(st.integers(0, 2))):
            if arr.size:
                arr.flat[draw(st.integers(0, arr.size - 1))] = draw(EDGY)
    if draw(st.booleans()) and p > 1 and n:
        x[:, 1] = 2 * x[:, 0]  # collinear
    return x, y, w


@examples(500)
@given(args=regression_inputs())
def test_regression(args):
    from usdbody.method.regression import fit_wls

    x, y, w = args
    fit = expect_usdbody_error(fit_wls, x, y, w)
    if fit is not None:
        assert np.isfinite(fit.coef).all()


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    from usdbody.method.model import BodyShapeModel
    from usdbody.usdio import examples as examples_io
    from usdbody.usdio import skel as skel_io

    template = skel_io.read_template(SAMPLE / "template.usda")
    bodies = examples_io.read_examples(SAMPLE / "examples_female.usdc", template)
    return BodyShapeModel().fit(template, bodies), template


@examples(700)
@given(spec=st.text(max_size=40) | st.builds(
    lambda name, pairs: f"{name}:" + ",".join(f"{k}={v}" for k, v in pairs),
    st.sampled_from(["a", "heavy", "1bad", "original", "", "x y"]),
    st.lists(st.tuples(st.sampled_from(["fat_percent", "stature_cm", "hip_waist_ratio", "waist_cm", ""]),
                       NASTY_NUMBERS | FLOATS.map(repr) | st.floats(-1e3, 1e3).map(repr)), max_size=3)),
    allow=st.booleans())
def test_modify_targets(model, spec, allow):
    """What `modify --variant` does with a spec before modifying: parse, fill from the source, check ranges."""
    from usdbody.limits import check_parameters
    from usdbody.method.modifier import parse_variant_spec

    m, _ = model
    base = np.array([p.mean for p in m.parameters_])

    def run():
        name, values = parse_variant_spec(spec)
        x = m.parameter_vector(values, base=base, what=f"--variant {name}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # sample-range warnings are expected; RuntimeWarnings are not
            check_parameters(m, x, allow, f"--variant {name}:")
        return x

    x = expect_usdbody_error(run, allowed=InputError)
    if x is not None:
        assert np.isfinite(x).all()


@examples(60)
@given(target=st.tuples(st.floats(2, 70), st.floats(0.5, 2.5), st.floats(50, 250)))
def test_modify_any_accepted_target_gives_a_finite_body(model, target):
    """A target that passes the checks (with --allow-extrapolation) gives finite points and joints."""
    from usdbody.limits import check_parameters

    m, template = model
    x = np.array(target)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_parameters(m, x, True, "target")
        shape = m.synthesize(template, x)
    assert np.isfinite(shape.points).all() and np.isfinite(shape.joints).all()


@examples(80)
@given(scale=st.floats(0.25, 1.6) | EDGY, noise=st.sampled_from([0.0, 1e-3, 0.05]), bad=st.integers(-1, 13379),
       value=EDGY, axes=st.permutations([0, 1, 2]), sex=st.sampled_from(["female", "male", "other"]))
def test_measure(model, scale, noise, bad, value, axes, sex):
    from usdbody.method.anthropometry import measure
    from usdbody.plausibility import check_body, check_measurements

    _, t = model
    rng = np.random.default_rng(0)
    with np.errstate(all="ignore"):  # the test's own arithmetic on edge values; the command's is checked below
        pts = (t.points * scale + rng.normal(scale=noise, size=t.points.shape))[:, list(axes)]
    if bad >= 0:
        pts[bad] = value

    def run():  # as `usdbody measure` does: the plausibility guard, then the measurements and their check
        check_body(pts, "fuzz body")
        m = measure(pts[None], t.face_vertex_counts, t.face_vertex_indices, [sex])
        check_measurements(m)
        return m

    m = expect_usdbody_error(run)
    if m is not None:
        for r in m.as_records():
            assert all(np.isfinite(v) for k, v in r.items() if isinstance(v, float))


@examples(300)
@given(text=st.text(max_size=12) | NASTY_NUMBERS | FLOATS.map(repr))
def test_positive_float_option(text):
    import argparse

    from usdbody.limits import FLOAT32_MAX, positive_float

    try:
        v = positive_float(text)
    except argparse.ArgumentTypeError:
        return
    assume(True)
    assert np.isfinite(v) and 0 < v <= FLOAT32_MAX
