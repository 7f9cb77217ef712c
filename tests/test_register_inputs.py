"""`usdbody register` refuses what is not a standing whole body, in metres: exit 2, one line, nothing written."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from conftest import SAMPLE
from usdbody.cli import main
from usdbody.makehuman.source import MakeHumanSource
from usdbody.makehuman.population import sample_population
from usdbody.registration.synthetic import drop_region, make_scan
from usdbody.usdio import skel as skel_io

TEMPLATE = SAMPLE / "template.usda"


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    """(vertices, faces) of one held-back body's scan (10 mm remesh: only its size and shape matter here)."""
    template = skel_io.read_template(TEMPLATE)
    body = sample_population(MakeHumanSource(SAMPLE / "makehuman"), 1, "female", 780, template=template).points[0]
    v, f, _, _ = make_scan(body, template.face_vertex_counts, template.face_vertex_indices,
                           np.random.default_rng(780), pitch=0.01)
    return v, f


def refused(tmp_path, capsys, path, *extra):
    out = tmp_path / "out.usdc"
    code = main(["register", "--template", str(TEMPLATE), str(path), *extra, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert not out.exists() and not list(tmp_path.glob(".out*"))
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in err, err
    return lines[0]


def export(tmp_path, name, v, f):
    path = tmp_path / name
    trimesh.Trimesh(v, f, process=False).export(str(path))
    return path


def test_a_cube_and_a_sphere_of_body_size_are_not_bodies(tmp_path, capsys):
    cube = trimesh.creation.box(extents=(1.7, 1.7, 1.7)).subdivide().subdivide().subdivide()
    cube.apply_translation((0, 0.85, 0))
    line = refused(tmp_path, capsys, export(tmp_path, "cube.obj", cube.vertices, cube.faces))
    assert "not a standing body" in line
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.85)
    line = refused(tmp_path, capsys, export(tmp_path, "ball.ply", ball.vertices + [0, 0.85, 0], ball.faces))
    assert "not a standing body" in line


def test_a_body_sized_box_fits_no_body(tmp_path, capsys):
    box = trimesh.creation.box(extents=(0.45, 1.7, 0.3)).subdivide().subdivide().subdivide()
    line = refused(tmp_path, capsys, export(tmp_path, "pillar.obj", box.vertices + [0, 0.85, 0], box.faces))
    assert "does not look like a body" in line


def test_half_a_body_is_a_partial_scan(tmp_path, capsys, scan):
    v, f = scan
    xz = v[:, [0, 2]] - v[:, [0, 2]].mean(axis=0)
    major = np.linalg.eigh(np.cov(xz.T))[1][:, 1]
    hv, hf = drop_region(v, f, xz @ major > 0)  # the left or right half
    line = refused(tmp_path, capsys, export(tmp_path, "half.ply", hv, hf))
    assert "partial scan" in line


def test_centimetres_point_to_mesh_scale(tmp_path, capsys, scan):
    v, f = scan
    line = refused(tmp_path, capsys, export(tmp_path, "cm.obj", v * 100, f))
    assert "--mesh-scale 0.01" in line
    line = refused(tmp_path, capsys, export(tmp_path, "mm.obj", v * 1000, f), "--mesh-scale", "0.01")
    assert "--mesh-scale 0.001" in line


def test_lying_down_points_to_mesh_up(tmp_path, capsys, scan):
    v, f = scan
    z_up = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)  # a Z-up file read as Y-up: the body lies down
    line = refused(tmp_path, capsys, export(tmp_path, "zup.obj", z_up, f))
    assert "--mesh-up Z" in line and "upright" in line


@pytest.mark.parametrize("content,expect", [(b"", "empty"), (b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2",
                                                                   "cannot be read"),
                                             (b"# nothing\n", "0 vertices")])
def test_empty_or_unreadable_files(tmp_path, capsys, content, expect):
    path = tmp_path / ("scan.ply" if content.startswith(b"ply") else "scan.obj")
    path.write_bytes(content)
    assert expect in refused(tmp_path, capsys, path)


def test_missing_file_and_unknown_suffix(tmp_path, capsys):
    assert "no such file" in refused(tmp_path, capsys, tmp_path / "nope.ply")
    other = tmp_path / "scan.stl"
    other.write_text("solid x\nendsolid x\n")
    assert "expected an OBJ, PLY or USD scan" in refused(tmp_path, capsys, other)
