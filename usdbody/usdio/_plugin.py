"""Registration of the project's codeless USD schema plugin."""

from __future__ import annotations

from pathlib import Path

SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas" / "usdBody"
_registered = False


def register() -> None:
    """Register ``schemas/usdBody`` with USD's plugin registry (idempotent)."""
    global _registered
    if _registered or not (SCHEMA_DIR / "plugInfo.json").is_file():
        return
    from pxr import Plug

    Plug.Registry().RegisterPlugins([str(SCHEMA_DIR)])
    _registered = True
