"""The model a batch job uses, handed over once per worker instead of read once per job.

The client reads each model (and its template) once and broadcasts it to the workers with
``Client.scatter(..., broadcast=True)``; a job installs it here for its own thread, and
``commands.modify.load_model_and_template`` (used by modify and synthesize) takes it from here
instead of reading the files again. Keys are (absolute model path, absolute template path or None).
"""

from __future__ import annotations

import contextlib
import os
import threading

_local = threading.local()


def _key(model_path, template_path):
    return (os.path.abspath(model_path), None if template_path is None else os.path.abspath(template_path))


@contextlib.contextmanager
def preloaded(model_path, template_path, loaded):
    """Within the block (this thread only), ``lookup(model_path, template_path)`` returns ``loaded``."""
    old = getattr(_local, "entry", None)
    _local.entry = (_key(model_path, template_path), loaded)
    try:
        yield
    finally:
        _local.entry = old


_INTERNED: dict = {}


def interned(content_id: str, obj):
    """The first object this process received under ``content_id`` (the same model and template
    bytes), else ``obj``, kept for the next time. Later batches then reuse the caches keyed on that
    object's arrays instead of rebuilding them on a fresh copy. A few ids are kept (a farm worker
    lives across many batches)."""
    with _LOCK:
        hit = _INTERNED.get(content_id)
        if hit is None:
            if len(_INTERNED) >= 4:
                _INTERNED.pop(next(iter(_INTERNED)))
            hit = _INTERNED[content_id] = obj
        return hit


_LOCK = threading.Lock()


def lookup(model_path, template_path):
    """The preloaded (model, template, template path) for these paths in this thread, else None."""
    entry = getattr(_local, "entry", None)
    if entry is not None and entry[0] == _key(model_path, template_path):
        return entry[1]
    return None
