"""adopt: a usdbody template from a studio rig (its own topology, joints and weights) and a reference template."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..method.landmarks import LANDMARKS_INFO_KEY, template_landmarks
from ..errors import InputError
from ..types import SEXES, Template, topology_checksum
from .carry import carry_landmarks, carry_regressor, match_joints, refine_regressor
from .register import Registration
from .surface import SurfaceMap, triangulate

MIN_VERTICES = 1000

__all__ = ["Adopted", "adopt"]


@dataclass(frozen=True, eq=False)
class Adopted:
    """An adopted template and the maps between its surface and its reference's.

    template : the rig as a usdbody template (its points, faces, UVs, joints and weights unchanged),
        with a joint regressor and its landmarks (``info["landmarks"]``)
    from_reference : SurfaceMap, reference topology -> the rig's (n_rig rows on reference triangles)
    to_reference : SurfaceMap, the rig's topology -> reference (n_ref rows on rig triangles)
    reference_topology : str, topology checksum of the reference
    matches : dict rig joint name -> reference joint name
    report : dict of numbers for the command's summary
    """

    template: Template
    from_reference: SurfaceMap
    to_reference: SurfaceMap
    reference_topology: str
    matches: dict
    report: dict


def adopt(rig: Template, reference: Template, *, joint_map=None, sex=None, name=None, what="rig",
          reference_name="reference", prior=None, bodies=None) -> Adopted:
    """Adopt ``rig`` (read by usdio in metres, Y up, at rest) as a template, through ``reference``.

    joint_map : {rig joint leaf: reference joint leaf or None} (read_joint_map), or None
    sex : "female", "male" or None (recorded in info)
    prior : usdbody.registration.ShapePrior in the reference's topology, for rigs whose rest shape
        differs from the reference's (adopt.register); None
    bodies : (b, n_ref, 3) example bodies in the reference's topology, or None: matched joints'
        regressor rows are refined on them (carry.refine_regressor)
    """
    if rig.n_vertices < MIN_VERTICES:
        raise InputError(f"{what}: has {rig.n_vertices} vertices; expected a body mesh of {MIN_VERTICES} or more")
    if sex is not None and sex not in SEXES:
        raise InputError(f"sex {sex!r}, expected one of {', '.join(SEXES)}")
    rig_tris = triangulate(rig.face_vertex_counts, rig.face_vertex_indices)
    ref_tris = triangulate(reference.face_vertex_counts, reference.face_vertex_indices)
    reg = Registration().fit(reference, rig.points, rig_tris, what, prior=prior)
    from_ref = SurfaceMap.project(reg.points_, ref_tris, rig.points)
    to_ref = SurfaceMap.project(rig.points, rig_tris, reg.points_)
    lm = template_landmarks(reference, what=reference_name)
    info_lm = dict(lm.info)
    # File names, not paths, so the output does not depend on where the command ran.
    rig_file, ref_file = Path(what).name, Path(reference_name).name
    info_lm["template"] = (f"{rig.n_vertices}-vertex rig {rig_file}, carried from {ref_file} "
                           f"by usdbody adopt-template")
    landmarks = carry_landmarks(lm, to_ref, from_ref, info_lm)
    # Where the reference's rules put its joints on the rig's body: the reference's regressor on the
    # registered reference surface (its bind centres, moved by the registration, without one).
    if reference.joint_regressor is not None:
        ref_joints = reference.joint_regressor(reg.points_)
    else:
        ref_joints = reference.rig.bind_positions * reg.scale_ + reg.translation_
    matches = match_joints(rig.rig.bind_positions, rig.rig.joint_names, ref_joints, reference.rig.joint_names,
                           joint_map)
    regressor = carry_regressor(reference.joint_regressor, matches, to_ref, rig.points, rig.rig.bind_positions)
    if bodies is not None and reference.joint_regressor is not None and len(bodies) and matches:
        regressor = refine_regressor(regressor, matches, from_ref, reference.joint_regressor, bodies)
    names = {rig.rig.joint_names[a]: reference.rig.joint_names[b] for a, b in matches.items()}
    info = dict(rig.info)
    info.update({
        "adopted_from": ref_file,
        "source": rig_file,
        "reference_topology": topology_checksum(reference),
        "joint_matches": names,
        "joints": "regressor",
        LANDMARKS_INFO_KEY: landmarks.to_json(),
    })
    if sex:
        info["sex"] = sex
    template = rig.replace(joint_regressor=regressor, info=info, name=name or rig.name)
    moved = np.linalg.norm(regressor(rig.points) - rig.rig.bind_positions, axis=1)
    report = {
        "vertices": rig.n_vertices, "joints": rig.n_joints, "matched_joints": len(matches),
        "refined_on_bodies": 0 if bodies is None else len(bodies),
        "registration_rounds": reg.rounds_, "registration": reg.method_, "scale": reg.scale_,
        "surface_distance_mm": {"mean": 1e3 * float(reg.distance_.mean()),
                                "max": 1e3 * float(reg.distance_.max())},
        "rest_joint_offset_mm": {"mean": 1e3 * float(moved.mean()), "max": 1e3 * float(moved.max())},
    }
    return Adopted(template, from_ref, to_ref, topology_checksum(reference), names, report)
