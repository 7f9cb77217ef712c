"""The audit of issue #12, item by item: each reproduction exits with a one-line error, writes nothing and
leaves every input byte-identical.

USD's C++ diagnostics go to file descriptor 2, so these tests capture at the descriptor (capfd): a raw
"Warning: in _ReportErrors" line would count as a second line.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

from conftest import SAMPLE
from usdbody.cli import main
from usdbody.meshfiles import write_obj
from usdbody.usdio import skel as skel_io

EXAMPLES = SAMPLE / "examples_female.usdc"
WALK = SAMPLE / "motions" / "walk_procedural.usda"


def snapshot(folder: Path) -> dict:
    """Every file under ``folder`` (names and bytes)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def refused(argv, capfd, folder: Path, code: int = 2, *needles, extra=()) -> str:
    """Run the CLI: exit ``code``, exactly one line on stderr holding every needle, and the folder (and
    the ``extra`` input files) byte for byte as before, with no new file (output or temp file)."""
    folder = Path(folder)
    before = snapshot(folder)
    others = {str(p): Path(p).read_bytes() for p in extra}
    capfd.readouterr()
    rc = main([str(a) for a in argv])
    err = capfd.readouterr().err.strip()
    assert rc == code, (argv, rc, err)
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err and " at line " not in err, err
    for n in needles:
        assert n in err, (n, err)
    after = snapshot(folder)
    assert sorted(after) == sorted(before), sorted(set(after) ^ set(before))
    changed = [k for k in before if before[k] != after[k]]
    assert not changed, changed
    for p, data in others.items():
        assert Path(p).read_bytes() == data, p
    return err


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A folder with the sample template, a model fitted on it, a rigged sample woman and her variants."""
    d = tmp_path_factory.mktemp("audit")
    shutil.copy(SAMPLE / "template.usda", d / "template.usda")
    assert main(["fit", "--template", str(d / "template.usda"), "--examples", str(EXAMPLES),
                 "--out", str(d / "model.usdc")]) == 0
    assert main(["rig", str(EXAMPLES), "--body", "female_000", "--template", str(d / "template.usda"),
                 "--out", str(d / "anna.usda")]) == 0
    assert main(["modify", str(d / "model.usdc"), str(d / "anna.usda"), "--variant", "heavy:fat_percent=30",
                 "--out", str(d / "shapes.usda")]) == 0
    t = skel_io.read_template(d / "template.usda")
    write_obj(d / "anna.obj", skel_io.read_template(d / "anna.usda").points, t.face_vertex_counts,
              t.face_vertex_indices)
    return d


@pytest.fixture
def case(work, tmp_path):
    """A fresh copy of the work folder for a test that adds files."""
    d = tmp_path / "case"
    shutil.copytree(work, d)
    return d


def _edit(src: Path, dst: Path, fn) -> Path:
    """Copy a rigged asset with ``fn(stage)`` applied to it (authored with pxr, as a DCC would)."""
    stage = Usd.Stage.Open(str(src))
    fn(stage)
    stage.GetRootLayer().Export(str(dst))
    return dst


def _set_matrices(attr, fn):
    m = np.array(attr.Get(), dtype=np.float64)
    fn(m)
    attr.Set(Vt.Matrix4dArray.FromNumpy(m))


def _skel(stage):
    return UsdSkel.Skeleton(stage.GetPrimAtPath(stage.GetDefaultPrim().GetPath().AppendChild("Skeleton")))


def _mesh(stage):
    return UsdGeom.Mesh(stage.GetPrimAtPath(stage.GetDefaultPrim().GetPath().AppendChild("Body")))


# --- 1. synthesize overwrites the model's template ------------------------------


def test_01_synthesize_never_overwrites_the_models_template(case, capfd):
    os.chdir(case)
    refused(["synthesize", "model.usdc", "--set", "fat_percent=30", "--out", "template.usda"], capfd, case, 2,
            "also an input")
    (case / "sub").mkdir()
    refused(["synthesize", "model.usdc", "--set", "fat_percent=30", "--out", "sub/../template.usda"], capfd, case,
            2, "also an input")
    os.symlink("template.usda", case / "link.usda")
    refused(["synthesize", "model.usdc", "--set", "fat_percent=30", "--out", "link.usda"], capfd, case, 2,
            "also an input")


# --- 2. layers an input pulls in ------------------------------------------------


@pytest.mark.parametrize("arc", ["sublayer", "reference"])
def test_02_layers_an_input_pulls_in_are_inputs(case, capfd, arc):
    os.chdir(case)
    for name, target in (("wrap.usda", "anna.usda"), ("wrap_shapes.usda", "shapes.usda")):
        if arc == "sublayer":
            text = f'#usda 1.0\n(\n    subLayers = [@./{target}@]\n)\n'
        else:
            text = f'#usda 1.0\n(\n    defaultPrim = "W"\n)\ndef "W" (references = @./{target}@) {{}}\n'
        (case / name).write_text(text)
    refused(["rig", "wrap.usda", "--template", "template.usda", "--out", "anna.usda"], capfd, case, 2, "also an input")
    refused(["modify", "model.usdc", "wrap.usda", "--variant", "a:fat_percent=30", "--out", "anna.usda"], capfd,
            case, 2, "also an input")
    refused(["animate", "wrap_shapes.usda", "--animation", WALK, "--out", "shapes.usda"], capfd, case, 2,
            "also an input")
    refused(["export-variant", "wrap_shapes.usda", "--variant", "heavy", "--out", "shapes.usda"], capfd, case, 2,
            "also an input")
    # The model pulls in its template (usdBody:template and the /Preview reference).
    refused(["modify", "model.usdc", "anna.usda", "--variant", "a:fat_percent=30", "--out", "template.usda"], capfd,
            case, 2, "also an input")
    refused(["rig", "anna.usda", "--template", "model.usdc", "--out", "template.usda"], capfd, case, 2,
            "also an input")


# --- 3. --mesh-scale ------------------------------------------------------------


@pytest.mark.parametrize("scale", ["-1", "0", "nan", "inf", "1e300"])
def test_03_mesh_scale_must_be_finite_and_positive(work, capfd, scale):
    os.chdir(work)
    refused(["rig", "anna.obj", "--template", "template.usda", "--mesh-scale", scale, "--out", "x.usda"], capfd,
            work, 2, "--mesh-scale")
    refused(["modify", "model.usdc", "anna.obj", "--variant", "a:fat_percent=30", "--mesh-scale", scale,
             "--out", "x.usda"], capfd, work, 2, "--mesh-scale")
    refused(["measure", "anna.obj", "--template", "template.usda", "--mesh-scale", scale], capfd, work, 2,
            "--mesh-scale")
    refused(["import-meshes", "anna.obj", "--template", "template.usda", "--sex", "female", "--scale", scale,
             "--out", "x.usdc"], capfd, work, 2, "--scale")


# --- 4. numbers too large for float32 -------------------------------------------


def test_04_numbers_beyond_float32_are_refused(case, capfd):
    os.chdir(case)
    refused(["import-meshes", "anna.obj", "--template", "template.usda", "--sex", "female", "--scale", "1e300",
             "--out", "x.usdc"], capfd, case, 2)
    lines = (case / "anna.obj").read_text().splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if ln.startswith("v "))
    lines[i] = "v 1e300 1e300 1e300\n"
    (case / "huge.obj").write_text("".join(lines))
    refused(["rig", "huge.obj", "--template", "template.usda", "--sex", "female", "--out", "x.usda"], capfd, case, 2, "huge.obj")
    refused(["import-meshes", "huge.obj", "--template", "template.usda", "--sex", "female", "--out", "x.usdc"], capfd,
            case, 2, "huge.obj")
    refused(["animate", "shapes.usda", "--animation", WALK, "--root-scale", "1e308", "--out", "x.usda"], capfd,
            case, 2, "--root-scale")


# --- 5. corrupt rigged bodies -----------------------------------------------------


def _singular_bind(stage):
    _set_matrices(_skel(stage).GetBindTransformsAttr(), lambda m: m.__setitem__((5, slice(None), slice(None)), 0.0))


def _nan_bind(stage):
    _set_matrices(_skel(stage).GetBindTransformsAttr(), lambda m: m.__setitem__((5, 0, 0), np.nan))


def _nan_rest(stage):
    _set_matrices(_skel(stage).GetRestTransformsAttr(), lambda m: m.__setitem__((7, 3, 1), np.nan))


def _zero_points(stage):
    mesh = _mesh(stage)
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.zeros((len(mesh.GetPointsAttr().Get()), 3), np.float32)))


def _zero_geom_bind(stage):
    UsdSkel.BindingAPI(_mesh(stage)).GetGeomBindTransformAttr().Set(Gf.Matrix4d(0.0))


def _double_weights(stage):
    pv = UsdSkel.BindingAPI(_mesh(stage)).GetJointWeightsPrimvar()
    pv.Set(Vt.FloatArray.FromNumpy(np.array(pv.Get(), dtype=np.float32) * 2))


@pytest.mark.parametrize("corrupt, needle", [(_singular_bind, "bindTransforms[5]"), (_nan_bind, "bindTransforms[5]"),
                                             (_nan_rest, "restTransforms[7]"), (_zero_points, "degenerate"),
                                             (_zero_geom_bind, "geomBindTransform"),
                                             (_double_weights, "sum to 2")])
def test_05_corrupt_rigged_bodies_are_refused(case, capfd, corrupt, needle):
    os.chdir(case)
    _edit(case / "anna.usda", case / "bad.usda", corrupt)
    refused(["modify", "model.usdc", "bad.usda", "--variant", "a:fat_percent=30", "--out", "x.usda"], capfd, case,
            2, needle, "bad.usda")
    refused(["rig", "bad.usda", "--template", "template.usda", "--out", "x.usda"], capfd, case, 2, needle)
    refused(["animate", "bad.usda", "--animation", WALK, "--out", "x.usda"], capfd, case, 2, needle)
    refused(["measure", "bad.usda"], capfd, case, 2, needle)


def test_05_corrupt_variant_is_refused(case, capfd):
    os.chdir(case)

    def corrupt(stage):
        root = stage.GetDefaultPrim()
        vs = root.GetVariantSets().GetVariantSet("bodyShape")
        vs.SetVariantSelection("heavy")
        with vs.GetVariantEditContext():
            _double_weights(stage)
        vs.SetVariantSelection("original")

    _edit(case / "shapes.usda", case / "bad.usda", corrupt)
    refused(["animate", "bad.usda", "--animation", WALK, "--out", "x.usda"], capfd, case, 2, "sum to 2")
    refused(["export-variant", "bad.usda", "--variant", "heavy", "--out", "x.usda"], capfd, case, 2, "sum to 2")


# --- 6. and 10. source and target values ------------------------------------------


def test_06_source_values_take_the_range_checks(work, capfd):
    os.chdir(work)
    refused(["modify", "model.usdc", "anna.usda", "--source", "fat_percent=-500", "--variant", "a:fat_percent=30",
             "--out", "x.usda"], capfd, work, 2, "--source", "fat_percent=-500")
    refused(["modify", "model.usdc", "anna.usda", "--source", "fat_percent=-500", "--variant", "a:fat_percent=30",
             "--allow-extrapolation", "--out", "x.usda"], capfd, work, 2, "--source", "physical range")


@pytest.mark.parametrize("value", ["stature_cm=-1000", "fat_percent=1e6", "stature_cm=400", "hip_waist_ratio=-2"])
def test_10_no_flag_lifts_the_physical_limits(work, capfd, value):
    os.chdir(work)
    refused(["modify", "model.usdc", "anna.usda", "--variant", f"a:{value}", "--allow-extrapolation",
             "--out", "x.usda"], capfd, work, 2, "physical range", value.split("=")[0])
    refused(["synthesize", "model.usdc", "--set", value, "--allow-extrapolation", "--out", "x.usda"], capfd, work, 2,
            "physical range")


# --- 7. calibration tolerance ---------------------------------------------------


@pytest.mark.parametrize("spec", ["stature_cm~fat_percent=1e308", "stature_cm~fat_percent=1e30",
                                  "stature_cm~fat_percent=0@1e308", "stature_cm~fat_percent=inf"])
def test_07_calibration_targets_must_be_reachable_numbers(work, capfd, spec):
    os.chdir(work)
    refused(["fit", "--template", "template.usda", "--examples", EXAMPLES, "--calibrate", spec, "--out", "x.usdc"],
            capfd, work, 2, "stature_cm~fat_percent")


# --- 8. impossible measurements ---------------------------------------------------


def test_08_measure_refuses_impossible_bodies(case, capfd):
    os.chdir(case)

    def far_vertex(stage):
        mesh = _mesh(stage)
        p = np.array(mesh.GetPointsAttr().Get(), dtype=np.float32)
        p[100] = 3e38
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p))

    _edit(case / "anna.usda", case / "far.usda", far_vertex)
    refused(["measure", "far.usda"], capfd, case, 2, "far.usda")
    (case / "cm.usda").write_text('#usda 1.0\n(\n    subLayers = [@./anna.usda@]\n)\n')
    refused(["measure", "cm.usda"], capfd, case, 2, "cm.usda")


# --- 9. validate sees every corruption ----------------------------------------------


def _mpu(value):
    def fn(stage):
        UsdGeom.SetStageMetersPerUnit(stage, value)
    return fn


def _face_index(stage):
    attr = _mesh(stage).GetFaceVertexIndicesAttr()
    idx = np.array(attr.Get(), dtype=np.int32)
    idx[10] = 1_000_000
    attr.Set(Vt.IntArray.FromNumpy(idx))


@pytest.mark.parametrize("corrupt, rule", [(_nan_rest, "bind_transforms_invertible"), (_mpu(0.0), "stage_metadata"),
                                           (_mpu(-1.0), "stage_metadata"), (_face_index, "face_indices"),
                                           (_zero_geom_bind, "geom_bind_transform")])
def test_09_validate_reports_every_corruption(case, capfd, corrupt, rule):
    os.chdir(case)
    _edit(case / "anna.usda", case / "bad.usda", corrupt)
    capfd.readouterr()
    assert main(["validate", "bad.usda"]) == 1
    out, err = capfd.readouterr()
    assert err == ""
    errors = [ln for ln in out.splitlines() if ln.startswith("ERROR") and f"({rule})" in ln]
    assert errors, out
    assert main(["validate", "anna.usda"]) == 0


# --- 11. non-UTF-8 bytes ----------------------------------------------------------


def test_11_non_utf8_usda_is_one_line(tmp_path, capfd):
    os.chdir(tmp_path)
    (tmp_path / "x.usda").write_bytes(b'#usda 1.0\n(\n doc = "caf\xe9"\n)\n')
    for argv in (["validate", "x.usda"], ["measure", "x.usda"], ["rig", "x.usda", "--template", "x.usda",
                                                                   "--out", "y.usda"]):
        refused(argv, capfd, tmp_path, 2, "x.usda", "UTF-8", "line 3")


# --- 13. tracebacks -----------------------------------------------------------------


def _nan_template_point(stage):
    mesh = _mesh(stage)
    p = np.array(mesh.GetPointsAttr().Get(), dtype=np.float32)
    p[3] = np.nan
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p))


def _nan_regressor(stage):
    attr = _skel(stage).GetPrim().GetAttribute("usdbody:jointRegressor:weights")
    w = np.array(attr.Get(), dtype=np.float64)
    w[0] = np.nan
    attr.Set(Vt.DoubleArray.FromNumpy(w))


@pytest.mark.parametrize("corrupt, needle", [(_nan_template_point, "point 3"), (_nan_regressor, "regressor")])
def test_13_nan_in_the_template(case, capfd, corrupt, needle):
    os.chdir(case)
    _edit(case / "template.usda", case / "bad_t.usda", corrupt)
    refused(["rig", EXAMPLES, "--body", "female_000", "--template", "bad_t.usda", "--out", "x.usda"], capfd, case, 2,
            needle)
    refused(["fit", "--template", "bad_t.usda", "--examples", EXAMPLES, "--out", "x.usdc"], capfd, case, 2, needle)
    refused(["modify", "model.usdc", "anna.usda", "--template", "bad_t.usda", "--variant", "a:fat_percent=30",
             "--out", "x.usda"], capfd, case, 2, needle)
    refused(["synthesize", "model.usdc", "--template", "bad_t.usda", "--set", "fat_percent=30", "--out", "x.usda"],
            capfd, case, 2, needle)


def test_13_model_array_of_the_wrong_length(case, capfd):
    os.chdir(case)
    stage = Usd.Stage.Open(str(case / "model.usdc"))
    data = stage.GetPrimAtPath("/BodyModel/Model/Data")
    for attr in data.GetAttributes():
        v = attr.Get()
        if attr.GetName().endswith(":mean") and hasattr(v, "__len__") and len(v) > 10:
            attr.Set(type(v)(list(v)[:-7]))
            break
    stage.GetRootLayer().Export(str(case / "short.usdc"))
    refused(["modify", "short.usdc", "anna.usda", "--variant", "a:fat_percent=30", "--out", "x.usda"], capfd, case, 2,
            "short.usdc")
    refused(["synthesize", "short.usdc", "--set", "fat_percent=30", "--out", "x.usda"], capfd, case, 2, "short.usdc")


def test_13_animate_on_a_bad_joint_index(case, capfd):
    os.chdir(case)

    def bad_index(stage):
        pv = UsdSkel.BindingAPI(_mesh(stage)).GetJointIndicesPrimvar()
        ji = np.array(pv.Get(), dtype=np.int32)
        ji[40] = 999
        pv.Set(Vt.IntArray.FromNumpy(ji))

    _edit(case / "anna.usda", case / "bad.usda", bad_index)
    refused(["animate", "bad.usda", "--animation", WALK, "--out", "x.usda"], capfd, case, 2, "joint indices outside 0..52")
    _edit(case / "anna.usda", case / "sing.usda", _singular_bind)
    refused(["animate", "sing.usda", "--animation", WALK, "--out", "x.usda"], capfd, case, 2, "singular")


def _bvh(depth: int, frames: int = 2, names=None) -> str:
    names = names or [f"j{k}" for k in range(depth)]
    lines = ["HIERARCHY", f"ROOT {names[0]}", "{", "  OFFSET 0 0 0", "  CHANNELS 6 Xposition Yposition Zposition "
             "Zrotation Xrotation Yrotation"]
    for k in range(1, depth):
        lines += [f"JOINT {names[k]}", "{", "  OFFSET 0 1 0", "  CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "  OFFSET 0 1 0", "}"] + ["}"] * depth
    n = 6 + 3 * (depth - 1)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0416667"] + [" ".join(["0"] * n)] * frames
    return "\n".join(lines) + "\n"


def test_13_deep_bvh_and_huge_bvh_scale(work, tmp_path, capfd):
    (tmp_path / "deep.bvh").write_text(_bvh(3000))
    (tmp_path / "ok.bvh").write_text(_bvh(3, names=["pelvis", "spine_01", "spine_02"]))
    os.chdir(work)
    refused(["animate", "shapes.usda", "--animation", tmp_path / "deep.bvh", "--out", "x.usda"], capfd, work, 2,
            "deep.bvh", "deep")
    refused(["animate", "shapes.usda", "--animation", tmp_path / "ok.bvh", "--bvh-scale", "1e308", "--out", "x.usda"],
            capfd, work, 2, "--bvh-scale")
    (tmp_path / "far.bvh").write_text(_bvh(3, names=["pelvis", "spine_01", "spine_02"]).replace("OFFSET 0 1 0",
                                                                                                 "OFFSET 0 1e300 0"))
    refused(["animate", "shapes.usda", "--animation", tmp_path / "far.bvh", "--out", "x.usda"], capfd, work, 2,
            "far.bvh", "OFFSET")


def test_13_population_count_is_capped(tmp_path, capfd):
    from usdbody.commands.population import MAX_COUNT

    os.chdir(tmp_path)
    refused(["population", "--source", SAMPLE / "makehuman", "--count", "100000000", "--sex", "female", "--seed", "1",
             "--out", "x.usdc"], capfd, tmp_path, 2, "--count", str(MAX_COUNT))


# --- 14. memory from one line of JSON -------------------------------------------------


def test_14_vertex_group_ranges_are_checked_before_allocating(tmp_path, capfd):
    src = tmp_path / "mh"
    shutil.copytree(SAMPLE / "makehuman", src)
    groups = src / "mesh_metadata" / "basemesh_vertex_groups.json"
    groups.write_text(json.dumps({"body": [[0, 999999999]]}))
    os.chdir(tmp_path)
    refused(["import-makehuman", "--source", src, "--no-regressor", "--out", "t.usda"], capfd, tmp_path, 2,
            "basemesh_vertex_groups.json", "999999999")


# --- 16. raw USD diagnostics and misleading messages -----------------------------------


@pytest.mark.parametrize("text, needle", [
    ('#usda 1.0\n(\n    subLayers = [@./missing.usda@]\n)\n', "missing.usda"),
    ('#usda 1.0\n(\n    subLayers = [@./bad.usda@]\n)\n', "cycle"),
    ('#usda 1.0\n(\n    defaultPrim = "W"\n)\ndef "W" (references = @./missing.usda@) {}\n', "missing.usda"),
    ('#usda 1.0\n(\n    defaultPrim = "W"\n)\ndef "W" (references = @./bad.usda@) {}\n', "cycle"),
])
def test_16_composition_errors_are_named(work, tmp_path, capfd, text, needle):
    (tmp_path / "bad.usda").write_text(text)
    os.chdir(tmp_path)
    commands = [["measure", "bad.usda"], ["validate", "bad.usda"], ["preview", "bad.usda", "--out", "x.png"],
                ["rig", "bad.usda", "--template", work / "template.usda", "--out", "x.usda"],
                ["modify", work / "model.usdc", "bad.usda", "--variant", "a:fat_percent=30", "--out", "x.usda"],
                ["animate", "bad.usda", "--animation", WALK, "--out", "x.usda"],
                ["export-variant", "bad.usda", "--variant", "heavy", "--out", "x.usda"],
                ["report", "bad.usda", "--out", "rep"],
                ["fit", "--template", "bad.usda", "--examples", EXAMPLES, "--out", "x.usdc"],
                ["import-meshes", work / "anna.obj", "--template", "bad.usda", "--sex", "female", "--out", "x.usdc"]]
    for argv in commands:
        err = refused(argv, capfd, tmp_path, 2, "bad.usda", "does not compose")
        assert needle in err.lower() or needle in err, err
        assert "SkelRoot" not in err, err


def test_16_truncated_obj_and_bad_ply_header(case, capfd):
    os.chdir(case)
    text = (case / "anna.obj").read_text()
    (case / "cut.obj").write_text(text[: len(text) // 2 + 7])
    refused(["rig", "cut.obj", "--template", "template.usda", "--out", "x.usda"], capfd, case, 2, "cut.obj")
    err = refused(["measure", "cut.obj", "--template", "template.usda"], capfd, case, 2, "cut.obj")
    assert "broadcast" not in err, err
    (case / "bad.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float y\nproperty float z\n"
                                  "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                                  "0 0\n1 0\n0 1\n3 0 1 2\n")
    err = refused(["measure", "bad.ply", "--template", "template.usda"], capfd, case, 2, "bad.ply")
    assert "KeyError" not in err, err


# --- 12. a full disk ----------------------------------------------------------------

_FULL_DISK = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit fail with EFBIG, as on a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
from usdbody.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _subprocess_cli(code, argv, cwd):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", code, *map(str, argv)], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.parametrize("argv", [
    ["rig", EXAMPLES, "--body", "female_000", "--template", "template.usda", "--out", "x.usdc"],
    ["rig", EXAMPLES, "--body", "female_000", "--template", "template.usda", "--out", "x.usda"],
    ["report", "model.usdc", "--out", "rep"],
    ["report", "model.usdc", "--out", "rep", "--no-plots"],
])
def test_12_a_full_disk_fails_cleanly(work, argv):
    before = snapshot(work)
    r = _subprocess_cli(_FULL_DISK, argv, work)
    assert r.returncode == 1, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "cannot be written" in r.stderr or "could not write" in r.stderr, r.stderr
    assert snapshot(work) == before
    assert not (work / "rep").exists()


# --- 15. SIGTERM and the demo ---------------------------------------------------------

_TERM_AT_RENAME = """
import os, signal, sys
real = os.replace
def replace(src, dst):  # SIGTERM arrives once the temp file is complete, before it is renamed
    os.kill(os.getpid(), signal.SIGTERM)
    return real(src, dst)
