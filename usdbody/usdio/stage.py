"""Stage creation, opening and atomic saving, with units and axes made explicit."""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from ..atomic import atomic_path
from ..atomic import check_output_path as _check_output_path
from ..atomic import refuse_overwriting_inputs
from ..errors import ParameterError, UsdFormatError, WriteFailed

USD_SUFFIXES = (".usda", ".usdc", ".usd")
TIME_CODES_PER_SECOND = 24.0


def check_output_path(path) -> Path:
    """Check that ``path`` can be written as a USD file before any work is done (OutputError if not)."""
    return _check_output_path(path, USD_SUFFIXES)


def new_stage(default_prim: str | None = None, layer: Sdf.Layer | None = None) -> Usd.Stage:
    """An in-memory stage with upAxis Y, metersPerUnit 1 and 24 timeCodesPerSecond.

    layer : an anonymous layer to use as root (keep a reference to it to outlive the stage).
    """
    stage = Usd.Stage.Open(layer) if layer is not None else Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(TIME_CODES_PER_SECOND)
    stage.SetFramesPerSecond(TIME_CODES_PER_SECOND)
    if default_prim:
        stage.GetRootLayer().defaultPrim = default_prim
    return stage


def save_stage(stage: Usd.Stage, path) -> Path:
    """Export the stage's root layer to ``path`` atomically (temp file, then rename).

    Nothing is left at ``path`` (or beside it) when writing fails.
    """
    return save_layer(stage.GetRootLayer(), path)


def _non_finite_attribute(layer: Sdf.Layer):
    """(attribute path, time or None) of the first float-valued opinion in ``layer`` that is NaN or infinite
    (a model's ``usdBody:data:*`` arrays excepted).

    Writers author float32 points and extents: a float64 beyond float32's range becomes inf on the
    way in, so checking the layer catches every writer at once.
    """
    found = []

    def visit(path):
        if found or not path.IsPropertyPath():
            return
        spec = layer.GetAttributeAtPath(path)
        # Geometry and skeleton data only: a model's statistics may hold NaN on purpose (unset bounds).
        if not spec or spec.name.startswith("usdBody:data:"):
            return
        type_name = str(spec.typeName)
        if not type_name.startswith(("float", "double", "half", "point", "vector", "normal", "color", "matrix",
                                     "texCoord", "quat", "frame")):
            return
        values = [(None, spec.default)] if spec.HasDefaultValue() else []
        values += [(t, layer.QueryTimeSample(path, t)) for t in layer.ListTimeSamplesForPath(path)]
        for t, v in values:
            if v is None:
                continue
            try:
                a = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError):
                continue
            if not np.isfinite(a).all():
                found.append((path.StripAllVariantSelections() if path.ContainsPrimVariantSelection() else path, t))
                return

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return found[0] if found else None


def save_layer(layer: Sdf.Layer, path) -> Path:
    """Export a layer to ``path`` atomically; the format follows the suffix.

    ParameterError, before anything is written, when any float value in the layer is NaN or
    infinite (a number too large for float32 becomes infinite); WriteFailed when USD cannot write
    the file (a full disk, for example), with no temp file left behind.
    """
    path = check_output_path(path)
    bad = _non_finite_attribute(layer)
    if bad is not None:
        at = "" if bad[1] is None else f" at time {bad[1]:g}"
        raise ParameterError(f"{path}: not written: {bad[0]}{at} would hold NaN or infinite values "
                             f"(a number beyond float32's range, about 3.4e38, or an impossible input value)")
    from .provenance import stamp_if_pending

    stamp_if_pending(layer, path)
    with atomic_path(path) as tmp:
        try:
            with quiet_usd() as said:
                ok = layer.Export(tmp)
        except Exception as exc:  # pxr raises Tf.ErrorException, e.g. on a full disk
            raise WriteFailed(f"{path}: USD could not write the file ({_usd_reason(exc, said())}); is the disk "
                              f"full? Nothing was written") from None
        if not ok:
            raise WriteFailed(f"{path}: USD could not write the file ({_usd_reason(None, said())}); nothing was "
                              f"written")
    return path


# --- reading -------------------------------------------------------------------


