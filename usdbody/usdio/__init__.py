"""USD input and output: the only package in usdbody that imports pxr."""

import contextlib
import os

# Layers input protection opened during the current command (None outside one); see holding_layers.
_held = None


@contextlib.contextmanager
def holding_layers():
    """Within the block, the layers that input protection opens stay open, so the readers that come
    next find them parsed (Sdf's layer registry hands out a layer that is already open) instead of
    parsing every input twice. Released at the end: the next command reads the files afresh.
    Imports no pxr, so commands without USD pay nothing."""
    global _held
    outer = _held
    _held = []  # a command run inside another (the demo's steps) holds and releases its own
    try:
        yield
    finally:
        _held = outer


def let_go(path) -> None:
    """Stop holding the layer of the file ``path`` (see holding_layers), so it closes once its
    reader drops it. For the chunked reader: a crate file is memory-mapped, and the pages read
    from it stay resident while its layer is open, so a held examples file grows the process
    by the whole file instead of one chunk."""
    if _held:
        real = os.path.realpath(path)
        _held[:] = [lyr for lyr in _held if not lyr.realPath or os.path.realpath(lyr.realPath) != real]