os.replace = replace
from usdbody.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("out", ["x.usdc", "x.usda"])
def test_15_sigterm_leaves_no_temp_file(work, out):
    before = snapshot(work)
    r = _subprocess_cli(_TERM_AT_RENAME, ["rig", EXAMPLES, "--body", "female_000", "--template", "template.usda",
                                          "--out", out], work)
    assert r.returncode == 143, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "SIGTERM" in r.stderr, r.stderr
    assert snapshot(work) == before


def test_15_sigterm_at_any_moment_leaves_the_output_whole_or_absent(work, tmp_path):
    import signal
    import subprocess
    import sys
    import time

    d = tmp_path / "term"
    d.mkdir()
    shutil.copy(work / "template.usda", d / "template.usda")
    for delay in (0.3, 0.9, 1.5):
        p = subprocess.Popen([sys.executable, "-m", "usdbody.cli", "rig", str(EXAMPLES), "--body", "female_000",
                              "--template", "template.usda", "--out", "x.usdc"], cwd=d,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        time.sleep(delay)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=300)
        names = sorted(f.name for f in d.iterdir())
        assert p.returncode in (0, 143, -signal.SIGTERM), err  # -15: killed before main() set its handler
        assert names in (["template.usda"], ["template.usda", "x.usdc"]), names
        if "x.usdc" in names:
            assert skel_io.read_template(d / "x.usdc").n_vertices == 13380
            (d / "x.usdc").unlink()


