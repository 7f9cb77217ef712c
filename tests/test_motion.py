"""Motions: Euler conventions, BVH round trip through retargeting, the MPFB2 T-pose, the procedural walk."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import REPO, SAMPLE, random_pose, same_text_but_rounding
from usdbody import motion as mo
from usdbody.types import Rig
from usdbody.errors import InputError, ParameterError
from usdbody.method.skinning import forward_kinematics

TPOSE = SAMPLE / "makehuman" / "poses" / "game_engine_fk" / "t-pose.json"


@pytest.fixture(scope="session")
def human_rig():
    from usdbody.makehuman.source import MakeHumanSource, build_template

    template, _ = build_template(MakeHumanSource(SAMPLE / "makehuman"), rig="game_engine")
    return template.rig


# --- a BVH writer independent of the reader --------------------------------------


def rig_motion(rig, n_frames=5, seed=3):
    """(T, n, 4, 4) local poses: random rotations, rest bone offsets, the root moving from its rest place."""
    rng = np.random.default_rng(seed)
    local = np.stack([random_pose(rig, rng) for _ in range(n_frames)])
    local[:, :, 3, :3] = rig.rest_transforms[None, :, 3, :3]
    local[1:, 0, 3, :3] += rng.normal(scale=0.2, size=(n_frames - 1, 3))
    return local


def bvh_text(rig, local, order="ZXY", units_per_metre=100.0, z_up=False, frame_time=1 / 30):
    """A BVH file for ``local`` on ``rig``: zero pose = the rig's rest, in world axes (BVH rest has no rotation)."""
    rest_world = forward_kinematics(rig.rest_transforms, rig.parents)
    world = forward_kinematics(local, rig.parents)
    r0 = rest_world[:, :3, :3]
    deltas = np.swapaxes(r0, -1, -2)[None] @ world[..., :3, :3]  # world = rest @ delta
    conv = np.eye(3) if not z_up else np.linalg.inv(mo.Z_UP_TO_Y_UP[:3, :3])  # Y-up -> Z-up, row vectors
    children = {j: [c for c in range(rig.n_joints) if rig.parents[c] == j] for j in range(rig.n_joints)}
    lines = ["HIERARCHY"]

    def emit(j, depth):
        pad = "  " * depth
        p = rig.parents[j]
        off = rest_world[j, 3, :3] - (rest_world[p, 3, :3] if p >= 0 else 0.0)
        lines.append(f"{pad}{'ROOT' if p < 0 else 'JOINT'} {rig.joint_names[j]}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET " + " ".join(f"{x:.17g}" for x in (off @ conv) * units_per_metre))
        chans = ["Xposition", "Yposition", "Zposition"] if p < 0 else []
        chans += [f"{a}rotation" for a in order]
        lines.append(f"{pad}  CHANNELS {len(chans)} " + " ".join(chans))
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            lines.extend([f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0 1 0", pad + "  }"])
        lines.append(pad + "}")

    emit(0, 0)
    lines += ["MOTION", f"Frames: {len(local)}", f"Frame Time: {frame_time:.17g}"]
    for t in range(len(local)):
        row = []
        for j in range(rig.n_joints):
            p = rig.parents[j]
            bvh_local = deltas[t, j] @ (deltas[t, p].T if p >= 0 else np.eye(3))
            bvh_local = conv.T @ bvh_local @ conv
            if p < 0:
                row += list(world[t, j, 3, :3] @ conv * units_per_metre)
            # scipy's upper-case sequences are intrinsic: R = R_a R_b R_c on column vectors.
            row += list(Rotation.from_matrix(bvh_local.T).as_euler(order, degrees=True))
        lines.append(" ".join(f"{x:.17g}" for x in row))
    return "\n".join(lines) + "\n"


# --- conventions -----------------------------------------------------------------


def test_euler_conventions_match_scipy():
    rng = np.random.default_rng(0)
    for order in ("ZXY", "XYZ", "YZX", "ZYX"):
        a = rng.uniform(-2, 2, size=(7, 3))
        ours = mo.euler_rotation(a, order)
        ref = Rotation.from_euler(order, a).as_matrix()  # column-vector R_o0 R_o1 R_o2
        np.testing.assert_allclose(ours, np.swapaxes(ref, -1, -2), atol=1e-12)
    # Blender's XYZ Euler is the extrinsic x, y, z sequence (Rz Ry Rx on column vectors).
    a = rng.uniform(-2, 2, size=(5, 3))
    np.testing.assert_allclose(mo.blender_euler_xyz(a), np.swapaxes(Rotation.from_euler("xyz", a).as_matrix(), -1, -2),
                               atol=1e-12)


def test_hand_written_bvh():
    text = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT arm
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 5 0 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 90 0 0 0 0 0 0 0
0 100 0 90 0 0 0 0 0
"""
    m = mo.parse_bvh(text, "t.bvh", scale=0.01)
    assert m.names == ("hips", "arm") and m.time_codes_per_second == pytest.approx(25.0)
    world = forward_kinematics(m.local, m.parents)
    np.testing.assert_allclose(world[0, 1, 3, :3], [0.1, 0.9, 0.0], atol=1e-12)
    # +90 degrees about Z turns the arm from +X to +Y.
    np.testing.assert_allclose(world[1, 1, 3, :3], [0.0, 1.1, 0.0], atol=1e-12)
    # The rest pose puts the root where the clip starts.
    np.testing.assert_allclose(m.rest_local[0, 3, :3], [0, 0.9, 0], atol=1e-12)
    mz = mo.parse_bvh(text, "t.bvh", scale=0.01, up="z")  # Z-up file: its +Y is our -Z
    np.testing.assert_allclose(forward_kinematics(mz.local, mz.parents)[0, 1, 3, :3], [0.1, 0.0, -0.9], atol=1e-12)


@pytest.mark.parametrize("order,z_up", [("ZXY", False), ("XYZ", True)])
def test_bvh_round_trip_retargets_to_the_original(tiny_template, order, z_up):
    rig = tiny_template.rig
    local = rig_motion(rig)
    text = bvh_text(rig, local, order=order, z_up=z_up)
    m = mo.parse_bvh(text, "rt.bvh", scale=0.01, up="z" if z_up else "y")
    r = mo.retarget(m, rig)
    assert r.matched == rig.joint_names and r.root_scale == pytest.approx(1.0, abs=1e-12)
    got, want = forward_kinematics(r.local, rig.parents), forward_kinematics(local, rig.parents)
    assert np.abs(got[..., :3, :3] - want[..., :3, :3]).max() < 1e-9
    assert np.abs(got[..., 3, :3] - want[..., 3, :3]).max() < 1e-9
    assert np.abs(want[1:, :, :3, :3] - want[:1, :, :3, :3]).max() > 0.1  # the motion really moves


def test_retarget_keeps_target_bone_lengths_and_scales_root_motion(tiny_template):
    rig = tiny_template.rig
    local = rig_motion(rig)
    m = mo.parse_bvh(bvh_text(rig, local), "rt.bvh")
    rest = rig.rest_transforms.copy()
    rest[:, 3, :3] *= 1.5
    big = Rig(rig.joint_paths, rig.parents, forward_kinematics(rest, rig.parents), rest)
    r = mo.retarget(m, big)
    assert r.root_scale == pytest.approx(1.5, rel=1e-9)
    got = forward_kinematics(r.local, big.parents)
    want = forward_kinematics(local, rig.parents)
    np.testing.assert_allclose(got[..., :3, :3], want[..., :3, :3], atol=1e-9)  # same world rotations
    np.testing.assert_allclose(got[..., 3, :3], 1.5 * want[..., 3, :3], atol=1e-9)  # a scaled copy of the motion
    np.testing.assert_allclose(np.linalg.norm(r.local[:, 1:, 3, :3], axis=-1),
                               np.broadcast_to(np.linalg.norm(rest[1:, 3, :3], axis=-1), (len(local), 3)), atol=1e-12)


def test_unknown_rest_copies_local_rotations(tiny_template):
    rig = tiny_template.rig
    local = rig_motion(rig)
    m = mo.Motion(rig.joint_names[1:], [-1, 0, 0], local[:, 1:], np.arange(len(local)))
    r = mo.retarget(m, rig)
    np.testing.assert_allclose(r.local[:, 1:, :3, :3], local[:, 1:, :3, :3], atol=1e-12)
    np.testing.assert_allclose(r.local[:, 1, 3, :3], local[:, 1, 3, :3])  # root-most matched: source translation
    np.testing.assert_allclose(r.local[:, 0], np.broadcast_to(rig.rest_transforms[0], (len(local), 4, 4)))


def test_joint_map_and_no_match(tiny_template):
    rig = tiny_template.rig
    m = mo.parse_bvh(bvh_text(rig, rig_motion(rig)).replace("JOINT mid", "JOINT middle"), "x.bvh")
    assert "mid" not in mo.retarget(m, rig).matched
    assert "mid" in mo.retarget(m, rig, joint_map={"middle": "mid"}).matched
    other = mo.Motion(("a", "b"), [-1, 0], np.broadcast_to(np.eye(4), (1, 2, 4, 4)), [0.0], rest_local=np.stack([np.eye(4)] * 2))
    with pytest.raises(ParameterError, match="no joint of the motion matches"):
        mo.retarget(other, rig)


@pytest.mark.parametrize("edit,match", [
    (lambda t: t.replace("MOTION", "MOTON"), "expected 'MOTION'"),
    (lambda t: t.rsplit("\n", 2)[0] + "\n", "values, expected"),
    (lambda t: t.replace("Zrotation", "Qrotation", 1), "bad channels"),
    (lambda t: t.replace("Frame Time: ", "Frame Time: -"), "Frame Time must be positive"),
    (lambda t: t.replace("OFFSET", "OFFSET x", 1), "expected a number"),
    (lambda t: t.split("MOTION")[0], "unexpected end of file"),
])
def test_malformed_bvh_names_the_problem(tiny_template, edit, match):
    text = edit(bvh_text(tiny_template.rig, rig_motion(tiny_template.rig, 2)))
    with pytest.raises(InputError, match=match) as info:
        mo.parse_bvh(text, "bad.bvh")
    assert str(info.value).startswith("bad.bvh:") and "\n" not in str(info.value)


# --- MPFB2 T-pose ------------------------------------------------------------------


def _y_axis(world, rig, name):
    return world[rig.joint_names.index(name), 1, :3]


def test_mpfb_tpose_makes_the_upper_arms_horizontal(human_rig):
    pose = json.loads(TPOSE.read_text())
    world = forward_kinematics(mo.mpfb_pose(human_rig, pose, str(TPOSE)), human_rig.parents)
    rest = forward_kinematics(human_rig.rest_transforms, human_rig.parents)
    for name, sign in (("upperarm_l", 1), ("upperarm_r", -1), ("lowerarm_l", 1), ("lowerarm_r", -1)):
        y = _y_axis(world, human_rig, name)
        angle = np.degrees(np.arccos(np.clip(sign * y[0] / np.linalg.norm(y), -1, 1)))
        assert angle < 7.0, (name, angle)
        rest_angle = np.degrees(np.arccos(sign * _y_axis(rest, human_rig, name)[0]))
        assert rest_angle > 30.0  # the dress pose is not already a T-pose
    # Bones the pose does not name keep their parent-local transforms.
    j = human_rig.joint_names.index("head")
    np.testing.assert_allclose(mo.mpfb_pose(human_rig, pose)[j], human_rig.rest_transforms[j])
    with pytest.raises(InputError, match="bone_rotations"):
        mo.mpfb_pose(human_rig, {"x": 1})


# --- procedural walk ----------------------------------------------------------------


def test_walk_alternates_feet_stays_on_the_ground_and_loops(human_rig):
    params = mo.WalkParameters()
    n = params.frames
    m = mo.walk(human_rig, params, samples=n + 1)
    world = forward_kinematics(m.local, human_rig.parents)
    rest = forward_kinematics(human_rig.rest_transforms, human_rig.parents)
    ix = {k: human_rig.joint_names.index(k) for k in ("pelvis", "foot_l", "foot_r", "ball_l", "ball_r", "Root")}
    rel_l = world[:n, ix["foot_l"], 3, 2] - world[:n, ix["pelvis"], 3, 2]
    rel_r = world[:n, ix["foot_r"], 3, 2] - world[:n, ix["pelvis"], 3, 2]
    assert np.ptp(rel_l) > 0.3 and np.ptp(rel_r) > 0.3  # strides of tens of cm
    assert np.corrcoef(rel_l, rel_r)[0, 1] < -0.8  # one foot forward while the other is back
    assert rel_r[np.argmax(rel_l)] < rel_r.min() + 0.25 * np.ptp(rel_r)
    assert rel_l[np.argmax(rel_r)] < rel_l.min() + 0.25 * np.ptp(rel_l)
    feet = [ix[k] for k in ("foot_l", "foot_r", "ball_l", "ball_r")]
    above = world[:, feet, 3, 1] - rest[feet, 3, 1]
    assert above.min() > -1e-9 and np.abs(above.min(axis=1)).max() < 1e-9  # a foot on the ground every frame
    assert above.max() > 0.05  # the swing foot clears the ground
    assert np.ptp(world[:, ix["pelvis"], 3, 1]) > 0.01  # pelvis bob
    assert np.abs(world[:, feet, 3, 0] - rest[feet, 3, 0]).max() < 0.05  # legs swing in the sagittal plane
    # Loop: frame n is frame 0 moved one cycle forward along +Z.
    travel = world[n, ix["Root"], 3, 2] - world[0, ix["Root"], 3, 2]
    assert 0.8 < travel < 2.0
    shifted = world[n].copy()
    shifted[:, 3, 2] -= travel
    np.testing.assert_allclose(shifted, world[0], atol=1e-12)
    assert np.all(np.diff(world[:, ix["Root"], 3, 2]) > 0)


def test_walk_on_a_taller_body_scales_steps(human_rig):
    m = mo.walk(human_rig)
    rest = human_rig.rest_transforms.copy()
    rest[:, 3, :3] *= 1.1
    tall = Rig(human_rig.joint_paths, human_rig.parents, forward_kinematics(rest, human_rig.parents), rest)
    r = mo.retarget(m, tall)
    assert r.root_scale == pytest.approx(1.1, rel=1e-9)
    np.testing.assert_allclose(forward_kinematics(r.local, tall.parents)[..., 3, :3],
                               1.1 * forward_kinematics(m.local, human_rig.parents)[..., 3, :3], atol=1e-9)
    with pytest.raises(ParameterError, match="game_engine joints"):
        mo.walk(Rig(("a",), [-1], np.eye(4)[None], np.eye(4)[None]))


def test_shipped_motions_are_what_the_build_tool_writes(tmp_path):
    sys.path.insert(0, str(REPO / "tools"))
    try:
        import build_motions
    finally:
        sys.path.pop(0)
    assert build_motions.main(["--out-dir", str(tmp_path)]) == 0
    for name in ("tpose.usda", "walk_procedural.usda"):
        if (tmp_path / name).read_bytes() != (SAMPLE / "motions" / name).read_bytes():
            # float32 channels: another CPU may flip their last bit (relative 6e-8)
            same_text_but_rounding((tmp_path / name).read_text(), (SAMPLE / "motions" / name).read_text(), rtol=2e-7)


def test_tpose_bvh_retargets_through_the_reference_pose(human_rig):
    pose = json.loads(TPOSE.read_text())
    tpose = mo.mpfb_pose(human_rig, pose)
    # A BVH whose zero pose is the T-pose: its first frame is that zero pose, its second bends the left elbow.
    t_rig = Rig(human_rig.joint_paths, human_rig.parents, forward_kinematics(tpose, human_rig.parents), tpose)
    frames = np.stack([tpose, tpose])
    j = human_rig.joint_names.index("lowerarm_l")
    frames[1, j, :3, :3] = mo.axis_rotation("x", 0.7) @ frames[1, j, :3, :3]
    m = mo.parse_bvh(bvh_text(t_rig, frames), "tpose.bvh")
    np.testing.assert_allclose(forward_kinematics(m.local[0], m.parents)[:, 3, :3],
                               forward_kinematics(tpose, human_rig.parents)[:, 3, :3], atol=1e-9)
    r = mo.retarget(m, human_rig, reference_local=tpose)
    want = forward_kinematics(frames, human_rig.parents)
    np.testing.assert_allclose(forward_kinematics(r.local, human_rig.parents), want, atol=1e-9)
    # Without the reference, the BVH's zero pose lands on the rig's dress pose instead.
    plain = mo.retarget(m, human_rig)
    np.testing.assert_allclose(plain.local[0], human_rig.rest_transforms, atol=1e-9)
