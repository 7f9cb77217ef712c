"""Make tests/fixtures/blender/sliders.npz: what Blender does with modify's SD sliders (needs bpy).

Blender is not a dependency of usdbody; install it in a virtual environment of its own and point
this script at usdbody's CLI (see tools/make_blender_fixtures.py):

    python3.11 -m venv .venv-blender && .venv-blender/bin/pip install bpy==5.0.1
    .venv-blender/bin/python tools/make_blender_slider_fixture.py --usdbody .venv/bin/usdbody

It fits the sample women's paper model (--method linear) with its calibration (as tests/conftest.py does), rigs
female_007, runs `usdbody modify` with one variant, and imports the result into an empty Blender
scene (File > Import > Universal Scene Description, defaults). It records the mesh's shape keys
(names in order, slider_min, slider_max), and for fat_percent_plus_1sd: the key's offsets from
the Basis, and the evaluated mesh's change when its slider goes from 0 to 1, both in world space
(Blender's Z up). tests/test_blender_sliders.py compares them with usdbody's own +1 SD change.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_assets"
BODY = "female_007"
SLIDER = "fat_percent_plus_1sd"


def make_asset(usdbody: str, work: Path) -> Path:
    model, shapes = work / "female_model.usdc", work / f"{BODY}_shapes.usda"

    def run(*argv):
        print("+ usdbody", *argv, flush=True)
        subprocess.run([usdbody, *map(str, argv)], check=True)

    run("fit", "--template", SAMPLE / "template.usda", "--examples", SAMPLE / "examples_female.usdc",
        "--calibrate", "--method", "linear", "--out", model)
    run("modify", model, SAMPLE / "examples_female.usdc", "--body", BODY, "--variant", "heavy:fat_percent=30",
        "--template", SAMPLE / "template.usda", "--out", shapes)
    return shapes


def world_points(obj, depsgraph) -> np.ndarray:
    ev = obj.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    try:
        co = np.empty(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", co)
        m = np.array(ev.matrix_world)
        return co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    finally:
        ev.to_mesh_clear()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--usdbody", default="usdbody", help="usdbody's console script (in its own environment)")
    ap.add_argument("--out", default=str(REPO / "tests" / "fixtures" / "blender" / "sliders.npz"))
    args = ap.parse_args(argv)
    try:
        import bpy
    except ImportError:
        sys.exit("this script needs Blender as a Python module: pip install bpy==5.0.1 (in its own venv)")
    with tempfile.TemporaryDirectory() as tmp:
        shapes = make_asset(args.usdbody, Path(tmp))
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.wm.usd_import(filepath=str(shapes))
    obj = next(o for o in bpy.context.scene.objects if o.type == "MESH")
    keys = obj.data.shape_keys.key_blocks
    basis = keys[0]
    n = len(obj.data.vertices)
    co = np.empty(n * 3)
    ref = np.empty(n * 3)
    keys[SLIDER].data.foreach_get("co", co)
    basis.data.foreach_get("co", ref)
    m = np.array(obj.matrix_world)
    key_offsets = (co - ref).reshape(-1, 3) @ m[:3, :3].T
    depsgraph = bpy.context.evaluated_depsgraph_get()
    keys[SLIDER].value = 0.0
    depsgraph.update()
    at0 = world_points(obj, depsgraph)
    keys[SLIDER].value = 1.0
    depsgraph.update()
    at1 = world_points(obj, depsgraph)
    info = {"blender": bpy.app.version_string, "body": BODY, "slider": SLIDER,
            "shape_keys": [{"name": k.name, "slider_min": k.slider_min, "slider_max": k.slider_max}
                           for k in keys]}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, info=np.array(json.dumps(info)), key_offsets=key_offsets.astype(np.float32),
                        evaluated_delta=(at1 - at0).astype(np.float32))
    print(f"{out}: {out.stat().st_size / 1e3:.0f} kB; {len(keys)} shape keys: {[k.name for k in keys]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
