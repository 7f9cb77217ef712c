"""A procedural walk cycle on a game-engine rig: sinusoidal hip and knee flexion, opposite arm swing, pelvis bob."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..method.skinning import forward_kinematics
from ..types import Rig
from .clip import Motion
from .retarget import apply_world_deltas
from .rotations import axis_rotation


WALK_JOINTS = ("Root", "pelvis", "spine_01", "spine_02", "spine_03", "thigh_l", "calf_l", "foot_l", "thigh_r",
               "calf_r", "foot_r", "upperarm_l", "lowerarm_l", "upperarm_r", "lowerarm_r")
FOOT_JOINTS = ("foot_l", "ball_l", "foot_r", "ball_r")


@dataclass(frozen=True)
class WalkParameters:
    """Angles in degrees. Hip flexion ``hip_mean + hip_amplitude sin(phase)``, knee flexion
    ``knee_min + knee_amplitude max(0, cos(phase))^2`` (peak in mid-swing), arm swing opposite the
    leg, pelvis yaw toward the forward leg with the chest counter-turning. The upper arms are
    first brought ``arm_adduction`` toward the body from the dress pose (an A-pose) and the
    forearms swung by ``forearm_offset`` (negative: straighter than the dress pose's bent elbows)."""

    frames: int = 28  # one cycle (two steps), 1.17 s at 24 fps
    hip_mean: float = 8.0
    hip_amplitude: float = 20.0
    knee_min: float = 4.0
    knee_amplitude: float = 50.0
    arm_amplitude: float = 14.0
    arm_adduction: float = 20.0
    forearm_offset: float = -25.0
    pelvis_yaw: float = 4.0


def _flex(angle_rad) -> np.ndarray:
    """Rotation about world X that swings a downward limb forward (+Z) by ``angle``."""
    return axis_rotation("x", -np.asarray(angle_rad))


def walk(rig: Rig, params: WalkParameters = WalkParameters(), samples: int | None = None) -> Motion:
    """A procedural walk cycle on a game_engine-named rig, facing +Z, 24 time codes per second.

    Sagittal rotations are about the world X axis (left-right); the pelvis bob keeps the lowest
    foot joint at its rest height (ground contact); the forward speed is the stance foot's mean
    backward speed relative to the pelvis, so the planted foot slides little. Frame ``frames``
    would repeat frame 0 (plus one cycle of forward travel): the clip loops.

    samples : frames to produce (default ``params.frames``, one cycle); more continue the loop.
    Returns a Motion on ``rig`` (rest_local = the rig's rest), at times 0..samples-1.
    """
    names = rig.joint_names
    missing = [n for n in WALK_JOINTS + FOOT_JOINTS if n not in names]
    if missing:
        raise ParameterError(f"the procedural walk needs the game_engine joints; the rig lacks {', '.join(missing)}")
    period = params.frames
    n = period if samples is None else int(samples)
    if period < 4 or n < 1:
        raise ParameterError(f"walk: frames per cycle must be at least 4 and samples at least 1, got {period}, {n}")
    idx = {k: names.index(k) for k in WALK_JOINTS + FOOT_JOINTS}
    n_eval = max(n, period)  # at least one cycle, to measure the stride
    phase = 2 * np.pi * np.arange(n_eval) / period
    deg = np.pi / 180
    rotations = np.broadcast_to(np.eye(3), (n_eval, rig.n_joints, 3, 3)).copy()
    offsets = np.zeros((n_eval, rig.n_joints, 3))
    # Positive yaw about +Y turns +X (the body's left) backward; the left hip leads while sin > 0.
    yaw = -params.pelvis_yaw * deg * np.sin(phase)
    pelvis_turn = axis_rotation("y", yaw)
    chest_turn = axis_rotation("y", -yaw)
    rotations[:, idx["pelvis"]] = pelvis_turn
    rotations[:, idx["spine_01"]] = axis_rotation("y", 0.5 * yaw)
    rotations[:, idx["spine_02"]] = axis_rotation("y", -0.5 * yaw)
    rotations[:, idx["spine_03"]] = chest_turn
    for side, shift in (("l", 0.0), ("r", np.pi)):
        ph = phase + shift
        hip = (params.hip_mean + params.hip_amplitude * np.sin(ph)) * deg
        knee = (params.knee_min + params.knee_amplitude * np.maximum(0.0, np.cos(ph)) ** 2) * deg
        rotations[:, idx[f"thigh_{side}"]] = _flex(hip) @ pelvis_turn
        rotations[:, idx[f"calf_{side}"]] = _flex(hip - knee) @ pelvis_turn
        rotations[:, idx[f"foot_{side}"]] = pelvis_turn  # foot kept level
        arm = -params.arm_amplitude * deg * np.sin(ph)
        # About +Z a negative angle turns the left (+X) arm down toward the body, a positive the right.
        adduct = axis_rotation("z", (-1 if side == "l" else 1) * params.arm_adduction * deg)
        rotations[:, idx[f"upperarm_{side}"]] = adduct @ _flex(arm) @ chest_turn
        rotations[:, idx[f"lowerarm_{side}"]] = adduct @ _flex(arm + params.forearm_offset * deg) @ chest_turn
    # Joints the walk does not name follow their parents rigidly.
    named = {idx[k] for k in WALK_JOINTS}
    for j, p in enumerate(rig.parents):
        if j not in named and p >= 0:
            rotations[:, j] = rotations[:, p]
    ref = rig.rest_transforms
    feet = [idx[k] for k in FOOT_JOINTS]
    rest_world = forward_kinematics(ref, rig.parents)
    world = forward_kinematics(apply_world_deltas(ref, rig.parents, rotations, offsets), rig.parents)
    # Pelvis bob: lift or drop so the lowest foot joint sits at its rest height.
    drop = (world[:, feet, 3, 1] - rest_world[feet, 3, 1][None]).min(axis=1)
    offsets[:, idx["pelvis"], 1] = -drop
    # Forward travel: the stance foot's backward excursion per half cycle.
    foot_z = world[:period, idx["foot_l"], 3, 2] - world[:period, idx["pelvis"], 3, 2]
    speed = (foot_z.max() - foot_z.min()) / (period / 2)  # metres per frame
    offsets[:, idx["Root"], 2] = speed * np.arange(n_eval)
    local = apply_world_deltas(ref, rig.parents, rotations, offsets)[:n]
    return Motion(names, rig.parents, local, np.arange(n, dtype=np.float64), 24.0, ref)