@contextlib.contextmanager
def quiet_usd():
    """Capture what USD's C++ code prints on file descriptor 2 (TF_WARN, TF_RUNTIME_ERROR) while the
    block runs; yields a function returning the captured text. usdbody reports in its own words."""
    captured = {"text": ""}
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all: nothing to keep quiet
        yield lambda: captured["text"]
        return
    with tempfile.TemporaryFile() as sink:
        try:
            import sys

            sys.stderr.flush()
            os.dup2(sink.fileno(), 2)
            try:
                yield lambda: captured["text"]
            finally:
                os.dup2(saved, 2)
        finally:
            os.close(saved)
            sink.seek(0)
            captured["text"] = sink.read().decode("utf-8", "replace")


def _usd_line(text: str) -> str:
    """USD's own words from one diagnostic on one line, without the C++ function, file and line in front
    or the anonymous session layers USD names in cycles."""
    text = re.sub(r",?@anon:[^@]*@", "", " ".join(text.split()))
    text = re.sub(r"^(Warning|Error|Coding Error|Runtime Error|Fatal Error)?:?\s*in \S+ at line \d+ of \S+ -- ", "", text)
    text = re.sub(r"^Error in '[^']*' at line \d+ in file \S+ : ", "", text)
    text = re.sub(r" \((instantiating stage|opening layer) on stage @[^)]*\)$", "", text)
    text = re.sub(r"[;,]? skipping\.?$", "", text.strip())
    return text.strip().strip("'").strip()


def _usd_reason(exc, printed: str = "") -> str:
    lines = []
    if exc is not None:
        try:
            lines = str(exc).strip().splitlines()
        except UnicodeDecodeError:  # USD quotes the offending bytes, which need not be UTF-8
            lines = ["the file holds bytes that are not UTF-8 text"]
    lines += [ln for ln in printed.splitlines() if ln.strip()]
    for ln in reversed(lines):
        ln = _usd_line(ln.rsplit(" : ", 1)[-1] if " : " in ln else ln)
        if ln:
            return ln
    return "unknown error"


def usd_error(exc: BaseException) -> UsdFormatError | None:
    """The UsdFormatError for an error USD raised while reading (a corrupt .usdc value is unpacked only
    when it is first read, so this can surface anywhere), or None when ``exc`` is not USD's."""
    from pxr import Tf

    if not isinstance(exc, Tf.ErrorException):
        return None
    return UsdFormatError(f"USD could not read the data: {_usd_reason(exc)}")


def _text_encoding_problem(path: Path) -> str | None:
    """Where a .usda's bytes stop being UTF-8 (USD's text format is UTF-8), or None."""
    try:
        with open(path, "rb") as f:
            head = f.read(6)
            if head != b"#usda ":
                return None
            data = head + f.read()
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        return f"line {line}: byte 0x{data[exc.start]:02x} is not UTF-8 text (save the file as UTF-8)"
    return None


def composition_errors(stage: Usd.Stage) -> list:
    """USD's composition errors (missing, cyclic or self sublayers and references), one line each."""
    return [_usd_line(str(e)) for e in stage.GetCompositionErrors()]


def open_stage(path, allow_composition_errors: bool = False, mask=None) -> Usd.Stage:
    """Open a USD file; UsdFormatError naming the file when it is missing, unreadable or does not compose.

    USD's own diagnostics are kept off stderr; a composition error (a missing or cyclic sublayer,
    reference or payload) is reported in one line, unless ``allow_composition_errors`` (for files
    whose arcs are optional, like a model's preview of its template). ``mask``: prim paths to
    populate (with their ancestors and descendants), so that arcs elsewhere are not composed.
    """
    path = Path(path)
    if not path.is_file():
        raise UsdFormatError(f"{path}: no such file")
    problem = _text_encoding_problem(path)
    if problem:
        raise UsdFormatError(f"{path}: not a readable USD file ({problem})")
    stage = None
    try:
        with quiet_usd() as said:
            if mask is None:
                stage = Usd.Stage.Open(str(path))
            else:
                stage = Usd.Stage.OpenMasked(str(path), Usd.StagePopulationMask([Sdf.Path(m) for m in mask]))
    except Exception as exc:  # pxr raises Tf.ErrorException with multi-line text
        raise UsdFormatError(f"{path}: not a readable USD file ({_usd_reason(exc, said())})") from None
    if stage is None:
        raise UsdFormatError(f"{path}: not a readable USD file ({_usd_reason(None, said())})")
    if not allow_composition_errors:
        check_composition(stage, path)
    return stage


