"""Provenance stamps in a layer's customLayerData: what made a batch output (for ``batch --resume``)."""

from __future__ import annotations

import os

from pxr import Sdf

KEY = "usdbody:provenance"


def stamp(path, fields: dict) -> None:
    """Add ``fields`` (str values) to ``path``'s customLayerData under ``usdbody:provenance``, in place.

    Opened anonymously (not through the layer registry) so a file rewritten between two calls in one
    process is never served from a stale cache.
    """
    layer = Sdf.Layer.OpenAsAnonymous(os.fspath(path))
    data = dict(layer.customLayerData)
    data[KEY] = {str(k): str(v) for k, v in fields.items()}
    layer.customLayerData = data
    layer.Export(os.fspath(path))


def read_stamp(path) -> dict | None:
    """The provenance fields of ``path``, or None when it is missing, unreadable or unstamped."""
    if not os.path.isfile(path):
        return None
    try:
        layer = Sdf.Layer.OpenAsAnonymous(os.fspath(path))
    except Exception:  # noqa: BLE001 - a torn or foreign file is simply not a finished output
        return None
    if layer is None:
        return None
    value = layer.customLayerData.get(KEY)
    return dict(value) if value else None
