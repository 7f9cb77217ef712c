"""Correspondence sets read a chunk of bodies at a time (one file or many), for the chunked fit."""

from __future__ import annotations

from . import stage as stage_io
from .examples import _example_prims, examples_from_stage


def example_names(stage) -> list:
    """The body names of an opened correspondence set, in file order."""
    where = stage.GetRootLayer().identifier
    out = []
    for p in _example_prims(stage, where):
        a = p.GetAttribute("usdbody:name")
        out.append(str(a.Get()) if a and a.HasAuthoredValue() else p.GetName())
    return out


def iter_chunks(paths, template, size: int):
    """Yield (BodySet of at most ``size`` bodies, file path) over every body of every file.

    The file is opened again for each chunk and closed after it: a crate file is memory-mapped,
    and the pages a chunk's points were read from stay resident while its layer is open, so a
    stage kept open for the whole file would grow with the file, not with the chunk.
    """
    from . import let_go

    for path in paths:
        let_go(path)  # input protection's copy would keep every chunk's pages
        names = example_names(stage_io.open_stage(path))
        for start in range(0, len(names), size):
            stage = stage_io.open_stage(path)
            bodies = examples_from_stage(stage, template, names[start:start + size])
            del stage
            yield bodies, str(path)
