"""Correspondence sets: format, reproducibility, sample-set properties, mesh-file import."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from conftest import SAMPLE, assert_cli_fails
from usdbody.cli import main
from usdbody.meshfiles import write_obj
from usdbody.usdio import examples as examples_io
from usdbody.usdio import skel as skel_io

TEMPLATE = SAMPLE / "template.usda"
MH = SAMPLE / "makehuman"


@pytest.fixture(scope="module")
def template():
    return skel_io.read_template(TEMPLATE)


@pytest.fixture(scope="module", params=["female", "male"])
def sample_set(request, template):
    return request.param, examples_io.read_examples(SAMPLE / f"examples_{request.param}.usdc", template)


def test_population_is_byte_reproducible_and_valid(tmp_path, template):
    a, b = tmp_path / "a.usdc", tmp_path / "b.usdc"
    for out in (a, b):
        assert main(["population", "--source", str(MH), "--count", "10", "--sex", "female", "--seed", "3",
                     "--template", str(TEMPLATE), "--out", str(out)]) == 0
    assert a.read_bytes() == b.read_bytes()
    assert main(["validate", str(a)]) == 0
    # Any USD reader composes complete meshes: topology comes through the inherited class.
    stage = Usd.Stage.Open(str(a))
    meshes = [UsdGeom.Mesh(p) for p in stage.GetDefaultPrim().GetChildren() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 10
    for m in meshes:
        assert len(m.GetPointsAttr().Get()) == 13380
        assert np.array_equal(np.asarray(m.GetFaceVertexIndicesAttr().Get()), template.face_vertex_indices)


def test_sample_sets_are_adults_and_individuals(sample_set):
    sex, bodies = sample_set
    assert len(bodies) == 60 and set(bodies.sexes) == {sex}
    p = bodies.points
    stature = (p[..., 1].max(1) - p[..., 1].min(1)) * 100
    need, bounds = {"female": ((150, 178), (140, 195)), "male": ((162, 190), (150, 205))}[sex]
    assert stature.min() <= need[0] and stature.max() >= need[1], (stature.min(), stature.max())
    assert stature.min() >= bounds[0] and stature.max() <= bounds[1], (stature.min(), stature.max())
    flat = p.reshape(len(p), -1, 3)
    closest = min(np.linalg.norm(flat[i] - flat[j], axis=1).mean() for i in range(len(p)) for j in range(i))
    assert closest >= 0.005, closest
    assert bodies.reference_joints.shape == (60, 53, 3)
    assert all("macros" in dict(pr) for pr in bodies.provenance)
    path = SAMPLE / f"examples_{sex}.usdc"
    assert path.stat().st_size <= 15 * 2**20


def test_obj_round_trip_through_import_meshes(tmp_path, template):
    bodies = examples_io.read_examples(SAMPLE / "examples_female.usdc", template, names=["female_003", "female_010"])
    files = []
    for name, pts in zip(bodies.names, bodies.points):
        files.append(str(write_obj(tmp_path / f"{name}.obj", pts, template.face_vertex_counts,
                                   template.face_vertex_indices, name)))
    out = tmp_path / "scans.usda"
    assert main(["import-meshes", "--template", str(TEMPLATE), *files, "--sex", "female", "--out", str(out)]) == 0
    back = examples_io.read_examples(out, template)
    assert back.names == bodies.names
    assert np.abs(back.points - bodies.points).max() <= 1e-7
    assert main(["validate", str(out)]) == 0


def _fails(argv, out, capsys, *needles):
    assert_cli_fails(argv, out, capsys, *needles)


def test_bad_mesh_files(tmp_path, template, capsys):
    pts = template.points
    counts, idx = template.face_vertex_counts, template.face_vertex_indices
    out = str(tmp_path / "o.usda")
    base = ["import-meshes", "--template", str(TEMPLATE), "--sex", "female"]
    more = write_obj(tmp_path / "more.obj", np.vstack([pts, pts[:1]]), counts, idx)
    _fails(base + [str(more), "--out", out], out, capsys, "more.obj", "13381", "13380")
    swapped = idx.copy()
    swapped[[0, 5]] = swapped[[5, 0]]
    faces = write_obj(tmp_path / "faces.obj", pts, counts, swapped)
    _fails(base + [str(faces), "--out", out], out, capsys, "faces.obj", "faces differ")
    bad = pts.copy()
    bad[7, 1] = np.nan
    nan = write_obj(tmp_path / "nan.obj", bad, counts, idx)
    _fails(base + [str(nan), "--out", out], out, capsys, "nan.obj", "vertex 7")
    good = write_obj(tmp_path / "a.obj", pts, counts, idx)
    (tmp_path / "b").mkdir()
    dup = write_obj(tmp_path / "b" / "a.obj", pts, counts, idx)
    _fails(base + [str(good), str(dup), "--out", out], out, capsys, "a.obj", "repeats")
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999\n")
    _fails(base + [str(junk), "--out", out], out, capsys, "junk.ply")
    _fails(base + [str(tmp_path / "missing.obj"), "--out", out], out, capsys, "missing.obj")


def test_reader_names_the_offending_body(tmp_path, template):
    from usdbody.errors import TopologyError, UsdFormatError
    from usdbody.types import BodySet

    bodies = BodySet(["x", "y"], ["female", "male"], np.stack([template.points, template.points + 0.01]))
    path = examples_io.write_examples(template, bodies, tmp_path / "s.usda")
    with pytest.raises(UsdFormatError, match="no body named 'z'"):
        examples_io.read_examples(path, template, names=["z"])
    small = template.replace(points=template.points[:100])
    with pytest.raises(TopologyError, match="body 'x'.*13380 vertices"):
        examples_io.read_examples(path, small)


def test_repeated_body_names_in_a_set_are_refused(tmp_path, template):
    from pxr import Usd

    from usdbody.errors import UsdFormatError
    from usdbody.types import BodySet

    bodies = BodySet(["a", "b"], ["female", "female"], np.stack([template.points, template.points + 0.01]))
    path = examples_io.write_examples(template, bodies, tmp_path / "s.usda")
    stage = Usd.Stage.Open(str(path))
    stage.GetPrimAtPath("/Examples/b").GetAttribute("usdbody:name").Set("a")
    stage.GetRootLayer().Save()
    with pytest.raises(UsdFormatError, match="both named 'a'"):
        examples_io.read_examples(path, template)


def test_frozen_arrays_are_shared_only_when_nobody_can_write_them(sample_set):
    """A set's points are read-only and shared with replacements; a writable array given to a
    dataclass is copied, so writing it afterwards changes nothing inside."""
    from usdbody.types import BodySet

    sample_set = sample_set[1]
    assert not sample_set.points.flags.writeable
    again = BodySet(names=sample_set.names, sexes=sample_set.sexes, points=sample_set.points,
                    provenance=sample_set.provenance)
    assert again.points is sample_set.points
    mine = np.array(sample_set.points)
    copy = BodySet(names=sample_set.names, sexes=sample_set.sexes, points=mine, provenance=sample_set.provenance)
    mine[0, 0, 0] += 1.0
    assert copy.points is not mine and copy.points[0, 0, 0] == sample_set.points[0, 0, 0]
    view = sample_set.points[:2]  # read-only, but a view: its base could be shared elsewhere
    assert BodySet(names=sample_set.names[:2], sexes=sample_set.sexes[:2], points=view,
                   provenance=sample_set.provenance[:2]).points is not view


def test_an_unpickled_template_keeps_numpys_own_dtypes(template):
    """Pickled arrays come back with equal but distinct dtype objects (as on a Dask worker); the
    Template rebuilt from them must not keep those, or np.asarray(x, dtype) makes a new view each
    time and the caches keyed on its frozen arrays (skinning, UV rows) never hit."""
    import pickle

    back = pickle.loads(pickle.dumps(template, protocol=5))
    for name, dtype in (("uvs", np.float32), ("points", np.float64), ("face_vertex_counts", np.int32),
                        ("joint_weights", np.float64)):
        a = getattr(back, name)
        assert a.dtype is np.dtype(dtype) and np.asarray(a, dtype=dtype) is a, name


def test_frozen_cache_builds_once_per_frozen_arrays_and_never_for_writable_ones():
    """FrozenCache: one build for the same read-only arrays, a fresh build for other arrays (even
    equal ones), for writable ones and borrowed views every time, and anew once the store fills."""
    from usdbody.types import FrozenCache

    built = []
    cache = FrozenCache(limit=2)

    def frozen(values):
        a = np.array(values, dtype=np.float64)
        a.setflags(write=False)
        return a

    a, b = frozen([1.0, 2.0]), frozen([1.0, 2.0])
    get = lambda arrays, extra=(): cache.get(arrays, lambda: built.append(arrays) or len(built), extra)  # noqa: E731
    assert get((a, None)) == get((a, None)) == 1
    assert get((b, None)) == 2  # equal values, another array
    assert get((a, None), extra=(5,)) == 3
    writable = np.array([1.0, 2.0])
    assert get((writable,)) == 4 and get((writable,)) == 5
    view = a[:]  # read-only but not owning its data: someone else's buffer
    assert get((view,)) == 6 and get((view,)) == 7
    for i in range(5):  # past the limit: the store is cleared, and rebuilt values are still right
        get((frozen([float(i)]),))
    assert get((a, None)) == len(built)
