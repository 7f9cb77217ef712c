"""Make the Blender-written test fixtures in tests/fixtures/blender/ (needs Blender as a module).

Blender is not a dependency of usdbody: install it in a virtual environment of its own (bpy 5.0.1
pins numpy 1.26, which usdbody's environment must not get) and point this script at usdbody's CLI:

    python3.11 -m venv .venv-blender && .venv-blender/bin/pip install bpy==5.0.1
    .venv-blender/bin/python tools/make_blender_fixtures.py --usdbody .venv/bin/usdbody

It imports two usdbody assets into an empty Blender scene, each on its own, and exports each three
ways with File > Export > Universal Scene Description:

- ``<name>_default.usdc``: Blender's defaults (Z-up stage, rig under /root, rotateXYZ on the Xforms);
- ``<name>_cm.usdc``: ``convert_scene_units='CENTIMETERS'`` (metersPerUnit 0.01, scale 100 on /root);
- ``<name>_yup.usdc``: ``convert_orientation=True`` with Blender's default -Z forward, Y up.

The assets are ``sample_assets/template.usda`` (``template_*``) and a variant asset made by
``usdbody modify`` from the sample sets (``variant_*``: the rigged ``female_007`` of
``examples_female.usdc`` with a heavier variant; Blender imports the default selection,
``original``). tests/test_dcc_blender.py reads them and compares against the originals.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_assets"
BODY = "female_007"
EXPORTS = {
    "default": {},
    "cm": {"convert_scene_units": "CENTIMETERS"},
    "yup": {"convert_orientation": True, "export_global_forward_selection": "NEGATIVE_Z",
            "export_global_up_selection": "Y"},
}


def make_variant_asset(usdbody: str, work: Path) -> Path:
    """The sample women's model, female_007 rigged, and a variant asset of her (original + heavy)."""
    template = SAMPLE / "template.usda"
    model, rigged, shapes = work / "female_model.usdc", work / f"{BODY}.usda", work / f"{BODY}_shapes.usda"

    def run(*argv):
        print("+ usdbody", *argv, flush=True)
        subprocess.run([usdbody, *map(str, argv)], check=True)

    run("fit", "--template", template, "--examples", SAMPLE / "examples_female.usdc", "--out", model)
    run("rig", SAMPLE / "examples_female.usdc", "--body", BODY, "--template", template, "--out", rigged)
    run("modify", model, rigged, "--variant", "heavy:fat_percent=32", "--template", template, "--out", shapes)
    return shapes


def export_through_blender(source: Path, out_stem: Path) -> list:
    import bpy

    written = []
    for suffix, options in EXPORTS.items():
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.wm.usd_import(filepath=str(source))
        path = out_stem.with_name(f"{out_stem.name}_{suffix}.usdc")
        bpy.ops.wm.usd_export(filepath=str(path), **options)
        written.append(path)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--usdbody", default="usdbody", help="usdbody's console script (in its own environment)")
    ap.add_argument("--out", default=str(REPO / "tests" / "fixtures" / "blender"), help="output folder")
    args = ap.parse_args(argv)
    try:
        import bpy
    except ImportError:
        sys.exit("this script needs Blender as a Python module: pip install bpy==5.0.1 (in its own venv)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        shapes = make_variant_asset(args.usdbody, Path(tmp))
        written = export_through_blender(SAMPLE / "template.usda", out / "template")
        written += export_through_blender(shapes, out / "variant")
    for p in written:
        print(f"{p.relative_to(REPO) if p.is_relative_to(REPO) else p}: {p.stat().st_size / 1e6:.2f} MB "
              f"(Blender {bpy.app.version_string})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