def default_prim_name(path) -> str:
    """The root layer's defaultPrim ("" when unset), read without composing the stage; the file
    must already have passed open_stage's checks or be about to."""
    with quiet_usd():
        try:
            layer = Sdf.Layer.FindOrOpen(str(path))
        except Exception:  # noqa: BLE001 - open_stage reports why in words
            return ""
    return layer.defaultPrim if layer is not None else ""


def check_composition(stage: Usd.Stage, path) -> None:
    """UsdFormatError naming ``path`` and USD's first composition error, if the stage has any."""
    errors = composition_errors(stage)
    if errors:
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise UsdFormatError(f"{path}: does not compose: {errors[0]}{more}")


# (real path) -> (signature, files): the dependency closure of an input, reused while no file in it
# has changed (same mtime, size and inode); batch workers protect the same model and template for
# every job. A closure with paths that resolved to nothing is never cached.
_DEPENDENCIES: dict = {}


def _signature(paths) -> tuple:
    out = []
    for p in paths:
        try:
            st = os.stat(p)
            out.append((p, st.st_mtime_ns, st.st_size, st.st_ino))
        except OSError:
            out.append((p, None))
    return tuple(out)


def _dependencies(path: Path, keep: list) -> list:
    """input_files() of one path; the layers it opened are appended to ``keep``, so that the next
    input's closure finds them open instead of parsing them again."""
    real = os.path.realpath(path)
    files = [real]
    if path.suffix.lower() not in USD_SUFFIXES or not path.is_file() or _text_encoding_problem(path):
        return files
    hit = _DEPENDENCIES.get(real)
    if hit is not None and _signature(p for p, *_ in hit[0]) == hit[0]:
        return list(hit[1])
    try:
        from pxr import UsdUtils

        with quiet_usd():
            layers, assets, unresolved = UsdUtils.ComputeAllDependencies(Sdf.AssetPath(str(path)))
    except Exception:
        return files
    keep.extend(layers)
    for item in [lyr.realPath for lyr in layers] + [str(a) for a in assets]:
        if item and not Sdf.Layer.IsAnonymousLayerIdentifier(item):
            files.append(os.path.realpath(item))
    files = list(dict.fromkeys(files))
    if not unresolved:  # a path that resolves to nothing now might name a file later: not cached
        if len(_DEPENDENCIES) > 64:
            _DEPENDENCIES.clear()
        _DEPENDENCIES[real] = (_signature(files), tuple(files))
    return files


def input_files(path) -> list:
    """Every local file an input pulls in: itself and, for USD, every layer of its layer stack and the
    layers and assets its sublayers, references, payloads and asset attributes name, recursively.

    Returns resolved real paths (symlinks followed). A file that cannot be read yields only itself:
    the command's reader reports the problem.
    """
    return _dependencies(Path(path), [])


def protect_inputs(out, *inputs) -> None:
    """OutputError when ``out`` is any input or any file an input pulls in (see :func:`input_files`)."""
    from . import _held

    # Layers shared by several inputs (a model and its template) are parsed once; within a command
    # (usdio.holding_layers) they stay open for its readers.
    keep = _held if _held is not None else []
    files = [f for given in inputs if given for f in _dependencies(Path(given), keep)]
    refuse_overwriting_inputs(out, *files)


def stage_to_metres_yup(stage: Usd.Stage) -> np.ndarray:
    """The 4x4 row-vector matrix K taking the stage's coordinates to metres, Y-up.

    Points map as ``p @ K[:3, :3]``; a transform M of the stage maps as ``inv(K) @ M @ K``.
    """
    mpu = UsdGeom.GetStageMetersPerUnit(stage)
    if not np.isfinite(mpu) or mpu <= 0:
        raise UsdFormatError(f"{stage.GetRootLayer().identifier}: metersPerUnit must be positive, got {mpu}")
    k = np.eye(4) * mpu
    k[3, 3] = 1.0
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        # Z-up (x, y, z) becomes Y-up (x, z, -y): a rotation of -90 degrees about X.
        c = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
        k = c @ k
    return k


