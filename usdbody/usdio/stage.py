"""Stage creation, opening and atomic saving, with units and axes made explicit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from ..atomic import atomic_path
from ..atomic import check_output_path as _check_output_path
from ..errors import OutputError, UsdFormatError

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


def save_layer(layer: Sdf.Layer, path) -> Path:
    """Export a layer to ``path`` atomically; the format follows the suffix."""
    path = check_output_path(path)
    with atomic_path(path) as tmp:
        if not layer.Export(tmp):
            raise OutputError(f"{path}: USD could not write the file")
    return path


def open_stage(path) -> Usd.Stage:
    """Open a USD file; UsdFormatError naming the file when it is missing or unreadable."""
    path = Path(path)
    if not path.is_file():
        raise UsdFormatError(f"{path}: no such file")
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # pxr raises Tf.ErrorException with multi-line text
        lines = str(exc).strip().splitlines()
        # Keep USD's own words, not the C++ function and source line in front of them.
        why = lines[-1].strip().rsplit(" : ", 1)[-1].strip("'") if lines else "unknown error"
        raise UsdFormatError(f"{path}: not a readable USD file ({why})") from None
    if stage is None:
        raise UsdFormatError(f"{path}: not a readable USD file")
    return stage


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


def valid_identifier(name: str) -> bool:
    return bool(name) and Sdf.Path.IsValidIdentifier(name)
