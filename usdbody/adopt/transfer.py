"""transfer: correspondence sets moved between a reference's topology and an adopted template's."""

from __future__ import annotations

import numpy as np

from ..errors import InputError, TopologyError
from ..types import BodySet, Template, topology_checksum

__all__ = ["transfer_set"]


def _same_faces(counts, indices, template: Template) -> bool:
    return (np.array_equal(np.asarray(counts), template.face_vertex_counts)
            and np.array_equal(np.asarray(indices), template.face_vertex_indices))


def transfer_set(bodies: BodySet, counts, indices, joint_names, target: Template, maps, reference=None,
                 what: str = "set"):
    """Move ``bodies`` onto the other side of ``maps``.

    target : the adopted template (``maps`` read from it); reference : the reference template
    (needed for a set in the reference's topology, to check it is that topology, and for a set going
    back onto it, for its faces). joint_names : the set's reference joint names (leaf), or ().
    Returns (BodySet, template whose faces the new set has, its joint names, "onto <...>").
    """
    n = bodies.points.shape[1]
    matches = dict(dict(target.info).get("joint_matches") or {})  # rig joint -> reference joint
    if n == target.n_vertices and _same_faces(counts, indices, target):
        if reference is None or topology_checksum(reference) != maps.reference_topology:
            raise InputError(f"{what}: is in the adopted template's topology; moving it back needs its reference "
                             f"template (--reference; the one adopt-template used)")
        points = maps.to_reference(bodies.points)
        faces_of, pairs, direction = reference, {v: k for k, v in matches.items()}, "onto the reference's topology"
        order = list(reference.rig.joint_names)
    else:
        if reference is None or n != reference.n_vertices or not _same_faces(counts, indices, reference):
            raise TopologyError(
                f"{what}: has {n} vertices and faces of neither {target.name!r} ({target.n_vertices} vertices) "
                f"nor its reference ({maps.from_reference.source_vertices} vertices)")
        if topology_checksum(reference) != maps.reference_topology:
            raise InputError(f"{what}: {target.name!r} was adopted through another reference template than "
                             f"{reference.name!r}; pass that one with --reference")
        points = maps.from_reference(bodies.points)
        faces_of, pairs, direction = target, matches, f"onto {target.name}'s topology"
        order = list(target.rig.joint_names)
    joints, names = None, ()
    if bodies.reference_joints is not None and joint_names:
        src = {nm: i for i, nm in enumerate(joint_names)}
        keep = [(nm, src[pairs[nm]]) for nm in order if pairs.get(nm) in src]
        if keep:
            names = tuple(nm for nm, _ in keep)
            joints = bodies.reference_joints[:, [i for _, i in keep]]
    moved = BodySet(bodies.names, bodies.sexes, points, bodies.provenance, joints)
    return moved, faces_of, names, direction