def points_to_internal(points: np.ndarray, k: np.ndarray) -> np.ndarray:
    """points : (..., 3) in stage units -> (..., 3) metres Y-up."""
    points = np.asarray(points, dtype=np.float64)
    return points if np.array_equal(k, np.eye(4)) else points @ k[:3, :3]


def matrices_to_internal(m: np.ndarray, k: np.ndarray) -> np.ndarray:
    """m : (..., 4, 4) stage-space row-vector matrices -> metres Y-up (untouched when already so)."""
    m = np.asarray(m, dtype=np.float64)
    return m if np.array_equal(k, np.eye(4)) else np.linalg.inv(k) @ m @ k


# --- frames: what UsdSkel and usdview show, in metres Y-up ----------------------

# Bodies are read at rest: transforms are evaluated at the earliest time (their default when they
# have no time samples); a transform that changes over time has no single rest value.
REST_TIME = Usd.TimeCode.EarliestTime()
# Relative tolerance on a similarity: DCCs write float32 matrices (Blender's scale 0.99999994).
SIMILARITY_TOLERANCE = 1e-5


def _refuse_animated(prim: Usd.Prim, what: str) -> None:
    """UsdFormatError when ``prim`` or an ancestor has a transform whose time samples differ."""
    p = prim
    while p and not p.IsPseudoRoot():
        xf = UsdGeom.Xformable(p)
        if xf and xf.TransformMightBeTimeVarying():
            for op in xf.GetOrderedXformOps():
                attr = op.GetAttr()
                times = attr.GetTimeSamples()
                if len(times) > 1:
                    first = np.array(attr.Get(times[0]), dtype=np.float64)
                    if any(not np.array_equal(first, np.array(attr.Get(t), dtype=np.float64)) for t in times[1:]):
                        raise UsdFormatError(
                            f"{what}: {p.GetPath()}.{op.GetOpName()} is animated ({len(times)} time samples, "
                            f"{times[0]:g}..{times[-1]:g}); usdbody reads bodies at rest: author the transform "
                            f"as a default value")
        p = p.GetParent()


def local_to_internal(stage: Usd.Stage, prim: Usd.Prim, what: str) -> np.ndarray:
    """(4, 4) row-vector matrix taking ``prim``-local coordinates to usdbody's frame (metres, Y-up).

    It composes the prim's own transform and every ancestor's (at REST_TIME, as usdview shows them),
    then the stage's metersPerUnit and upAxis. Animated transforms are refused.
    """
    _refuse_animated(prim, what)
    world = np.array(UsdGeom.XformCache(REST_TIME).GetLocalToWorldTransform(prim), dtype=np.float64)
    if not np.isfinite(world).all():
        raise UsdFormatError(f"{what}: the transform of {prim.GetPath()} is not finite")
    k = stage_to_metres_yup(stage)
    return k if np.array_equal(world, np.eye(4)) else world @ k


def check_affine(m: np.ndarray, what: str, name: str = "transform") -> np.ndarray:
    """m : (4, 4) row-vector matrix. UsdFormatError unless finite, affine, invertible and not mirroring."""
    m = np.asarray(m, dtype=np.float64)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise UsdFormatError(f"{what}: its {name} is not a finite 4x4 matrix")
    if not np.allclose(m[:, 3], [0, 0, 0, 1], atol=1e-9):
        raise UsdFormatError(f"{what}: its {name} is projective (last column {m[:, 3].tolist()}), expected affine")
    det = float(np.linalg.det(m[:3, :3]))
    scale = float(np.abs(m[:3, :3]).max())
    if not abs(det) > 1e-12 * max(scale, 1e-300) ** 3:
        raise UsdFormatError(f"{what}: its {name} is singular (it flattens the body)")
    if det < 0:
        raise UsdFormatError(f"{what}: its {name} mirrors the body (negative determinant); usdbody cannot keep "
                             f"a mirrored skin's faces and joints consistent")
    return m


def check_similarity(m: np.ndarray, what: str, name: str = "transform") -> float:
    """m : (4, 4). Its uniform scale s when m[:3, :3] = s * rotation; UsdFormatError on shear or
    non-uniform scale, which a skeleton's rigid joints cannot carry."""
    m = check_affine(m, what, name)
    sv = np.linalg.svd(m[:3, :3], compute_uv=False)
    if sv[0] - sv[-1] > SIMILARITY_TOLERANCE * sv[0]:
        raise UsdFormatError(f"{what}: its {name} has shear or non-uniform scale (scales by "
                             f"{', '.join(f'{v:.6g}' for v in sv)}); usdbody honours rotation, translation and "
                             f"uniform scale on a skeleton and its parents")
    return float(np.cbrt(np.linalg.det(m[:3, :3])))


