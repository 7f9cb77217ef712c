"""Skeletal motions in numpy: BVH files, MPFB2 poses, a procedural walk, and retargeting to a rig.

Conventions are those of :mod:`usdbody.types` (metres, +Y up, row-vector 4x4 matrices,
``world[j] = local[j] @ world[parent[j]]``). A :class:`Motion` (:mod:`.clip`) is a clip of
parent-local joint matrices on its own skeleton, with the *rest* pose its movement is measured
from. :mod:`.bvh` reads motion capture, :mod:`.walk` makes a procedural cycle, :mod:`.retarget`
moves a clip to a rig (and reads MPFB2 poses), :mod:`.rotations` holds the Euler conventions.
"""

from .bvh import MAX_BVH_DEPTH, Z_UP_TO_Y_UP, looks_like_bvh, parse_bvh, read_bvh
from .clip import Motion, Retargeted
from .retarget import apply_world_deltas, hip_height, match_joints, mpfb_pose, retarget
from .rotations import axis_rotation, blender_euler_xyz, compose, euler_rotation, nearest_rotation
from .walk import FOOT_JOINTS, WALK_JOINTS, WalkParameters, walk

__all__ = [
    "FOOT_JOINTS", "MAX_BVH_DEPTH", "WALK_JOINTS", "Z_UP_TO_Y_UP", "Motion", "Retargeted", "WalkParameters",
    "apply_world_deltas", "axis_rotation", "blender_euler_xyz", "compose", "euler_rotation", "hip_height",
    "looks_like_bvh", "match_joints", "mpfb_pose", "nearest_rotation", "parse_bvh", "read_bvh", "retarget", "walk",
]
