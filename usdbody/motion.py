"""Skeletal motions in numpy: BVH files, MPFB2 poses, a procedural walk, and retargeting to a rig.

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

Euler conventions: BVH rotation channels compose in the order listed (``Zrotation Xrotation
Yrotation`` is ``Rz Rx Ry`` for column vectors, the Y rotation applied first); MPFB2 pose files set
Blender pose bones' ``rotation_euler`` in mode ``XYZ`` (``Rz Ry Rx``, X first) in each bone's own
rest frame (+Y along the bone), and Blender's pose is ``rest_local @ basis`` (column vectors), i.e.
``basis_row @ rest_local_row`` here.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .errors import InputError, ParameterError
from .limits import check_finite32
from .method.skinning import forward_kinematics
from .types import Rig, joint_identifier

# --- rotations -----------------------------------------------------------------


def axis_rotation(axis: str, angle) -> np.ndarray:
    """Row-vector rotations about a principal axis, right-handed: ``v @ R`` turns ``v`` by ``angle``.

    angle : (...) radians. Returns (..., 3, 3).
    """
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis.lower()]
    k = 3 - i - j
    out[..., k, k] = 1.0
    out[..., i, i], out[..., i, j], out[..., j, i], out[..., j, j] = c, s, -s, c
    return out


def euler_rotation(angles, order: str) -> np.ndarray:
    """Row-vector matrix of an Euler rotation whose column-vector matrix is ``R_o0 R_o1 R_o2``.

    angles : (..., 3) radians, one per letter of ``order`` (e.g. ``"ZXY"``, BVH channel order).
    The last letter's rotation is applied first. Returns (..., 3, 3).
    """
    angles = np.asarray(angles, dtype=np.float64)
    m = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    # (R0 R1 R2)^T = R2^T R1^T R0^T, and a row-vector matrix is the transpose of a column one.
    for k in range(len(order)):
        m = axis_rotation(order[k], angles[..., k]) @ m
    return m


def blender_euler_xyz(angles) -> np.ndarray:
    """Blender's ``Euler(angles, 'XYZ').to_matrix()`` as a row-vector matrix. angles : (..., 3)."""
    a = np.asarray(angles, dtype=np.float64)
    return euler_rotation(a[..., ::-1], "ZYX")


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> the nearest proper rotations (polar factor), removing scale and round-off."""
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    flip = np.linalg.det(r) < 0
    if np.any(flip):
        u = u.copy()
        u[flip, :, -1] *= -1
        r = u @ vt
    return r


def compose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """rotation (..., 3, 3), translation (..., 3) -> (..., 4, 4) row-vector matrices."""
    rotation = np.asarray(rotation, dtype=np.float64)
    out = np.zeros(rotation.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotation
    out[..., 3, :3] = translation
    out[..., 3, 3] = 1.0
    return out


# --- motions -------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Motion:
    """A clip of joint-local matrices on the motion's own skeleton.

    names : tuple of str, (n,)  joint names (leaf names; unique)
    parents : (n,) int64, -1 for roots; parents precede children
    local : (n_frames, n, 4, 4) float64  parent-local matrices, metres, +Y up
    times : (n_frames,) float64  time codes
    time_codes_per_second : float
    rest_local : (n, 4, 4) float64 or None  the pose the movement is measured from (None: unknown)
    """

    names: tuple
    parents: np.ndarray
    local: np.ndarray
    times: np.ndarray
    time_codes_per_second: float = 24.0
    rest_local: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "parents", np.asarray(self.parents, dtype=np.int64))
        object.__setattr__(self, "local", np.asarray(self.local, dtype=np.float64))
        object.__setattr__(self, "times", np.asarray(self.times, dtype=np.float64))
        n = len(self.names)
        if self.local.ndim != 4 or self.local.shape[1:] != (n, 4, 4) or len(self.times) != len(self.local):
            raise ParameterError(f"motion: local transforms {self.local.shape} do not fit {n} joints and "
                                 f"{len(self.times)} times")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise ParameterError(f"motion: repeated joint names {dup[:5]}")
        if self.rest_local is not None:
            object.__setattr__(self, "rest_local", np.asarray(self.rest_local, dtype=np.float64))

    @property
    def n_frames(self) -> int:
        return len(self.times)


@dataclass(frozen=True, eq=False)
class Retargeted:
    """A motion on a target rig.

    local : (n_frames, n_joints, 4, 4) float64  the rig's parent-local matrices
    times : (n_frames,) float64  time codes at ``time_codes_per_second``
    matched : tuple of str  target joint names driven by a source joint
    root_scale : float  factor applied to root-motion offsets
    """

    local: np.ndarray
    times: np.ndarray
    time_codes_per_second: float
    matched: tuple
    root_scale: float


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


# --- procedural walk -----------------------------------------------------------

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


# --- BVH -----------------------------------------------------------------------

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
Z_UP_TO_Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


def _tokens(text: str):
    """(token, line number) pairs."""
    for lineno, line in enumerate(text.splitlines(), 1):
        for tok in line.split():
            yield tok, lineno


MAX_BVH_DEPTH = 256  # nesting of JOINT blocks read (each is one level of recursion)


def parse_bvh(text: str, where: str = "BVH", scale: float = 0.01, up: str = "y") -> Motion:
    """A Biovision hierarchy file as a Motion.

    scale : metres per BVH unit (0.01 for centimetres). up : ``"y"`` or ``"z"`` (the file's up axis).
    Position channels give the joint's local position (replacing its OFFSET, as Blender reads
    them); the rest pose is every rotation zero with the root at its first-frame position, so
    root motion is measured from where the clip starts. Times are frame indices; the frame rate is
    ``1 / Frame Time``.
    """
    if not np.isfinite(scale) or scale <= 0:
        raise ParameterError(f"{where}: BVH scale must be positive, got {scale}")
    if up not in ("y", "z"):
        raise ParameterError(f"{where}: up axis must be 'y' or 'z', got {up!r}")
    toks = list(_tokens(text))
    pos = 0

    def take(expect=None, what=None):
        nonlocal pos
        if pos >= len(toks):
            wanted = repr(expect) if expect else what
            raise InputError(f"{where}: unexpected end of file" + (f" (expected {wanted})" if wanted else ""))
        tok, line = toks[pos]
        pos += 1
        if expect is not None and tok != expect:
            raise InputError(f"{where}: line {line}: expected {expect!r}, got {tok!r}")
        return tok, line

    def number(what):
        tok, line = take(what=f"a number for {what}")
        try:
            v = float(tok)
        except ValueError:
            raise InputError(f"{where}: line {line}: expected a number for {what}, got {tok!r}") from None
        if not np.isfinite(v):
            raise InputError(f"{where}: line {line}: {what} is not finite ({tok})")
        return v

    names, parents, offsets, channels = [], [], [], []

    def joint_body(name, parent, line, depth=1):
        if depth > MAX_BVH_DEPTH:
            raise InputError(f"{where}: line {line}: joints nest more than {MAX_BVH_DEPTH} deep; expected a "
                             f"skeleton (a human rig nests 10 to 30 joints deep)")
        take("{")
        me = len(names)
        names.append(name)
        parents.append(parent)
        take("OFFSET")
        offsets.append([number(f"{name} OFFSET") for _ in range(3)])
        tok, ln = take("CHANNELS")
        try:
            k = int(take()[0])
        except ValueError:
            raise InputError(f"{where}: line {ln}: CHANNELS needs a count") from None
        chans = [take()[0] for _ in range(k)]
        bad = [c for c in chans if c not in _CHANNELS]
        if bad or len(set(chans)) != len(chans):
            raise InputError(f"{where}: line {ln}: bad channels for {name}: {' '.join(chans)}")
        channels.append(chans)
        while True:
            tok, ln = take()
            if tok == "}":
                return
            if tok == "JOINT":
                child, cl = take()
                joint_body(child, me, cl, depth + 1)
            elif tok == "End":
                take("Site")
                take("{")
                take("OFFSET")
                for _ in range(3):
                    number(f"{name} End Site OFFSET")
                take("}")
            else:
                raise InputError(f"{where}: line {ln}: expected JOINT, End Site or '}}' in {name}, got {tok!r}")

    take("HIERARCHY")
    while pos < len(toks) and toks[pos][0] == "ROOT":
        take()
        name, line = take()
        joint_body(name, -1, line)
    if not names:
        raise InputError(f"{where}: no ROOT joint in the HIERARCHY")
    take("MOTION")
    take("Frames:")
    n_frames = number("Frames")
    if n_frames < 1 or n_frames != int(n_frames):
        raise InputError(f"{where}: Frames must be a positive integer, got {n_frames:g}")
    n_frames = int(n_frames)
    take("Frame")
    take("Time:")
    frame_time = number("Frame Time")
    if frame_time <= 0:
        raise InputError(f"{where}: Frame Time must be positive, got {frame_time:g}")
    n_values = sum(len(c) for c in channels)
    rest = [t for t, _ in toks[pos:]]
    if len(rest) != n_frames * n_values:
        raise InputError(f"{where}: MOTION has {len(rest)} values, expected {n_frames} frames x {n_values} channels")
    try:
        values = np.array(rest, dtype=np.float64).reshape(n_frames, n_values)
    except ValueError:
        raise InputError(f"{where}: MOTION values are not all numbers") from None
    if not np.isfinite(values).all():
        raise InputError(f"{where}: MOTION values are not all finite")
    if len(set(names)) != len(names):
        dup = sorted({x for x in names if names.count(x) > 1})
        raise InputError(f"{where}: repeated joint names {dup[:5]}")

    n = len(names)
    with np.errstate(over="ignore"):  # check_finite32 reports an overflow in words
        offsets = check_finite32(np.array(offsets) * scale, f"{where}: OFFSET values times the BVH scale {scale:g}")
        check_finite32(values[:, [i for i, c in enumerate(c for ch in channels for c in ch) if c.endswith("position")]]
                       * scale, f"{where}: position channels times the BVH scale {scale:g}")
    local = np.zeros((n_frames, n, 4, 4))
    rest_local = np.zeros((n, 4, 4))
    col = 0
    for j, chans in enumerate(channels):
        v = values[:, col:col + len(chans)]
        col += len(chans)
        rot_order = "".join(c[0] for c in chans if c.endswith("rotation"))
        rot_vals = np.radians(np.stack([v[:, i] for i, c in enumerate(chans) if c.endswith("rotation")], -1)) \
            if rot_order else np.zeros((n_frames, 0))
        r = euler_rotation(rot_vals, rot_order) if rot_order else np.broadcast_to(np.eye(3), (n_frames, 3, 3))
        t = np.broadcast_to(offsets[j], (n_frames, 3)).copy()
        for i, c in enumerate(chans):
            if c.endswith("position"):
                t[:, "XYZ".index(c[0])] = v[:, i] * scale
        local[:, j] = compose(r, t)
        rest_local[j] = compose(np.eye(3), t[0] if parents[j] < 0 else offsets[j])
    if up == "z":
        c = Z_UP_TO_Y_UP
        local = np.linalg.inv(c) @ local @ c
        rest_local = np.linalg.inv(c) @ rest_local @ c
    return Motion(names, parents, local, np.arange(n_frames, dtype=np.float64), 1.0 / frame_time, rest_local)


def read_bvh(path, scale: float = 0.01, up: str = "y") -> Motion:
    """:func:`parse_bvh` of a file; InputError naming the file when it is missing or malformed."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot be read as text ({exc.__class__.__name__})") from None
    return parse_bvh(text, str(path), scale, up)


def looks_like_bvh(path) -> bool:
    """True for a ``.bvh`` suffix or a file starting with ``HIERARCHY``."""
    from pathlib import Path

    path = Path(path)
    if path.suffix.lower() == ".bvh":
        return True
    try:
        with open(path, "rb") as f:
            return re.match(rb"\s*HIERARCHY\b", f.read(64)) is not None
    except OSError:
        return False