def transform_points(points: np.ndarray, m: np.ndarray) -> np.ndarray:
    """points : (..., 3) ; m : (4, 4) row-vector affine -> (..., 3) float64 (untouched for identity)."""
    points = np.asarray(points, dtype=np.float64)
    if np.array_equal(m, np.eye(4)):
        return points
    out = points @ m[:3, :3]
    return out + m[3, :3] if np.any(m[3, :3]) else out


def _linear(m: np.ndarray) -> np.ndarray:
    lin = np.array(m, dtype=np.float64)
    lin[3, :3] = 0.0
    return lin


def joint_matrices_to_frame(bind: np.ndarray, m: np.ndarray) -> np.ndarray:
    """bind : (..., 4, 4) joint-to-skeleton matrices; m : (4, 4) skeleton-to-frame similarity.

    Returns joint-to-frame matrices whose joint axes are turned and scaled like the frame's, so they
    stay rigid: inv(linear(m)) @ bind @ m. A point at joint-local x lands at its place in the frame.
    """
    bind = np.asarray(bind, dtype=np.float64)
    if np.array_equal(m, np.eye(4)):
        return bind
    lin = _linear(m)
    return np.linalg.inv(lin) @ bind @ m


def local_matrices_to_frame(local: np.ndarray, parents: np.ndarray, m: np.ndarray) -> np.ndarray:
    """local : (n_joints, 4, 4) parent-local matrices (roots relative to the skeleton) ; parents : (n_joints,)
    Returns the same in the frame: roots as joint_matrices_to_frame, others inv(linear(m)) @ local @ linear(m)."""
    local = np.asarray(local, dtype=np.float64)
    if np.array_equal(m, np.eye(4)):
        return local
    lin = _linear(m)
    inv = np.linalg.inv(lin)
    out = inv @ local @ lin
    roots = np.asarray(parents) < 0
    out[roots] = inv @ local[roots] @ m
    return out


def local_matrices_from_frame(local: np.ndarray, parents: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`local_matrices_to_frame`: local : (..., n_joints, 4, 4) in the frame -> skeleton's."""
    local = np.asarray(local, dtype=np.float64)
    lin = _linear(m)
    out = lin @ local @ np.linalg.inv(lin)
    if np.any(m[3, :3]):
        roots = np.asarray(parents) < 0
        out[..., roots, :, :] = lin @ local[..., roots, :, :] @ np.linalg.inv(m)
    return out


def points_from_frame(points: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`transform_points`: points : (..., 3) in the frame -> (..., 3) before ``m``."""
    points = np.asarray(points, dtype=np.float64)
    if np.array_equal(m, np.eye(4)):
        return points
    if np.any(m[3, :3]):
        points = points - m[3, :3]
    return points @ np.linalg.inv(m)[:3, :3]


def valid_identifier(name: str) -> bool:
    return bool(name) and Sdf.Path.IsValidIdentifier(name)


def is_relative_asset_path(asset_path: str) -> bool:
    """Whether an asset path is relative to its layer (not absolute, no URI scheme)."""
    return bool(asset_path) and not os.path.isabs(asset_path) and ":" not in asset_path.split("/", 1)[0]


def relative_asset_paths(layer: Sdf.Layer, made_absolute: set, folder: Path) -> None:
    """Rewrite the asset paths of ``layer`` found in ``made_absolute`` (normalised absolute paths)
    relative to ``folder``; every other asset path is left as it is."""
    from pxr import UsdUtils

    def relative(p):
        if not p or not os.path.isabs(p) or os.path.normpath(p) not in made_absolute:
            return p
        try:
            rel = os.path.relpath(os.path.normpath(p), folder).replace(os.sep, "/")
        except ValueError:  # another drive (Windows): no relative path exists
            return p
        return rel if rel.startswith("..") else "./" + rel

    UsdUtils.ModifyAssetPaths(layer, relative)
