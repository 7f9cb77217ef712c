"""Blender as a second client: import usdbody's USD and glTF outputs and compare with UsdSkel.

Run with a Python that has Blender as a module (pip install bpy==5.0.1, in its own venv), giving the
Python of a usdbody install for the USD side:

    /path/to/bpy-venv/bin/python tools/blender_gltf_check.py --usdbody-python .venv/bin/python \\
        ANIMATED.usdc --variant tall --out-dir /tmp/blender_check

It runs `usdbody export-variant` and `usdbody export-gltf --animation` on ANIMATED for the variant,
imports the flat USD with Blender's USD importer and the .glb with its glTF importer, and prints the
largest distance of Blender's vertices from the file's points (rest), and of Blender's skinned glTF
mesh from UsdSkel's skinned points at the first, middle and last frame. Nothing in the repository
is written; the tests do not need Blender.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

USD_SIDE = r"""
import sys, numpy as np
from pxr import Usd
import usdbody
from usdbody.usdio import skel as skel_io
from usdbody.usdio.animation import usd_skinned_points
flat, out = sys.argv[1], sys.argv[2]
stage = Usd.Stage.Open(flat)
root = skel_io.find_skel_root(stage)
mesh = skel_io._skinned_mesh(root, flat).GetPrim().GetPath()
rest = np.array(stage.GetPrimAtPath(mesh).GetAttribute("points").Get(), dtype=np.float64)
skel = [p for p in Usd.PrimRange(root) if p.GetTypeName() == "Skeleton"][0]
anim = stage.GetPrimAtPath(skel.GetRelationship("skel:animationSource").GetForwardedTargets()[0])
times = sorted(anim.GetAttribute("translations").GetTimeSamples())
frames = [times[0], times[len(times) // 2], times[-1]]
posed = np.array([usd_skinned_points(stage, mesh, Usd.TimeCode(t)) for t in frames])
np.savez(out, rest=rest, posed=posed, frames=np.array(frames), tcps=stage.GetTimeCodesPerSecond())
"""


def _yup(obj, mesh) -> np.ndarray:
    """World-space vertices of ``mesh`` (owned by ``obj``), Blender Z-up -> Y-up."""
    co = np.array([v.co[:] for v in mesh.vertices], dtype=np.float64)
    m = np.array(obj.matrix_world)
    w = co @ m[:3, :3].T + m[:3, 3]
    return np.stack([w[:, 0], w[:, 2], -w[:, 1]], 1)


def _nearest(a: np.ndarray, b: np.ndarray) -> tuple:
    """For each row of a: (distance, index) of the nearest row of b (chunked brute force, no scipy)."""
    idx = np.empty(len(a), dtype=np.int64)
    dist = np.empty(len(a))
    for s in range(0, len(a), 512):
        d = ((a[s:s + 512, None, :] - b[None]) ** 2).sum(-1)
        idx[s:s + 512] = d.argmin(1)
        dist[s:s + 512] = np.sqrt(d.min(1))
    return dist, idx


def main() -> int:
    import bpy

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("asset")
    ap.add_argument("--variant", required=True)
    ap.add_argument("--usdbody-python", required=True)
    ap.add_argument("--out-dir", required=True)
    args = ap.parse_args()
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    flat, glb, ref = out / "flat.usdc", out / "variant.glb", out / "ref.npz"
    usdbody = [args.usdbody_python, "-m", "usdbody"]
    subprocess.run(usdbody + ["export-variant", args.asset, "--variant", args.variant, "--out", str(flat)], check=True)
    subprocess.run(usdbody + ["export-gltf", args.asset, "--variant", args.variant, "--animation", "--out", str(glb)],
                   check=True)
    subprocess.run([args.usdbody_python, "-c", USD_SIDE, str(flat), str(ref)], check=True)
    r = np.load(ref)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=str(flat))
    obj = next(o for o in bpy.data.objects if o.type == "MESH")
    p = _yup(obj, obj.data)
    print(f"USD import: {len(p)} vertices, max |Blender - file| = {np.abs(p - r['rest']).max():.2e} m; "
          f"modifiers {[m.type for m in obj.modifiers]}")

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(glb))
    obj = next(o for o in bpy.data.objects if o.type == "MESH")
    rest = _yup(obj, obj.data)
    dist, idx = _nearest(rest, r["rest"])
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    print(f"glTF import: {len(rest)} vertices covering {len(np.unique(idx))} of {len(r['rest'])}, max distance "
          f"{dist.max():.2e} m; {len(arm.data.bones)} bones; shape keys "
          f"{[k.name for k in obj.data.shape_keys.key_blocks][1:] if obj.data.shape_keys else []}")
    bpy.context.scene.render.fps = int(r["tcps"])
    for t, usd in zip(r["frames"], r["posed"]):
        bpy.context.scene.frame_set(int(round(t)))
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mesh = ev.to_mesh()
        posed = _yup(ev, mesh)
        ev.to_mesh_clear()
        print(f"  frame {t:g}: max |Blender glTF skinning - UsdSkel| = {np.abs(posed - usd[idx]).max():.2e} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
