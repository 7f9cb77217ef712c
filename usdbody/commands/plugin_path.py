"""``usdbody plugin-path``: the PXR_PLUGINPATH_NAME value that lets plain USD tools see usdbody's schema."""

from __future__ import annotations

NAME = "plugin-path"
HELP = "print the PXR_PLUGINPATH_NAME value for usdview and plain pxr (the usdBody schema plugin)"
DESCRIPTION = """Print the folder of the installed usdBody schema plugin (BodyShapeAPI, BodyShapeModel).
usdbody registers it itself; other USD programs (usdview, plain `from pxr import Usd`, a DCC's
USD plugin) find it only through PXR_PLUGINPATH_NAME. Without it they still read every value,
but `prim.GetAppliedSchemas()` omits BodyShapeAPI and usdview shows the attributes as custom.

examples:
  export PXR_PLUGINPATH_NAME="$(usdbody plugin-path)${PXR_PLUGINPATH_NAME:+:$PXR_PLUGINPATH_NAME}"
  usdview person_shapes.usda
  usdbody plugin-path --shell     # prints that export line for the current value"""


def add_arguments(p):
    p.add_argument("--shell", action="store_true",
                   help="print a POSIX shell `export` line that prepends the folder to the current value")


def run(args) -> int:
    import os
    import shlex

    from ..usdio._plugin import SCHEMA_DIR

    folder = str(SCHEMA_DIR)
    if args.shell:
        current = os.environ.get("PXR_PLUGINPATH_NAME", "")
        value = os.pathsep.join([folder] + [p for p in current.split(os.pathsep) if p and p != folder])
        print(f"export PXR_PLUGINPATH_NAME={shlex.quote(value)}")
    else:
        print(folder)
    return 0
