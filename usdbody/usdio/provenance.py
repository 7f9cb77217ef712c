"""Provenance stamps in a layer's customLayerData: what made a batch output (for ``batch --resume``)."""

from __future__ import annotations

import contextlib
import os
import threading

from pxr import Sdf

KEY = "usdbody:provenance"

_pending = threading.local()


@contextlib.contextmanager
def stamping(path, fields: dict):
    """Within the block (this thread only), the layer ``save_layer`` writes to ``path`` carries the
    stamp, so the file is written once instead of written, read back and written again. Yields a
    dict whose "done" is True once it has; when the block wrote ``path`` some other way, call
    :func:`stamp` after it."""
    state = {"path": os.path.realpath(path), "fields": fields, "done": False}
    old = getattr(_pending, "state", None)
    _pending.state = state
    try:
        yield state
    finally:
        _pending.state = old


def stamp_if_pending(layer: Sdf.Layer, path) -> None:
    """``save_layer``'s side of :func:`stamping`: stamp ``layer`` when it is about to become the
    pending stamp's file."""
    state = getattr(_pending, "state", None)
    if state is not None and state["path"] == os.path.realpath(path):
        _stamp_layer(layer, state["fields"])
        state["done"] = True


def _stamp_layer(layer: Sdf.Layer, fields: dict) -> None:
    data = dict(layer.customLayerData)
    data[KEY] = {str(k): str(v) for k, v in fields.items()}
    layer.customLayerData = data


def stamp(path, fields: dict) -> None:
    """Add ``fields`` (str values) to ``path``'s customLayerData under ``usdbody:provenance``, in place.

    Opened anonymously (not through the layer registry) so a file rewritten between two calls in one
    process is never served from a stale cache.
    """
    layer = Sdf.Layer.OpenAsAnonymous(os.fspath(path))
    _stamp_layer(layer, fields)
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
