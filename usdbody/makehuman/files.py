"""Parsers for MakeHuman files (OBJ base mesh, gzipped targets, JSON, target.json categories) with line-exact errors."""

from __future__ import annotations

import gzip
import json
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import SourceError

N_BODY_VERTICES = 13380
MAX_VERTEX_INDEX = 1_000_000  # far above any MakeHuman base mesh's vertex count


@dataclass(frozen=True, eq=False)
class BaseMesh:
    """The HM08 base mesh as authored.

    points_obj : (n_vertices, 3) float64, raw OBJ units (decimetres), Y-up; all vertices.
    n_body : int, the leading vertices that form the skin (``body`` group).
    face_vertex_counts : (n_faces,) int32, faces of the ``body`` group.
    face_vertex_indices : (n_face_corners,) int32, 0-based.
    uvs : (n_face_corners, 2) float32 face-varying, same corner order; or None.
    """

    points_obj: np.ndarray
    n_body: int
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    uvs: np.ndarray | None


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SourceError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SourceError(f"{path}: cannot be read ({e})") from None


def _read_json(path: Path):
    text = _read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise SourceError(f"{path}: malformed JSON at line {e.lineno} column {e.colno}: {e.msg}") from None


def _bad_numbers_line(lines: list[str], line_numbers, n_expected: int, parse, what: str, path: Path):
    """Find the first line whose fields are not ``n_expected`` numbers; return a SourceError."""
    for ln in line_numbers:
        fields = lines[ln].split()[1:]
        if len(fields) < n_expected:
            return SourceError(f"{path} line {ln + 1}: expected {n_expected} numbers, found {len(fields)} ({lines[ln].strip()!r})")
        try:
            [parse(f) for f in fields[:n_expected]]
        except ValueError:
            return SourceError(f"{path} line {ln + 1}: non-numeric {what} value in {lines[ln].strip()!r}")
    return SourceError(f"{path}: malformed {what} data")


def read_obj(path: str | Path, n_body: int = N_BODY_VERTICES, body_group: str = "body") -> BaseMesh:
    """Parse an OBJ (MakeHuman base mesh) into a BaseMesh; faces are those of ``body_group``."""
    path = Path(path)
    lines = _read_text(path).split("\n")
    kinds = [ln[:3] for ln in lines]
    v_lines = [i for i, k in enumerate(kinds) if k[:2] == "v "]
    vt_lines = [i for i, k in enumerate(kinds) if k == "vt "]
    g_lines = [i for i, k in enumerate(kinds) if k[:2] == "g "]
    f_lines = [i for i, k in enumerate(kinds) if k[:2] == "f "]

    def floats(idx, n, what):
        try:
            rows = [lines[i].split()[1 : n + 1] for i in idx]
            flat = np.array([x for r in rows for x in r], dtype=np.float64)
        except ValueError:
            raise _bad_numbers_line(lines, idx, n, float, what, path) from None
        if flat.size != n * len(idx):
            raise _bad_numbers_line(lines, idx, n, float, what, path)
        return flat.reshape(len(idx), n)

    points = floats(v_lines, 3, "vertex coordinate")
    if not np.all(np.isfinite(points)):
        bad = v_lines[int(np.argmax(~np.isfinite(points).all(axis=1)))]
        raise SourceError(f"{path} line {bad + 1}: non-finite vertex coordinate")
    if len(points) < n_body:
        raise SourceError(f"{path}: {len(points)} vertices, expected at least {n_body} (the {body_group!r} group)")
    uv_table = floats(vt_lines, 2, "texture coordinate") if vt_lines else np.zeros((0, 2))
    bad_uv = ~(np.abs(uv_table) <= np.finfo(np.float32).max).all(axis=1)  # UVs are stored as float32
    if bad_uv.any():
        raise SourceError(f"{path} line {vt_lines[int(np.argmax(bad_uv))] + 1}: texture coordinate is not a "
                          f"finite float32 number")

    # A face belongs to the group named by the nearest preceding "g" line.
    g_names = [lines[i][2:].strip() for i in g_lines]
    owner = np.searchsorted(np.asarray(g_lines, dtype=np.int64), np.asarray(f_lines, dtype=np.int64)) - 1
    body_ids = {k for k, name in enumerate(g_names) if name == body_group}
    faces = [ln for ln, o in zip(f_lines, owner) if o in body_ids]
    if not faces:
        raise SourceError(f"{path}: no faces in group {body_group!r} (expected a 'g {body_group}' section)")

    counts = np.empty(len(faces), dtype=np.int32)
    v_idx: list[int] = []
    t_idx: list[int] = []
    for k, ln in enumerate(faces):
        corners = lines[ln].split()[1:]
        counts[k] = len(corners)
        if len(corners) < 3:
            raise SourceError(f"{path} line {ln + 1}: a face needs at least 3 corners, found {len(corners)}")
        for c in corners:
            parts = c.split("/")
            try:
                v = int(parts[0])
                t = int(parts[1]) if len(parts) > 1 and parts[1] else 0
            except ValueError:
                raise SourceError(f"{path} line {ln + 1}: non-integer face index {c!r}") from None
            if not 1 <= v <= n_body:
                raise SourceError(
                    f"{path} line {ln + 1}: face references vertex {v}, expected 1..{n_body} "
                    f"(the {body_group!r} group's vertices)"
                )
            if t and not 1 <= t <= len(uv_table):
                raise SourceError(f"{path} line {ln + 1}: face references texture coordinate {t}, expected 1..{len(uv_table)}")
            v_idx.append(v - 1)
            t_idx.append(t - 1)
    tv = np.asarray(t_idx, dtype=np.int64)
    if np.all(tv >= 0):
        uvs = uv_table[tv].astype(np.float32)
    elif np.all(tv < 0):
        uvs = None
    else:
        raise SourceError(f"{path}: some faces of group {body_group!r} have texture coordinates and some do not")
    indices = np.asarray(v_idx, dtype=np.int32)
    # A file cut off between face lines parses cleanly; the body vertices it no longer reaches tell.
    unused = np.setdiff1d(np.arange(n_body), indices)
    if unused.size:
        raise SourceError(f"{path}: {unused.size} of the {n_body} {body_group!r} vertices are in no face "
                          f"(first: vertex {int(unused[0]) + 1}); is the file truncated?")
    return BaseMesh(points, n_body, counts, indices, uvs)


