"""Plain-text tables, CSV files and Markdown reports for measurements and models."""

from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path

SHORT = {"stature_cm": "stature", "neck_cm": "neck", "waist_cm": "waist", "abdomen_cm": "abdomen",
         "hip_cm": "hip", "chest_cm": "chest", "thigh_cm": "thigh", "upper_arm_cm": "upper arm",
         "calf_cm": "calf", "hip_waist_ratio": "hip/waist", "fat_percent": "fat %"}


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"
    return str(v)


def format_table(records, columns) -> str:
    """A fixed-width text table of dict records; column headers shortened, numbers right-aligned."""
    columns = [c for c in columns if any(r.get(c) not in (None, "") for r in records)]
    head = [SHORT.get(c, c) for c in columns]
    rows = [[_fmt(r.get(c, "")) for c in columns] for r in records]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
    numeric = [all(isinstance(r.get(c), float) for r in records) for c in columns]

    def line(cells):
        return "  ".join(c.rjust(w) if n else c.ljust(w) for c, w, n in zip(cells, widths, numeric)).rstrip()

    return "\n".join([line(head), line(["-" * w for w in widths])] + [line(r) for r in rows])


def write_text_atomic(path, text: str) -> Path:
    """Write text to ``path`` through a temp file and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=str(path.parent))
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_csv(path, header, rows) -> Path:
    """CSV with floats at full precision (repr round-trips exactly)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([repr(float(v)) if isinstance(v, float) or hasattr(v, "dtype") and v.dtype.kind == "f" else v
                    for v in row])
    return write_text_atomic(path, buf.getvalue())
