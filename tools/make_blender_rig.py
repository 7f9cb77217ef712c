"""Make the Blender-written studio-rig fixture in tests/fixtures/rig/ (needs Blender as a module).

It stands for "a studio's own rig": the sample template, imported into Blender 5.0.1, its mesh
decimated (collapse, to about 7.4k vertices), its bones renamed ``char_<name>``, skinned anew with
Blender's automatic weights (bone heat), and exported with File > Export > Universal Scene
Description at Blender's defaults (Z up, the rig under /root, rotateXYZ on the Xforms). Its topology,
joint names and skin weights are therefore Blender's, not MakeHuman's.

Blender is not a dependency of usdbody: install it in a virtual environment of its own (bpy 5.0.1
pins numpy 1.26, which usdbody's environment must not get):

    python3.11 -m venv .venv-blender && .venv-blender/bin/pip install bpy==5.0.1
    .venv-blender/bin/python tools/make_blender_rig.py
    .venv-blender/bin/python tools/make_blender_rig.py --ratio 0.22 --out tests/fixtures/rig/char_rig_3k.usdc

With ``--check FILE...`` it instead imports usdbody outputs (variant assets flattened by
export-variant) and prints, per file, the armature's bone names and the mesh's vertex count, which is
how the notes' "Blender imports the variants with char_* bones" was checked.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_assets"
DECIMATE_RATIO = 0.55  # collapse ratio on faces; 13,378 quads -> about 7.4k vertices
PREFIX = "char_"


def _objects(bpy):
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    mesh = next(o for o in bpy.context.scene.objects if o.type == "MESH")
    return arm, mesh


def make_rig(out: Path, ratio: float = DECIMATE_RATIO) -> Path:
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=str(SAMPLE / "template.usda"))
    arm, mesh = _objects(bpy)
    # Drop MakeHuman's skinning: the studio rig has its own.
    for m in list(mesh.modifiers):
        mesh.modifiers.remove(m)
    mesh.vertex_groups.clear()
    world = mesh.matrix_world.copy()
    mesh.parent = None
    mesh.matrix_world = world  # keep it standing where it stood (the importer's Y-up turn is on the parent)
    bpy.context.view_layer.objects.active = mesh
    dec = mesh.modifiers.new("decimate", "DECIMATE")
    dec.decimate_type = "COLLAPSE"
    dec.ratio = ratio
    bpy.ops.object.modifier_apply(modifier=dec.name)
    for b in arm.data.bones:
        b.name = PREFIX + b.name
    bpy.ops.object.select_all(action="DESELECT")
    mesh.select_set(True)
    arm.select_set(True)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.parent_set(type="ARMATURE_AUTO")
    out.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.usd_export(filepath=str(out))
    n_weighted = sum(1 for v in mesh.data.vertices if len(v.groups))
    print(f"{out}: {len(mesh.data.vertices)} vertices ({n_weighted} weighted), {len(arm.data.bones)} bones "
          f"(Blender {bpy.app.version_string})")
    return out


def check(paths) -> None:
    import bpy

    for p in paths:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.wm.usd_import(filepath=str(p))
        arm, mesh = _objects(bpy)
        names = [b.name for b in arm.data.bones]
        groups = [g.name for g in mesh.vertex_groups]
        print(f"{p}: {len(mesh.data.vertices)} vertices, {len(names)} bones "
              f"({sum(n.startswith(PREFIX) for n in names)} named {PREFIX}*), {len(groups)} vertex groups; "
              f"first bones {names[:4]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(REPO / "tests" / "fixtures" / "rig" / "char_rig.usdc"), help="output file")
    ap.add_argument("--ratio", type=float, default=DECIMATE_RATIO,
                    help=f"decimation ratio (default {DECIMATE_RATIO}: 7,359 vertices; 0.22: 2,945 vertices)")
    ap.add_argument("--check", nargs="+", metavar="FILE", help="import these files and report bones and vertices")
    args = ap.parse_args(argv)
    try:
        import bpy  # noqa: F401
    except ImportError:
        sys.exit("this script needs Blender as a Python module: pip install bpy==5.0.1 (in its own venv)")
    if args.check:
        check(args.check)
    else:
        make_rig(Path(args.out), args.ratio)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
