"""Per-thread stdout/stderr capture, so jobs sharing a worker process keep their output apart."""

from __future__ import annotations

import contextlib
import io
import sys
import threading

_local = threading.local()


class _Switch(io.TextIOBase):
    """A stream that writes to this thread's capture buffer when it has one, else to ``real``."""

    def __init__(self, real, which: str):
        self.real, self.which = real, which

    def _target(self):
        return getattr(_local, self.which, None) or self.real

    def write(self, s):
        return self._target().write(s)

    def flush(self):
        self._target().flush()

    def isatty(self):
        return False

    def fileno(self):
        return self.real.fileno()


_installed = threading.Lock()


def _install() -> None:
    with _installed:
        if not isinstance(sys.stdout, _Switch):
            sys.stdout = _Switch(sys.stdout, "out")
        if not isinstance(sys.stderr, _Switch):
            sys.stderr = _Switch(sys.stderr, "err")


@contextlib.contextmanager
def captured():
    """Yield (stdout buffer, stderr buffer) that receive this thread's writes inside the block."""
    _install()
    out, err = io.StringIO(), io.StringIO()
    _local.out, _local.err = out, err
    try:
        yield out, err
    finally:
        _local.out = _local.err = None
