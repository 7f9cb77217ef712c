"""Build the shipped motions, sample_assets/motions/{tpose,walk_procedural}.usda (deterministic).

Usage: python tools/build_motions.py [--source MAKEHUMAN_DIR | --template ASSET] [--out-dir DIR]

The skeleton is the game_engine rig of MakeHuman's default human, built from
sample_assets/makehuman (the same joints and orientations as sample_assets/template.usda), or
taken from --template. Each file is a SkelRoot whose Skeleton (that rig's rest pose) plays one
SkelAnimation, so `usdbody animate` matches joints by name and knows the rest the motion is
measured from:

* tpose.usda: the MPFB2 T-pose (poses/game_engine_fk/t-pose.json), one frame at time 0;
* walk_procedural.usda: usdbody.motion.walk with its default parameters, a procedural loop
  (sinusoidal joint angles, ground-contact pelvis bob, forward travel), not motion capture.

Running it twice writes byte-identical files.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from usdbody.motion import WalkParameters, mpfb_pose, walk  # noqa: E402
from usdbody.usdio.motion_io import bind_motion_stage  # noqa: E402
from usdbody.usdio.stage import save_stage  # noqa: E402

POSE = "poses/game_engine_fk/t-pose.json"


def rig_from_source(source_dir: Path):
    from usdbody.makehuman.source import MakeHumanSource, build_template

    template, _ = build_template(MakeHumanSource(source_dir), rig="game_engine")
    return template.rig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--source", type=Path, default=REPO / "sample_assets" / "makehuman")
    g.add_argument("--template", type=Path, help="take the rig from this asset instead")
    ap.add_argument("--pose", type=Path, default=REPO / "sample_assets" / "makehuman" / POSE)
    ap.add_argument("--out-dir", type=Path, default=REPO / "sample_assets" / "motions")
    args = ap.parse_args(argv)
    if args.template:
        from usdbody.usdio.skel import read_template

        rig = read_template(args.template).rig
        rig_note = f"rig of {args.template.name}"
    else:
        rig = rig_from_source(args.source)
        rig_note = "game_engine rig of MakeHuman's default human (sample_assets/makehuman)"
    args.out_dir.mkdir(parents=True, exist_ok=True)

    pose = json.loads(args.pose.read_text(encoding="utf-8"))
    tpose = mpfb_pose(rig, pose, str(args.pose))
    stage = bind_motion_stage(rig, tpose[None], [0.0], name="TPose", info={
        "motion": "MPFB2 T-pose, one frame", "source": f"MakeHuman/MPFB2 {POSE} (CC0)", "skeleton": rig_note},
        doc="The MPFB2 T-pose of the game_engine rig as a one-frame SkelAnimation (usdbody tools/build_motions.py).")
    print(save_stage(stage, args.out_dir / "tpose.usda"))

    params = WalkParameters()
    m = walk(rig, params)
    info = {"motion": "procedural walk loop (not motion capture)", "generator": "usdbody.motion.walk",
            "skeleton": rig_note, "frames_per_cycle": params.frames}
    info.update({f"parameter_{k}": float(v) for k, v in vars(params).items() if k != "frames"})
    travel = float(m.local[-1, 0, 3, 2] - m.local[0, 0, 3, 2]) * params.frames / (params.frames - 1)
    info["travel_per_cycle_m"] = round(travel, 6)
    stage = bind_motion_stage(rig, m.local, m.times, name="WalkProcedural", info=info, doc=(
        "A procedural walk cycle (usdbody.motion.walk): sinusoidal hip and knee flexion, opposite arm swing, "
        "pelvis yaw, a pelvis bob that keeps the lowest foot joint at its rest height, and forward travel "
        "along +Z. Synthetic, not motion capture. Frame N would repeat frame 0 one cycle further on."))
    print(save_stage(stage, args.out_dir / "walk_procedural.usda"))
    print(f"walk: {params.frames} frames at 24 fps, {travel:.3f} m per cycle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
