"""The error hierarchy: one root class, input errors (exit 2) and failures (exit 1)."""

from __future__ import annotations


class UsdBodyError(Exception):
    """Root of every error usdbody raises on purpose."""

    exit_code = 1


class InputError(UsdBodyError):
    """The caller gave something unusable: a file, prim, value or option (CLI exit 2)."""

    exit_code = 2


class SourceError(InputError):
    """A MakeHuman source file is missing, truncated or malformed."""


class UsdFormatError(InputError):
    """A USD file does not hold what usdbody expects (missing prim, attribute, bad shape)."""


class TopologyError(InputError):
    """A body's vertex count or faces differ from the template's."""


class SkeletonMismatchError(InputError):
    """A skeleton's joints differ from the template's."""


class ParameterError(InputError):
    """An unknown parameter name, a value out of range or a malformed specification."""


class CalibrationError(InputError):
    """A sample calibration whose constraints cannot be satisfied."""


class OutputError(InputError):
    """An output path that cannot be written."""


class WriteFailed(UsdBodyError):
    """Writing an output failed part way (a full disk, an I/O error); nothing is left behind (CLI exit 1)."""


class ComputationError(UsdBodyError):
    """A computation that failed for a reason other than its input (CLI exit 1)."""


class ValidationFailed(UsdBodyError):
    """A validator found errors."""


class ImplausibleBodyError(InputError):
    """A body that is not a plausible human in metres, Y up (wrong units, axis, vertex order...)."""
