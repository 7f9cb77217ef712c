"""BVH motion-capture files read into a :class:`~usdbody.motion.clip.Motion` (metres, +Y up)."""

from __future__ import annotations

import re

import numpy as np

from ..errors import InputError, ParameterError
from ..limits import check_finite32
from .clip import Motion
from .rotations import compose, euler_rotation


_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
Z_UP_TO_Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


def _tokens(text: str):
    """(token, line number) pairs."""
    for lineno, line in enumerate(text.splitlines(), 1):
        for tok in line.split():
            yield tok, lineno


MAX_BVH_DEPTH = 256  # nesting of JOINT blocks read (each is one level of recursion)


def parse_bvh(text: str, where: str = "BVH", scale: float = 0.01, up: str = "y") -> Motion:
    """A Biovision hierarchy file as a Motion.

    scale : metres per BVH unit (0.01 for centimetres). up : ``"y"`` or ``"z"`` (the file's up axis).
    Position channels give the joint's local position (replacing its OFFSET, as Blender reads
    them); the rest pose is every rotation zero with the root at its first-frame position, so
    root motion is measured from where the clip starts. Times are frame indices; the frame rate is
    ``1 / Frame Time``.
    """
    if not np.isfinite(scale) or scale <= 0:
        raise ParameterError(f"{where}: BVH scale must be positive, got {scale}")
    if up not in ("y", "z"):
        raise ParameterError(f"{where}: up axis must be 'y' or 'z', got {up!r}")
    toks = list(_tokens(text))
    pos = 0

    def take(expect=None, what=None):
        nonlocal pos
        if pos >= len(toks):
            wanted = repr(expect) if expect else what
            raise InputError(f"{where}: unexpected end of file" + (f" (expected {wanted})" if wanted else ""))
        tok, line = toks[pos]
        pos += 1
        if expect is not None and tok != expect:
            raise InputError(f"{where}: line {line}: expected {expect!r}, got {tok!r}")
        return tok, line

    def number(what):
        tok, line = take(what=f"a number for {what}")
        try:
            v = float(tok)
        except ValueError:
            raise InputError(f"{where}: line {line}: expected a number for {what}, got {tok!r}") from None
        if not np.isfinite(v):
            raise InputError(f"{where}: line {line}: {what} is not finite ({tok})")
        return v

    names, parents, offsets, channels = [], [], [], []

    def joint_body(name, parent, line, depth=1):
        if depth > MAX_BVH_DEPTH:
            raise InputError(f"{where}: line {line}: joints nest more than {MAX_BVH_DEPTH} deep; expected a "
                             f"skeleton (a human rig nests 10 to 30 joints deep)")
        take("{")
        me = len(names)
        names.append(name)
        parents.append(parent)
        take("OFFSET")
        offsets.append([number(f"{name} OFFSET") for _ in range(3)])
        tok, ln = take("CHANNELS")
        try:
            k = int(take()[0])
        except ValueError:
            raise InputError(f"{where}: line {ln}: CHANNELS needs a count") from None
        chans = [take()[0] for _ in range(k)]
        bad = [c for c in chans if c not in _CHANNELS]
        if bad or len(set(chans)) != len(chans):
            raise InputError(f"{where}: line {ln}: bad channels for {name}: {' '.join(chans)}")
        channels.append(chans)
        while True:
            tok, ln = take()
            if tok == "}":
                return
            if tok == "JOINT":
                child, cl = take()
                joint_body(child, me, cl, depth + 1)
            elif tok == "End":
                take("Site")
                take("{")
                take("OFFSET")
                for _ in range(3):
                    number(f"{name} End Site OFFSET")
                take("}")
            else:
                raise InputError(f"{where}: line {ln}: expected JOINT, End Site or '}}' in {name}, got {tok!r}")

    take("HIERARCHY")
    while pos < len(toks) and toks[pos][0] == "ROOT":
        take()
        name, line = take()
        joint_body(name, -1, line)
    if not names:
        raise InputError(f"{where}: no ROOT joint in the HIERARCHY")
    take("MOTION")
    take("Frames:")
    n_frames = number("Frames")
    if n_frames < 1 or n_frames != int(n_frames):
        raise InputError(f"{where}: Frames must be a positive integer, got {n_frames:g}")
    n_frames = int(n_frames)
    take("Frame")
    take("Time:")
    frame_time = number("Frame Time")
    if frame_time <= 0:
        raise InputError(f"{where}: Frame Time must be positive, got {frame_time:g}")
    n_values = sum(len(c) for c in channels)
    rest = [t for t, _ in toks[pos:]]
    if len(rest) != n_frames * n_values:
        raise InputError(f"{where}: MOTION has {len(rest)} values, expected {n_frames} frames x {n_values} channels")
    try:
        values = np.array(rest, dtype=np.float64).reshape(n_frames, n_values)
    except ValueError:
        raise InputError(f"{where}: MOTION values are not all numbers") from None
    if not np.isfinite(values).all():
        raise InputError(f"{where}: MOTION values are not all finite")
    if len(set(names)) != len(names):
        dup = sorted({x for x in names if names.count(x) > 1})
        raise InputError(f"{where}: repeated joint names {dup[:5]}")

    n = len(names)
    with np.errstate(over="ignore"):  # check_finite32 reports an overflow in words
        offsets = check_finite32(np.array(offsets) * scale, f"{where}: OFFSET values times the BVH scale {scale:g}")
        check_finite32(values[:, [i for i, c in enumerate(c for ch in channels for c in ch) if c.endswith("position")]]
                       * scale, f"{where}: position channels times the BVH scale {scale:g}")
    local = np.zeros((n_frames, n, 4, 4))
    rest_local = np.zeros((n, 4, 4))
    col = 0
    for j, chans in enumerate(channels):
        v = values[:, col:col + len(chans)]
        col += len(chans)
        rot_order = "".join(c[0] for c in chans if c.endswith("rotation"))
        rot_vals = np.radians(np.stack([v[:, i] for i, c in enumerate(chans) if c.endswith("rotation")], -1)) \
            if rot_order else np.zeros((n_frames, 0))
        r = euler_rotation(rot_vals, rot_order) if rot_order else np.broadcast_to(np.eye(3), (n_frames, 3, 3))
        t = np.broadcast_to(offsets[j], (n_frames, 3)).copy()
        for i, c in enumerate(chans):
            if c.endswith("position"):
                t[:, "XYZ".index(c[0])] = v[:, i] * scale
        local[:, j] = compose(r, t)
        rest_local[j] = compose(np.eye(3), t[0] if parents[j] < 0 else offsets[j])
    if up == "z":
        c = Z_UP_TO_Y_UP
        local = np.linalg.inv(c) @ local @ c
        rest_local = np.linalg.inv(c) @ rest_local @ c
    return Motion(names, parents, local, np.arange(n_frames, dtype=np.float64), 1.0 / frame_time, rest_local)


def read_bvh(path, scale: float = 0.01, up: str = "y") -> Motion:
    """:func:`parse_bvh` of a file; InputError naming the file when it is missing or malformed."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot be read as text ({exc.__class__.__name__})") from None
    return parse_bvh(text, str(path), scale, up)


def looks_like_bvh(path) -> bool:
    """True for a ``.bvh`` suffix or a file starting with ``HIERARCHY``."""
    from pathlib import Path

    path = Path(path)
    if path.suffix.lower() == ".bvh":
        return True
    try:
        with open(path, "rb") as f:
            return re.match(rb"\s*HIERARCHY\b", f.read(64)) is not None
    except OSError:
        return False