def read_target(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Parse a MakeHuman ``.target[.gz]``: lines ``index dx dy dz`` (OBJ units).

    Returns indices : (k,) int32 and offsets : (k, 3) float64; '#' lines are comments.
    """
    path = Path(path)
    try:
        raw = gzip.decompress(path.read_bytes()) if path.suffix == ".gz" else path.read_bytes()
        text = raw.decode("ascii")
    except (OSError, EOFError, gzip.BadGzipFile, zlib.error, UnicodeDecodeError) as e:
        raise SourceError(f"{path}: cannot be read as a target file ({e})") from None
    if "#" in text:
        text = "\n".join(ln for ln in text.split("\n") if not ln.lstrip().startswith("#"))
    try:
        flat = np.array(text.split(), dtype=np.float64)
        ok = flat.size % 4 == 0
    except ValueError:
        ok = False
    if ok:
        table = flat.reshape(-1, 4)
        stripped = text.strip()
        # Without blank lines, newlines count the rows; blank lines take the slow check below.
        n_lines = stripped.count("\n") + 1 if stripped else 0
        ok = n_lines == len(table) and bool(np.all(np.isfinite(table)))
    if not ok:
        lines = text.split("\n")
        for i, ln in enumerate(lines):
            f = ln.split()
            if not f:
                continue
            try:
                vals = [float(x) for x in f]
            except ValueError:
                raise SourceError(f"{path} line {i + 1}: non-numeric value in {ln.strip()!r}") from None
            if len(vals) != 4 or not np.all(np.isfinite(vals)):
                raise SourceError(f"{path} line {i + 1}: expected 'index dx dy dz', found {ln.strip()!r}")
        table = np.array(text.split(), dtype=np.float64).reshape(-1, 4)  # well formed, with blank lines
    idx = table[:, 0]
    bad = (idx != np.round(idx)) | (idx < 0) | (idx >= MAX_VERTEX_INDEX)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise SourceError(f"{path} line {i + 1}: vertex index {idx[i]!r} is not an integer in "
                          f"0..{MAX_VERTEX_INDEX - 1:,}")
    return idx.astype(np.int32), table[:, 1:].copy()


def _groups_from_ranges(raw, path: Path) -> dict[str, np.ndarray]:
    if not isinstance(raw, dict):
        raise SourceError(f"{path}: expected an object of group -> [[first, last], ...]")
    groups = {}
    for name in sorted(raw):
        try:
            ranges = np.asarray(raw[name], dtype=np.int64).reshape(-1, 2)
        except (TypeError, ValueError, OverflowError):
            raise SourceError(f"{path}: key {name!r}: expected a list of [first, last] index pairs") from None
        if np.any(ranges[:, 1] < ranges[:, 0]) or np.any(ranges < 0):
            raise SourceError(f"{path}: key {name!r}: a range has last < first or a negative index")
        # Checked before the ranges are expanded: one bad pair must not allocate gigabytes.
        if len(ranges) and int(ranges[:, 1].max()) >= MAX_VERTEX_INDEX:
            raise SourceError(f"{path}: key {name!r}: a range reaches vertex {int(ranges[:, 1].max())}; expected "
                              f"indices below {MAX_VERTEX_INDEX:,} (a MakeHuman base mesh has about 19,000 vertices)")
        idx = np.concatenate([np.arange(a, b + 1) for a, b in ranges]) if len(ranges) else np.zeros(0, np.int64)
        groups[name] = np.unique(idx)
    return groups


def _add_modifier(mods: dict, group: str, cat: Mapping):
    """Enter one target.json category as ``group/name`` (and ``group/l-name``, ``group/r-name``)."""
    name = cat["name"]

    def rel(t):
        return (f"{group}/{t}.target.gz",) if t else ()

    if "opposites" in cat:
        o = cat["opposites"]
        side = {s: (rel(o[f"positive-{s}"]), rel(o[f"negative-{s}"])) for s in ("left", "right", "unsided")}
    else:
        # Categories without opposites: a single one-way target, or targets whose names
        # end in the category's last two words (``<base>-<negative>-<positive>``).
        targets = list(cat["targets"])
        words = name.split("-")
        neg_word, pos_word = (words[-2], words[-1]) if len(targets) > 1 and len(words) > 1 else ("", None)
        side = {s: ((), ()) for s in ("left", "right", "unsided")}
        for t in targets:
            s = "left" if t.startswith("l-") else "right" if t.startswith("r-") else "unsided"
            pos, neg = side[s]
            if pos_word is None or t.endswith("-" + pos_word):
                pos += rel(t)
            elif t.endswith("-" + neg_word):
                neg += rel(t)
            side[s] = (pos, neg)
    if cat["has_left_and_right"]:
        mods[f"{group}/l-{name}"] = side["left"]
        mods[f"{group}/r-{name}"] = side["right"]
        mods[f"{group}/{name}"] = (side["left"][0] + side["right"][0], side["left"][1] + side["right"][1])
    else:
        mods[f"{group}/{name}"] = side["unsided"]

