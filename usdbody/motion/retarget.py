"""Retargeting a motion to a rig, and MPFB2 poses as a rig's parent-local matrices.

Conventions are those of :mod:`usdbody.types` (metres, +Y up, row-vector 4x4 matrices,
``world[j] = local[j] @ world[parent[j]]``). A :class:`Motion` is a clip of parent-local joint
matrices on its own skeleton, together with the *rest* pose its movement is measured from.

Retargeting (:func:`retarget`) transfers movement, not poses, so that each target body keeps its
own proportions:

* **rotations as world-frame deltas.** For every source joint ``s`` the rotation that takes its
  rest orientation to its current one, measured in the world frame, is
  ``D_s(t) = R_rest[s]^T @ R(t)[s]`` (so ``R(t) = R_rest @ D``). The matched target joint gets
  ``R_t(t)[j] = R_ref[j] @ D_s(t)``, where ``R_ref`` is the target's reference pose (its rest, or
  e.g. its MPFB2 T-pose). A target joint with no source keeps its parent-local rotation
  (``D = D_parent``). Bones therefore turn the way the source bones turn *in the world*, whatever
  the joints' local axis conventions; this is right when the two reference poses look alike (same
  limb directions), which is the main limitation: a BVH whose zero pose is a T-pose needs
  ``reference_local`` set to the rig's T-pose (:func:`mpfb_pose`), not its A-like dress pose.
  There is no IK: feet may slide or float when proportions differ a lot.
* **translations as scaled world-frame offsets.** Bone lengths come from the target (its
  reference local translations). What a source joint's local translation adds to its rest value
  (root motion: the walk's forward travel, the pelvis bob) is taken to the world frame through
  the source parent's current orientation, scaled by ``root_scale`` and re-expressed in the
  target parent's current frame. ``root_scale`` defaults to the ratio of hip heights (the hip
  joint's height above the lowest joint, reference pose of the target over rest pose of the
  source), so a taller body takes longer steps and bobs more, and its feet stay on the ground.
* **unknown source rest** (a SkelAnimation with no Skeleton): local rotations are copied as they
  are, which is right only when both skeletons share joint orientations, and the root-most
  matched joints take the source translations unscaled.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, ParameterError
from ..method.skinning import forward_kinematics
from ..types import Rig, joint_identifier
from .clip import Motion, Retargeted
from .rotations import blender_euler_xyz, compose, nearest_rotation


def _children_counts(parents: np.ndarray) -> np.ndarray:
    counts = np.zeros(len(parents), dtype=np.int64)
    for p in parents:
        if p >= 0:
            counts[p] += 1
    return counts


def hip_height(world: np.ndarray, joint: int) -> float:
    """Height of ``joint`` above the lowest joint. world : (n, 4, 4)."""
    return float(world[joint, 3, 1] - world[:, 3, 1].min())


def _pick_hip(rig: Rig, matched: np.ndarray, hip_joint: str) -> int | None:
    names = rig.joint_names
    if hip_joint in names and matched[names.index(hip_joint)]:
        return names.index(hip_joint)
    kids = _children_counts(rig.parents)
    for j in range(rig.n_joints):
        if matched[j] and kids[j] >= 2:
            return j  # the branching point of spine and legs
    return None


def apply_world_deltas(reference_local: np.ndarray, parents: np.ndarray, rotations: np.ndarray,
                       offsets: np.ndarray) -> np.ndarray:
    """Pose a skeleton by world-frame rotation deltas and world-frame translation offsets.

    reference_local : (n, 4, 4) the pose the deltas start from (rigid)
    parents : (n,) int
    rotations : (T, n, 3, 3) ``D`` with world rotation ``R(t)[j] = R_ref[j] @ D[t, j]``
    offsets : (T, n, 3) added, in the world frame, to each joint's reference offset from its parent

    Returns local : (T, n, 4, 4) parent-local matrices.
    """
    ref_world = forward_kinematics(reference_local, parents)
    r_ref = ref_world[:, :3, :3]
    t_ref = reference_local[:, 3, :3]
    n_frames, n = rotations.shape[:2]
    world_r = np.empty((n_frames, n, 3, 3))
    local = np.zeros((n_frames, n, 4, 4))
    local[..., 3, 3] = 1.0
    for j, p in enumerate(parents):
        world_r[:, j] = r_ref[j] @ rotations[:, j]
        if p < 0:
            local[:, j, :3, :3] = world_r[:, j]
            local[:, j, 3, :3] = t_ref[j] + offsets[:, j]
        else:
            inv_parent = np.swapaxes(world_r[:, p], -1, -2)
            local[:, j, :3, :3] = world_r[:, j] @ inv_parent
            local[:, j, 3, :3] = t_ref[j] + np.einsum("tc,tcd->td", offsets[:, j], inv_parent)
    return local


def match_joints(motion: Motion, rig: Rig, joint_map: dict | None = None) -> np.ndarray:
    """(n_joints,) int: the source joint of each target joint (by leaf name), -1 where none.

    joint_map : optional {source name: target name} renames applied to the source first.
    """
    renamed = [joint_identifier((joint_map or {}).get(n, n)) for n in motion.names]
    lookup = {n: i for i, n in enumerate(renamed)}
    return np.array([lookup.get(n, -1) for n in rig.joint_names], dtype=np.int64)


def retarget(motion: Motion, rig: Rig, *, joint_map: dict | None = None, reference_local: np.ndarray | None = None,
             root_scale: float | None = None, hip_joint: str = "pelvis") -> Retargeted:
    """Transfer ``motion`` to ``rig`` (see the module docstring for the rules).

    reference_local : (n_joints, 4, 4) the target pose the source rest corresponds to
        (default: the rig's rest transforms).
    root_scale : factor for root-motion offsets (default: hip-height ratio, 1 when unknown).

    Raises ParameterError when no joint matches.
    """
    source_of = match_joints(motion, rig, joint_map)
    matched = source_of >= 0
    if not matched.any():
        raise ParameterError(f"no joint of the motion matches the rig by name (motion joints: "
                             f"{', '.join(motion.names[:6])}{', ...' if len(motion.names) > 6 else ''}; "
                             f"rig joints: {', '.join(rig.joint_names[:6])}, ...)")
    ref = rig.rest_transforms if reference_local is None else np.asarray(reference_local, dtype=np.float64)
    ref = compose(nearest_rotation(ref[:, :3, :3]), ref[:, 3, :3])
    parents = rig.parents
    n_frames, m = motion.n_frames, rig.n_joints
    names = tuple(n for n, ok in zip(rig.joint_names, matched) if ok)
    if motion.rest_local is None:
        return Retargeted(_copy_local(motion, ref, parents, source_of), motion.times, motion.time_codes_per_second,
                          names, 1.0)

    src_world = forward_kinematics(motion.local, motion.parents)
    src_rest_world = forward_kinematics(motion.rest_local, motion.parents)
    src_r = nearest_rotation(src_world[..., :3, :3])
    src_rest_r = nearest_rotation(src_rest_world[:, :3, :3])
    deltas_src = np.swapaxes(src_rest_r, -1, -2)[None] @ src_r  # (T, n, 3, 3)
    if root_scale is None:
        hip = _pick_hip(rig, matched, hip_joint)
        root_scale = 1.0
        if hip is not None:
            h_src = hip_height(src_rest_world, source_of[hip])
            h_tgt = hip_height(forward_kinematics(ref, parents), hip)
            if h_src > 1e-9 and h_tgt > 1e-9:
                root_scale = h_tgt / h_src
    # The translation a source joint adds to its rest offset, in the world frame.
    src_off = motion.local[:, :, 3, :3] - motion.rest_local[None, :, 3, :3]
    sp = motion.parents
    world_off = src_off.copy()
    has_parent = sp >= 0
    world_off[:, has_parent] = np.einsum("tnc,tncd->tnd", src_off[:, has_parent], src_r[:, sp[has_parent]])

    rotations = np.empty((n_frames, m, 3, 3))
    offsets = np.zeros((n_frames, m, 3))
    for j, p in enumerate(parents):
        s = source_of[j]
        if s >= 0:
            rotations[:, j] = deltas_src[:, s]
            offsets[:, j] = root_scale * world_off[:, s]
        else:
            rotations[:, j] = rotations[:, p] if p >= 0 else np.eye(3)
    local = apply_world_deltas(ref, parents, rotations, offsets)
    return Retargeted(local, motion.times, motion.time_codes_per_second, names, float(root_scale))


def _copy_local(motion: Motion, ref: np.ndarray, parents: np.ndarray, source_of: np.ndarray) -> np.ndarray:
    """Source local rotations as they are; translations from the target except the root-most matched."""
    local = np.broadcast_to(ref, (motion.n_frames,) + ref.shape).copy()
    matched = source_of >= 0
    for j, p in enumerate(parents):
        s = source_of[j]
        if s < 0:
            continue
        local[:, j, :3, :3] = nearest_rotation(motion.local[:, s, :3, :3])
        ancestors_matched = False
        q = p
        while q >= 0:
            ancestors_matched |= bool(matched[q])
            q = parents[q]
        if not ancestors_matched:
            local[:, j, 3, :3] = motion.local[:, s, 3, :3]
    return local


# --- MPFB2 poses ---------------------------------------------------------------


def mpfb_pose(rig: Rig, pose: dict, where: str = "pose") -> np.ndarray:
    """The rig posed by an MPFB2 pose dictionary (``bone_rotations``, ``bone_translations``).

    Each rotation is a Blender ``rotation_euler`` (mode XYZ, radians) in the bone's rest frame and
    each translation a pose-bone ``location`` in the same frame (MPFB2 ``RigService.set_pose_from_dict``).
    Bones the rig lacks are ignored. Returns local : (n_joints, 4, 4).
    """
    if not isinstance(pose, dict) or "bone_rotations" not in pose:
        raise InputError(f"{where}: not an MPFB2 pose (no 'bone_rotations')")
    names = rig.joint_names

    def entries(key):
        value = pose.get(key) or {}
        if isinstance(value, list) and not value:
            return {}  # MPFB2 writes an empty list when nothing is translated
        if not isinstance(value, dict):
            raise InputError(f"{where}: '{key}' must map bone names to three numbers")
        out = {}
        for bone, v in value.items():
            try:
                a = np.array(v, dtype=np.float64)
            except (TypeError, ValueError):
                a = np.zeros(0)
            if a.shape != (3,) or not np.isfinite(a).all():
                raise InputError(f"{where}: '{key}.{bone}' must be three finite numbers, got {v!r}")
            out[bone] = a
        return out

    # MPFB2 names bones as Blender does (pelvis.L); the rig's joints carry them as identifiers.
    rotations = {joint_identifier(b): v for b, v in entries("bone_rotations").items()}
    translations = {joint_identifier(b): v for b, v in entries("bone_translations").items()}
    if not any(b in names for b in list(rotations) + list(translations)):
        raise ParameterError(f"{where}: names no bone of the rig (pose bones: {', '.join(sorted(rotations)[:5])})")
    local = rig.rest_transforms.copy()
    for j, name in enumerate(names):
        if name in rotations or name in translations:
            basis = compose(blender_euler_xyz(rotations.get(name, np.zeros(3))), translations.get(name, np.zeros(3)))
            local[j] = basis @ rig.rest_transforms[j]
    return local
