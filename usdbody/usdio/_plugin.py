"""Registration of the project's codeless USD schema plugin (BodyShapeAPI, BodyShapeModel)."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import UsdBodyError

SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas" / "usdBody"
_registered = False


class SchemaUnavailableError(UsdBodyError):
    """USD's schema registry was built before the usdBody plugin was registered."""


def register() -> None:
    """Register ``schemas/usdBody`` with USD's plugin registry (idempotent, cheap).

    Called when usdbody is imported, so users set no environment variable.
    """
    global _registered
    if _registered:
        return
    from pxr import Plug

    Plug.Registry().RegisterPlugins([str(SCHEMA_DIR)])
    _registered = True


def require_schema() -> None:
    """Raise SchemaUnavailableError when the registry does not know the usdBody schemas.

    That happens when something used USD's schema registry before usdbody was imported:
    the registry reads plugins once.
    """
    register()
    from pxr import Usd

    reg = Usd.SchemaRegistry()
    if reg.FindConcretePrimDefinition("BodyShapeModel") is None or reg.FindAppliedAPIPrimDefinition("BodyShapeAPI") is None:
        raise SchemaUnavailableError(
            "USD's schema registry was in use before usdbody registered its schema; import usdbody before "
            f"using pxr.Usd, or set PXR_PLUGINPATH_NAME={SCHEMA_DIR}{os.pathsep}$PXR_PLUGINPATH_NAME")
