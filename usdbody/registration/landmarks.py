"""Named landmarks on the template (found from its geometry) and landmark files given for scans."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError

NAMES = ("head_top", "hand_l", "hand_r", "toe_l", "toe_r", "crotch")


def template_landmarks(template) -> dict:
    """{name: template vertex index} for :data:`NAMES`, from the template's shape and skeleton.

    head_top: the highest vertex; hand_l/_r: the vertex farthest from the body's axis on the side
    of joint ``hand_l``/``hand_r``; toe_l/_r: the most forward vertex below the ankles on each side;
    crotch: the highest vertex between the thighs (within 2 cm of the mid-plane, below the hips).
    """
    p = np.asarray(template.points, dtype=np.float64)
    names = template.rig.joint_names
    joints = template.rig.bind_positions

    def joint(name, default):
        return joints[names.index(name)] if name in names else default

    centre_x = float(np.median(p[:, 0]))
    out = {"head_top": int(np.argmax(p[:, 1]))}
    hand_l = joint("hand_l", p[np.argmax(p[:, 0])])
    side_l = 1.0 if hand_l[0] >= centre_x else -1.0
    out["hand_l"] = int(np.argmax(side_l * (p[:, 0] - centre_x)))
    out["hand_r"] = int(np.argmax(-side_l * (p[:, 0] - centre_x)))
    low = p[:, 1] < p[:, 1].min() + 0.08
    for key, sign in (("toe_l", side_l), ("toe_r", -side_l)):
        cand = np.flatnonzero(low & (sign * (p[:, 0] - centre_x) > 0))
        out[key] = int(cand[np.argmax(p[cand, 2])])
    mid = np.abs(p[:, 0] - centre_x) < 0.02
    hips = joint("pelvis", p.mean(axis=0))[1]
    knees = p[:, 1].min() + 0.25 * np.ptp(p[:, 1])
    cand = np.flatnonzero(mid & (p[:, 1] < hips) & (p[:, 1] > knees))
    # The crotch is the highest point of the gap: among the lowest mid-plane vertices at each depth.
    if cand.size:
        z0 = np.median(p[cand, 2])
        near = cand[np.abs(p[cand, 2] - z0) < 0.03]
        out["crotch"] = int(near[np.argmin(p[near, 1])]) if near.size else int(cand[np.argmin(p[cand, 1])])
    return out


def read_landmark_file(path) -> dict:
    """A JSON landmark file, in each scan file's own coordinates:

    ``{"head_top": [x, y, z], "hand_l": [...], ...}`` for a single scan, or
    ``{"<scan file stem>": {"head_top": [...], ...}, ...}`` for several.
    Returns {scan stem or "": {name: (3,) float64}} (key "" for the single-scan form).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such landmark file") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a JSON landmark file ({exc})") from None
    if not isinstance(data, dict) or not data:
        raise InputError(f"{path}: expected an object of landmark name -> [x, y, z] (or scan name -> that)")
    if all(isinstance(v, dict) for v in data.values()):
        return {str(scan): _landmark_set(path, f"scan {scan!r}", v) for scan, v in data.items()}
    return {"": _landmark_set(path, "", data)}


def _landmark_set(path, what, data) -> dict:
    where = f"{path}" + (f" ({what})" if what else "")
    out = {}
    for name, value in data.items():
        if name not in NAMES:
            raise InputError(f"{where}: unknown landmark {name!r}; known: {', '.join(NAMES)}")
        v = np.asarray(value, dtype=np.float64) if isinstance(value, (list, tuple)) else np.zeros(0)
        if v.shape != (3,) or not np.isfinite(v).all():
            raise InputError(f"{where}: landmark {name!r} is {value!r}, expected three finite numbers")
        out[name] = v
    if len(out) < 3:
        raise InputError(f"{where}: has {len(out)} landmarks; at least 3 are needed to place a scan")
    return out


def landmark_pairs(template, given: dict) -> tuple:
    """(template vertex indices (L,), scan points (L, 3)) for the given landmarks."""
    idx = template_landmarks(template)
    names = [n for n in NAMES if n in given and n in idx]
    return np.array([idx[n] for n in names], dtype=np.int64), np.stack([given[n] for n in names])
