"""Machine-readable command output: one JSON document per run on stdout, with a schema tag.

Every command with ``--json`` prints exactly one document, ``{"schema": "usdbody.<command>/<n>",
...}``, and nothing else on stdout (warnings and progress go to stderr). The schemas are documented
in the README; a change that removes or renames a key bumps ``<n>``.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np


def add_json_argument(parser) -> None:
    parser.add_argument("--json", action="store_true",
                        help="print one JSON document on stdout instead of text (schema in the README)")


def plain(value):
    """``value`` with numpy scalars/arrays, tuples and paths as JSON types; non-finite floats as None."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def document(command: str, version: int = 1, **fields) -> dict:
    """The JSON document of ``command``: the schema tag first, then ``fields``."""
    return {"schema": f"usdbody.{command}/{version}", **plain(fields)}


def print_json(command: str, version: int = 1, *, stream=None, **fields) -> None:
    """Print the document of ``command`` (see :func:`document`), indented, keys in the given order."""
    out = stream or sys.stdout
    out.write(json.dumps(document(command, version, **fields), indent=2, allow_nan=False) + "\n")
    out.flush()