def test_15_failed_demo_leaves_no_folder_and_keeps_the_exit_code(tmp_path, capfd):
    samples = tmp_path / "samples"
    samples.mkdir()
    (samples / "template.usda").write_text("#usda 1.0\n")  # no SkelRoot: the first step fails with exit 2
    shutil.copy(EXAMPLES, samples / "examples_female.usdc")
    os.chdir(tmp_path)
    err = refused(["demo", "--samples", samples, "--out", "demo_out"], capfd, tmp_path, 2, "step failed",
                  "template.usda", "no SkelRoot")
    assert not (tmp_path / "demo_out").exists(), err


def test_02_the_cached_dependencies_follow_edits_to_any_layer(tmp_path):
    """input_files() reuses a closure only while every file in it is unchanged."""
    from usdbody.errors import OutputError
    from usdbody.usdio.stage import input_files, protect_inputs

    (tmp_path / "b.usda").write_text("#usda 1.0\n")
    (tmp_path / "c.usda").write_text("#usda 1.0\n")
    (tmp_path / "a.usda").write_text("#usda 1.0\n(\n    subLayers = [@./b.usda@]\n)\n")
    (tmp_path / "wrap.usda").write_text("#usda 1.0\n(\n    subLayers = [@./a.usda@]\n)\n")
    real = {n: os.path.realpath(tmp_path / n) for n in ("a.usda", "b.usda", "c.usda")}
    assert set(input_files(tmp_path / "wrap.usda")) >= {real["a.usda"], real["b.usda"]}
    protect_inputs(tmp_path / "c.usda", tmp_path / "wrap.usda")  # c is no input yet
    # A layer deep in the closure now pulls in c: the cached closure must not be used.
    (tmp_path / "a.usda").write_text("#usda 1.0\n(\n    subLayers = [@./b.usda@, @./c.usda@]\n)\n")
    assert real["c.usda"] in input_files(tmp_path / "wrap.usda")
    with pytest.raises(OutputError):
        protect_inputs(tmp_path / "c.usda", tmp_path / "wrap.usda")


@pytest.mark.parametrize("how, needle", [("index", "primvars:st cannot be read"),
                                         ("count", "values for 53512 face corners")])
def test_05_corrupt_uvs_are_refused(case, capfd, how, needle):
    """UV indices beyond their values (UsdGeom flattens them to nothing), or UVs that are not one per
    face corner: refused in words, not a crash while writing the variants (corpus case 'delete #12')."""
    os.chdir(case)

    def bad_uvs(stage):
        st = UsdGeom.PrimvarsAPI(_mesh(stage)).GetPrimvar("st")
        if how == "index":
            idx = np.array(st.GetIndices(), dtype=np.int32)
            idx[100] = 10 ** 9
            st.SetIndices(Vt.IntArray.FromNumpy(idx))
        else:
            st.BlockIndices()
            st.Set(Vt.Vec2fArray.FromNumpy(np.zeros((1000, 2), np.float32)))

    _edit(case / "anna.usda", case / "bad.usda", bad_uvs)
    refused(["modify", "model.usdc", "bad.usda", "--variant", "a:fat_percent=30", "--out", "x.usda"], capfd, case, 2,
            "bad.usda", needle)
