"""Progress of a command's long steps on stderr, drawn by tqdm (only on a terminal unless asked)."""

from __future__ import annotations

import sys


class Steps:
    """A step counter: ``say(label)`` finishes the previous step and starts ``label``.

    total : the number of steps ; enabled : draw at all (default: stderr is a terminal)
    Use as a context manager; closing completes the bar. Nothing goes to stdout.
    """

    def __init__(self, total: int, desc: str, enabled: bool | None = None):
        from tqdm import tqdm

        if enabled is None:
            enabled = sys.stderr.isatty()
        self._started = False
        self._desc = desc
        self._bar = tqdm(total=total, desc=desc, file=sys.stderr, disable=not enabled, leave=False,
                         bar_format="{desc} {n_fmt}/{total_fmt} {bar:20} {elapsed}", dynamic_ncols=True)

    def say(self, label: str) -> None:
        if self._started:
            self._bar.update(1)
        self._started = True
        self._bar.set_description_str(f"{self._desc}: {label}")

    def close(self) -> None:
        if self._started:
            self._bar.update(1)
        self._bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
