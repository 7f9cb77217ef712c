"""Shared fixtures: a small synthetic skinned template, and paths to sample data."""

from __future__ import annotations

import os
import re

# As the CLI does: one BLAS thread, so outputs are byte-identical to the committed sample assets.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from pathlib import Path  # noqa: E402

import numpy as np
import pytest

from usdbody.method.skinning import local_from_world
from usdbody.types import Rig, Template

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_assets"
SHARED_MAKEHUMAN = REPO.parent / "shared" / "makehuman"


def rot(axis: str, angle: float) -> np.ndarray:
    """4x4 row-vector rotation about a principal axis."""
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m[i, i], m[i, j], m[j, i], m[j, j] = c, s, -s, c
    return m


def translate(t) -> np.ndarray:
    m = np.eye(4)
    m[3, :3] = t
    return m


def make_tiny_template(n_rings: int = 12, n_around: int = 10) -> Template:
    """A 1.2 m tall tube skinned to a 4-joint chain with a branch, bind axes not world-aligned."""
    heights = np.linspace(0.0, 1.2, n_rings)
    ang = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    radius = 0.1 + 0.03 * np.sin(heights * 5)
    pts = np.stack([np.outer(radius, np.cos(ang)), np.repeat(heights[:, None], n_around, 1),
                    np.outer(radius, np.sin(ang))], -1).reshape(-1, 3)
    faces = []
    for r in range(n_rings - 1):
        for a in range(n_around):
            b = (a + 1) % n_around
            faces.append([r * n_around + a, r * n_around + b, (r + 1) * n_around + b, (r + 1) * n_around + a])
    faces = np.array(faces)
    joint_heights = [0.0, 0.4, 0.8, 1.0]
    paths = ["root", "root/mid", "root/mid/top", "root/mid/side"]
    parents = [-1, 0, 1, 1]
    bind = []
    for j, h in enumerate(joint_heights):
        m = rot("z", 0.3 * j) @ rot("x", 0.2 * j)
        m[3, :3] = [0.02 * j, h, 0.0]
        bind.append(m)
    bind = np.array(bind)
    # Two influences per vertex, from the two nearest joints along the tube.
    jh = np.array(joint_heights[:3])
    d = np.abs(pts[:, 1:2] - jh[None, :])
    order = np.argsort(d, axis=1, kind="stable")[:, :2]
    w = 1.0 / (np.take_along_axis(d, order, 1) + 0.05)
    w /= w.sum(1, keepdims=True)
    uvs = np.stack([np.linspace(0, 1, faces.size), np.linspace(1, 0, faces.size)], -1)
    rig = Rig(paths, parents, bind, local_from_world(bind, np.array(parents)))
    return Template(points=pts, face_vertex_counts=np.full(len(faces), 4), face_vertex_indices=faces.ravel(),
                    uvs=uvs, rig=rig, joint_indices=order, joint_weights=w, name="Tiny",
                    info={"rig": "tiny", "n_vertices": len(pts)})


@pytest.fixture(scope="session")
def tiny_template() -> Template:
    return make_tiny_template()


def random_pose(rig: Rig, rng: np.random.Generator, amount: float = 0.6) -> np.ndarray:
    """(n_joints, 4, 4) parent-local matrices: rest pose with random rotations and small translations."""
    local = rig.rest_transforms.copy()
    for j in range(rig.n_joints):
        r = rot("x", rng.uniform(-amount, amount)) @ rot("y", rng.uniform(-amount, amount)) @ rot("z", rng.uniform(-amount, amount))
        r[3, :3] = rng.normal(scale=0.01, size=3)
        local[j] = r @ local[j]
    return local


@pytest.fixture(scope="session")
def sample_template():
    from usdbody.usdio import skel as skel_io

    return skel_io.read_template(SAMPLE / "template.usda")


@pytest.fixture(scope="session")
def female_set(sample_template):
    from usdbody.usdio import examples as examples_io

    return examples_io.read_examples(SAMPLE / "examples_female.usdc", sample_template)


@pytest.fixture(scope="session")
def female_model_path(tmp_path_factory):
    """The female paper model (--method linear) fitted by the CLI with the paper's calibration, written as USD
    once per session (tests/test_personal.py covers the default person model)."""
    from usdbody.cli import main

    out = tmp_path_factory.mktemp("model") / "female.usdc"
    assert main(["fit", "--template", str(SAMPLE / "template.usda"), "--examples",
                 str(SAMPLE / "examples_female.usdc"), "--calibrate", "--method", "linear", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def female_model(female_model_path):
    from usdbody.usdio.model import read_model

    return read_model(female_model_path)[0]


def assert_cli_fails(argv, out, capsys, *needles) -> str:
    """Run the CLI in-process: exit 2, one line on stderr holding every needle, nothing at ``out``."""
    from usdbody.cli import main

    assert main([str(a) for a in argv]) == 2, argv
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    assert out is None or not os.path.exists(out)
    return err


NUMBER = re.compile(r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?")


def same_text_but_rounding(a: str, b: str, rtol=1e-9, atol=1e-9):
    """a and b are equal apart from numbers that differ in their last digits.

    Rebuilt sample assets are compared with this. The template's rest transforms and joint regressor
    (and the motions' channels, made from them) go through LAPACK, whose kernels OpenBLAS
    picks by CPU, so another processor changes the last bits (the regressor's least squares amplify
    them to 2e-10 between two of the project's machines; 1e-9 of a weight on metre-scale points is
    a nanometre). The same machine gives the same bytes (tests/test_import_makehuman.py), and the
    text around the numbers must be identical."""
    assert NUMBER.sub("#", a) == NUMBER.sub("#", b), "the files differ in more than numbers"
    x = np.array([float(t) for t in NUMBER.findall(a)])
    y = np.array([float(t) for t in NUMBER.findall(b)])
    assert x.shape == y.shape
    bad = ~np.isclose(x, y, rtol=rtol, atol=atol)
    assert not bad.any(), f"{bad.sum()} numbers differ, the worst by {np.abs(x - y)[bad].max():g}"


@pytest.fixture(scope="module")
def client():
    """A dask.distributed Client of an in-process LocalCluster, 2 single-threaded workers talking inproc
    (no sockets); the module is skipped without Dask."""
    distributed = pytest.importorskip("dask.distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                       dashboard_address="127.0.0.1:0")
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()
