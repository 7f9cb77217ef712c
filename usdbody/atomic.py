"""Atomic file output: write to a temp file beside the target, then rename over it."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from .errors import OutputError, WriteFailed


def check_output_path(path, suffixes) -> Path:
    """``path`` as a writable output whose suffix is one of ``suffixes``; OutputError naming it otherwise.

    Called before any work, so a command fails fast and writes nothing.
    """
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise OutputError(f"{path}: output must end in {' or '.join(suffixes)}, got {path.suffix or 'no suffix'!r}")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise OutputError(f"{path}: output folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise OutputError(f"{path}: output folder {folder} is not writable")
    if path.exists() and (path.is_dir() or not os.access(path, os.W_OK)):
        raise OutputError(f"{path}: exists and cannot be overwritten")
    return path


def same_file(a, b) -> bool:
    """True when paths ``a`` and ``b`` name one file: the same real path after ``..`` and symlinks,
    or, when both exist, the same inode (a hard link)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def refuse_overwriting_inputs(out, *inputs) -> None:
    """OutputError when ``out`` is one of the command's input files: a run must never change its inputs.

    ``inputs`` are files (None is skipped); pass every file an input pulls in (for USD, every layer
    it composes: ``usdbody.usdio.stage.protect_inputs`` expands them).
    """
    for given in inputs:
        if given and same_file(given, out):
            same = "" if str(given) == str(out) else f" ({os.path.realpath(given)})"
            raise OutputError(f"{out}: is also an input of this command{same}; --out must differ from every "
                              f"input and every layer it pulls in")


def _file_mode() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temp path in ``path``'s folder; on success rename it to ``path``, else remove it.

    The temp name keeps ``suffix`` (default: the target's) because USD picks the file format by it.
    A failing write leaves neither ``path`` changed nor a temp file behind.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix if suffix is None else suffix,
                                   dir=str(folder))
    except OSError as exc:
        raise OutputError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _file_mode())  # mkstemp makes 0600 files
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_bytes(path, data: bytes) -> Path:
    """Write bytes to ``path`` atomically."""
    try:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as f:
                f.write(data)
    except OSError as exc:  # a full disk, a quota, an I/O error: the temp file is already gone
        raise WriteFailed(f"{path}: cannot be written ({exc.strerror or exc}); nothing was written") from None
    return Path(path)


@contextlib.contextmanager
def output_folder_run(folder):
    """Around a command that writes several files into ``folder``: if it fails, the files it added are
    removed, and ``folder`` too when the run created it, so a failure leaves no partial folder.

    Files it replaced stay replaced (each was written atomically, so none is half-written).
    """
    folder = Path(folder)
    existed = folder.exists()
    before = {p for p in folder.rglob("*")} if existed else set()
    try:
        yield folder
    except BaseException:
        if folder.is_dir():
            added = sorted((p for p in folder.rglob("*") if p not in before), key=lambda p: len(p.parts),
                           reverse=True)
            for p in added:
                with contextlib.suppress(OSError):
                    p.rmdir() if p.is_dir() and not p.is_symlink() else p.unlink()
            if not existed:
                with contextlib.suppress(OSError):
                    folder.rmdir()
        raise


def write_text(path, text: str) -> Path:
    """Write text (UTF-8, newlines as given) to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))
