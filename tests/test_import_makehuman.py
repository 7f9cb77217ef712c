"""`usdbody import-makehuman`: the template asset against the rig's own data and UsdSkel's skinning."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
from pxr import Usd

from conftest import SAMPLE, assert_cli_fails, random_pose
from usdbody.cli import main
from usdbody.makehuman.source import MakeHumanSource, default_human_points, evaluate_placements
from usdbody.method.skinning import forward_kinematics, linear_blend_skinning, skinning_transforms
from usdbody.usdio import skel as skel_io
from usdbody.usdio.animation import author_animation, bind_animation, usd_skinned_points

MH = SAMPLE / "makehuman"


def _yup(p):
    # MakeHuman's default_position is Blender Z-up: (x, y, z)_blender = (x, -z, y)_yup.
    x, y, z = p
    return np.array([x, z, -y])


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    out = tmp_path_factory.mktemp("imp") / "t.usda"
    assert main(["import-makehuman", "--source", str(MH), "--no-regressor", "--out", str(out)]) == 0
    return out


def test_template_matches_rig_definition(imported):
    assert main(["validate", str(imported)]) == 0
    t = skel_io.read_template(imported)
    assert t.n_vertices == 13380 and t.n_joints == 53
    rig = json.loads((MH / "rigs/standard/rig.game_engine.json").read_text())
    source = MakeHumanSource(MH)
    spec = source.rig_spec("game_engine")
    heads, tails = evaluate_placements(spec, default_human_points(source), source.vertex_groups())
    assert spec.joint_paths == t.rig.joint_paths
    for path, m, ehead, tail in zip(t.rig.joint_paths, t.rig.bind_transforms, heads, tails):
        bone = rig[path.rsplit("/", 1)[-1]]
        head = _yup(bone["head"]["default_position"])
        assert np.abs(m[3, :3] - head).max() < 1e-6, path
        assert np.abs(m[3, :3] - ehead).max() < 1e-6, path
        y_axis = m[1, :3]
        assert np.abs(y_axis - (tail - ehead) / np.linalg.norm(tail - ehead)).max() < 1e-6, path
        assert np.abs(m[:3, :3] @ m[:3, :3].T - np.eye(3)).max() < 1e-9
    np.testing.assert_allclose(t.joint_weights.sum(axis=1), 1.0, atol=1e-6)
    # Parent-local rest transforms compose back to the bind pose.
    np.testing.assert_allclose(forward_kinematics(t.rig.rest_transforms, t.rig.parents), t.rig.bind_transforms,
                               atol=1e-9)


def test_import_is_byte_reproducible(imported, tmp_path):
    again = tmp_path / "again.usda"
    assert main(["import-makehuman", "--source", str(MH), "--no-regressor", "--out", str(again)]) == 0
    assert again.read_bytes() == imported.read_bytes()


def test_default_rig(tmp_path):
    out = tmp_path / "d.usdc"
    assert main(["import-makehuman", "--source", str(MH), "--rig", "default", "--no-regressor", "--out", str(out)]) == 0
    t = skel_io.read_template(out)
    assert t.n_joints == 163
    assert len(set(t.rig.joint_names)) == 163
    assert main(["validate", str(out)]) == 0
    # MakeHuman's "pelvis.L" is no valid path element: the hierarchy must survive as one tree.
    assert int((t.rig.parents < 0).sum()) == 1
    assert "root/pelvis_L/upperleg01_L" in t.rig.joint_paths
    np.testing.assert_allclose(forward_kinematics(t.rig.rest_transforms, t.rig.parents), t.rig.bind_transforms,
                               atol=1e-9)
    from pxr import UsdSkel, Vt

    ok, why = UsdSkel.Topology(Vt.TokenArray(list(t.rig.joint_paths))).Validate()
    assert ok, why


def test_usdskel_skinning_of_every_joint_matches_numpy(imported):
    t = skel_io.read_template(imported)
    rng = np.random.default_rng(11)
    times = [0.0, 5.0, 10.0, 20.0]
    poses = np.stack([random_pose(t.rig, rng, amount=0.35) for _ in times])
    stage = Usd.Stage.Open(str(imported))
    stage.SetEditTarget(stage.GetSessionLayer())
    author_animation(stage, "/Template/Skeleton/Anim", t.rig.joint_paths, poses, times)
    bind_animation(stage.GetPrimAtPath("/Template/Skeleton"), "/Template/Skeleton/Anim")
    for time, pose in zip(times, poses):
        ours = linear_blend_skinning(t.points, t.joint_indices, t.joint_weights,
                                     skinning_transforms(forward_kinematics(pose, t.rig.parents), t.rig.bind_transforms))
        theirs = usd_skinned_points(stage, "/Template/Body", Usd.TimeCode(time))
        err = np.abs(ours - theirs).max()
        assert err < 1e-5, f"time {time}: max difference {err:.3g} m"
        assert np.abs(theirs - t.points).max() > 0.05


def _broken_copy(tmp_path):
    dst = tmp_path / "mh"
    shutil.copytree(MH, dst)
    return dst


def _fails(argv, out, capsys, *needles):
    assert_cli_fails(argv, out, capsys, *needles)
    folder = os.path.dirname(out) or "."
    assert not os.path.isdir(folder) or not [p for p in os.listdir(folder) if p.startswith(".t.")]


def test_bad_inputs_exit_2_and_write_nothing(tmp_path, capsys):
    out = str(tmp_path / "t.usda")
    _fails(["import-makehuman", "--source", str(tmp_path / "missing"), "--out", out], out, capsys, "missing")
    _fails(["import-makehuman", "--source", str(MH), "--rig", "nosuch", "--out", out], out, capsys,
           "nosuch", "game_engine", "default")
    src = _broken_copy(tmp_path)
    obj = src / "3dobjs/base.obj"
    lines = obj.read_text().splitlines(keepends=True)
    obj.write_text("".join(lines[: len(lines) // 3]))
    _fails(["import-makehuman", "--source", str(src), "--out", out], out, capsys, "base.obj")
    # Cut between two face lines: every line parses, but faces are missing.
    cut = [i for i, ln in enumerate(lines) if ln.startswith("f ")][5000]
    obj.write_text("".join(lines[:cut]))
    _fails(["import-makehuman", "--source", str(src), "--out", out], out, capsys, "base.obj", "truncated")
    shutil.copy(MH / "3dobjs/base.obj", obj)
    rig = src / "rigs/standard/rig.game_engine.json"
    rig.write_text(rig.read_text()[:5000])
    _fails(["import-makehuman", "--source", str(src), "--out", out], out, capsys, "rig.game_engine.json", "line")
    _fails(["import-makehuman", "--source", str(MH), "--out", str(tmp_path / "no/such/dir/t.usda")],
           str(tmp_path / "no/such/dir/t.usda"), capsys, "does not exist")


def test_unwritable_output(tmp_path, capsys):
    # A directory where the file should go cannot be replaced, even by root.
    (tmp_path / "t.usda").mkdir()
    assert main(["import-makehuman", "--source", str(MH), "--out", str(tmp_path / "t.usda")]) == 2
    assert "cannot be overwritten" in capsys.readouterr().err
    if os.geteuid() != 0:  # root can write to read-only folders
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        _fails(["import-makehuman", "--source", str(MH), "--out", str(ro / "t.usda")], str(ro / "t.usda"), capsys,
               "not writable")


def test_output_must_be_usd(tmp_path, capsys):
    _fails(["import-makehuman", "--source", str(MH), "--out", str(tmp_path / "t.obj")], str(tmp_path / "t.obj"),
           capsys, ".usda")
