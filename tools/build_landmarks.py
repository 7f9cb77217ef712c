"""Derive usdbody/data/landmarks.json from the MakeHuman HM08 assets (developer tool, run once).

Usage: python tools/build_landmarks.py [MAKEHUMAN_ROOT] [OUT_JSON]

Anatomical anchor vertices (navel, crotch, nipples, neck points) were picked by eye on the
front and back midline of the HM08 body and are listed below with what they mark. Vertex bands
that locate the centre of a limb or of the torso at some level are derived here, on MakeHuman's
young average woman, from the game_engine rig's joint placements and skin weights. Regions are
the vertices whose largest skin weight belongs to a given set of bones.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from usdbody.method.landmarks import GirthLandmark, Landmarks
from usdbody.makehuman.source import MakeHumanSource, Macros, evaluate_placements  # noqa: E402

N_BODY = 13380
RIG = "game_engine"
# Midline anchors on the HM08 body (the same vertex on every MakeHuman body and registered scan).
NAVEL = [4115, 4120, 4121, 4116, 4111]  # the navel's midline rim and floor
CROTCH = [4372, 4374, 4376, 4267]  # midline of the crotch, front to back (perineum)
NIPPLES = [8454, 1782]  # left, right bust points (mirror pair)
NECK_BASE = [815, 858]  # jugular notch (front), cervicale (back)
NECK_TOP = [783, 5266]  # under the chin (front), base of the skull (back)
ARM_BONES = ("upperarm", "lowerarm", "hand", "thumb", "index", "middle", "ring", "pinky")


def dominant_bones(source: MakeHumanSource) -> np.ndarray:
    """(N_BODY,) str: the bone with the largest skin weight on each body vertex."""
    w = source.weights(RIG)
    names = sorted(w)
    best = np.zeros(N_BODY)
    dom = np.array([""] * N_BODY, dtype=object)
    for name in names:
        idx, wt = w[name]
        keep = idx < N_BODY
        idx, wt = idx[keep], wt[keep]
        better = wt > best[idx]
        best[idx[better]] = wt[better]
        dom[idx[better]] = name
    return dom


def band(points, mask, centre, axis, half=0.008, radius=0.3):
    """Four vertices around a part at one level: of the ``mask`` vertices within ``half`` of the
    plane through ``centre`` normal to ``axis`` (and within ``radius`` of ``centre``), the extremes
    in both directions of two perpendicular in-plane axes, so their mean lies inside the part.
    points (n, 3), mask (n,) bool, centre/axis (3,). Returns a list of 4 vertex indices."""
    axis = axis / np.linalg.norm(axis)
    d = points - centre
    along = d @ axis
    near = mask & (np.abs(along) < half) & (np.linalg.norm(d - along[:, None] * axis, axis=1) < radius)
    idx = np.nonzero(near)[0]
    if idx.size < 4:
        raise SystemExit(f"band at {centre.round(3).tolist()} holds only {idx.size} vertices")
    u = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    pu, pv = d[idx] @ u, d[idx] @ v
    return sorted({int(idx[np.argmax(pu)]), int(idx[np.argmin(pu)]), int(idx[np.argmax(pv)]), int(idx[np.argmin(pv)])})


def main(root: str, out: str) -> None:
    src = MakeHumanSource(root)
    full = src.body_points(Macros(gender=0.0))
    pts = full[:N_BODY]
    spec = src.rig_spec(RIG)
    heads, tails = evaluate_placements(spec, full, src.vertex_groups())
    joint = {n: heads[i] for i, n in enumerate(spec.bone_names)}
    tail = {n: tails[i] for i, n in enumerate(spec.bone_names)}
    dom = dominant_bones(src)
    is_arm = np.array([d.startswith(ARM_BONES) for d in dom])
    left_arm = is_arm & np.array([d.endswith("_l") for d in dom])
    trunk_legs = ~is_arm
    up = np.array([0.0, 1.0, 0.0])
    x = pts[:, 0]

    def lateral_pair(level, mask):
        """The leftmost and rightmost torso vertices within 5 mm of a level."""
        idx = np.nonzero(mask & (np.abs(pts[:, 1] - level) < 0.005) & (np.abs(x) < 0.25))[0]
        return [int(idx[np.argmax(x[idx])]), int(idx[np.argmin(x[idx])])]

    torso = trunk_legs & np.isin(dom, ["pelvis", "spine_01", "spine_02", "spine_03"])
    iliac = lateral_pair(joint["spine_01"][1], torso)
    lowest_rib = lateral_pair(joint["spine_03"][1], torso)
    navel_y = pts[NAVEL, 1].mean()
    torso_c = np.array([0.0, 0.0, 0.0])
    waist_band = band(pts, torso, torso_c + up * (navel_y + 0.06), up)
    navel_band = band(pts, torso, torso_c + up * navel_y, up)
    hip_band = band(pts, trunk_legs & (np.abs(x) < 0.25), torso_c + up * joint["thigh_l"][1], up)
    bust_y = pts[NIPPLES, 1].mean()
    chest_band = band(pts, torso, torso_c + up * bust_y, up)

    leg_l = trunk_legs & np.isin(dom, ["thigh_l", "calf_l"])
    hip_j, knee_j, ankle_j = joint["thigh_l"], joint["calf_l"], joint["foot_l"]
    knee_band = band(pts, leg_l, knee_j, up, radius=0.1)
    ankle_band = band(pts, leg_l, ankle_j + up * 0.04, up, radius=0.08)
    thigh_band = band(pts, leg_l, hip_j + 0.4 * (knee_j - hip_j), up, radius=0.12)

    sh, el = joint["upperarm_l"], tail["upperarm_l"]
    axis = el - sh
    upper_l = left_arm & (dom == "upperarm_l")
    arm_top = band(pts, upper_l, sh + 0.3 * axis, axis, radius=0.08)
    arm_low = band(pts, upper_l, sh + 0.8 * axis, axis, radius=0.08)
    arm_mid = band(pts, upper_l, sh + 0.5 * axis, axis, radius=0.08)
    near_sh = np.nonzero(np.linalg.norm(pts - sh, axis=1) < 0.06)[0]
    acromion = [int(near_sh[np.argmax(pts[near_sh] @ (up - 0.3 * axis / np.linalg.norm(axis)))])]
    near_el = np.nonzero(np.linalg.norm(pts - el, axis=1) < 0.05)[0]
    fore = tail["lowerarm_l"] - el
    point = axis / np.linalg.norm(axis) - fore / np.linalg.norm(fore)
    olecranon = [int(near_el[np.argmax(pts[near_el] @ point)])]

    def g(name, description, region, frm, to, fr=(0.0, 0.0), samples=1, pick="max", normal=((), ()), seed=()):
        return GirthLandmark(name, description, region, frm, to, fr, samples, pick, normal[0], normal[1], seed)

    girths = [
        g("neck", "Neck girth perpendicular to the neck's axis (from the base of the neck: jugular "
          "notch and cervicale, to its top: under the chin and the base of the skull): the narrowest "
          "such girth over the middle half of the neck, which is where the tape sits just below the "
          "larynx; the loop around the axis.",
          "trunk_legs", NECK_BASE, NECK_TOP, (0.25, 0.75), 11, "min", normal=(NECK_BASE, NECK_TOP)),
        g("waist", "Natural waist: the narrowest horizontal torso girth between the iliac crest "
          "(lateral torso at the pelvis/spine_01 joint) and the lowest rib (lateral torso at the "
          "spine_02/spine_03 joint), sampled every ~1 cm; arms excluded.",
          "trunk_legs", iliac, lowest_rib, (0.0, 1.0), 14, "min", seed=waist_band),
        g("abdomen", "Abdominal girth: horizontal, at the level of the navel; arms excluded.",
          "trunk_legs", NAVEL, NAVEL, seed=navel_band),
        g("hip", "Hip girth: the largest horizontal girth around the buttocks, between just above "
          "the crotch and 60 % of the way up to the navel; arms and hands excluded.",
          "trunk_legs", CROTCH, NAVEL, (0.05, 0.6), 12, "max", seed=hip_band),
        g("chest", "Chest/bust girth: the largest horizontal torso girth from the level of the bust "
          "points (nipples) down to a third of the way to the lowest rib, sampled every ~1 cm; arms "
          "excluded, and levels where the plane runs into an armpit are skipped (the tape passes "
          "under the armpits).", "trunk_legs", NIPPLES, lowest_rib, (0.0, 1.0 / 3.0), 5, "max",
          seed=chest_band),
        g("thigh", "Left upper-thigh girth: the largest horizontal girth of the left thigh just "
          "below the crotch, 10-25 % of the way from the crotch to the knee (above 10 % the plane "
          "can still pass through the crotch of heavy bodies and take both legs).",
          "trunk_legs", CROTCH, knee_band, (0.1, 0.25), 4, "max", seed=thigh_band),
        g("upper_arm", "Left upper-arm girth midway between the acromion and the olecranon, "
          "perpendicular to the upper arm's axis (centres of arm bands at 30 % and 80 % of the "
          "humerus).", "left_arm", acromion, olecranon, (0.5, 0.5), normal=(arm_top, arm_low),
          seed=arm_mid),
        g("calf", "Left calf girth: the largest horizontal girth between 20 % and 55 % of the way "
          "from the knee to just above the ankle (band centres), where the calf muscle bulges; "
          "starting lower than the knee keeps thin, bulgeless legs from reporting the knee.",
          "trunk_legs", knee_band, ankle_band, (0.2, 0.55), 8, "max"),
    ]
    lm = Landmarks(
        N_BODY,
        {"trunk_legs": np.nonzero(trunk_legs)[0], "left_arm": np.nonzero(left_arm)[0]},
        {x.name: x for x in girths},
        {
            "template": "MakeHuman HM08 body (base.obj vertices 0..13379), dress pose of base.obj",
            "source": "tools/build_landmarks.py on MakeHuman's young average woman, game_engine rig "
            "weights (CC0 MakeHuman assets, credit the MakeHuman community)",
            "regions": "trunk_legs: vertices not weighted mostly to an arm, hand or finger bone; "
            "left_arm: vertices weighted mostly to the left arm, hand and fingers.",
            "up_axis": "+Y",
        },
    )
    Path(out).write_text(lm.to_json() + "\n")
    print(f"wrote {out}: acromion {acromion}, olecranon {olecranon}, iliac {iliac}, lowest rib {lowest_rib}")


if __name__ == "__main__":
    args = sys.argv[1:]
    main(args[0] if args else str(REPO / "sample_assets" / "makehuman"), args[1] if len(args) > 1 else str(REPO / "usdbody/data/landmarks.json"))
