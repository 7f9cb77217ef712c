"""Rules a scan must pass before and after fitting: not empty, upright, in metres, body-like, covered."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

STATURE_RANGE = (1.0, 2.3)  # metres, the standing adults the prior can represent
_UNITS = ((1.0, "metres"), (0.01, "centimetres"), (0.001, "millimetres"), (0.0254, "inches"), (0.1, "decimetres"))


class ScanError(InputError):
    """A scan that cannot be registered: empty, not upright, wrong units, or not a whole body."""


def check_mesh(points: np.ndarray, triangles: np.ndarray, where: str) -> None:
    """Enough finite vertices and faces to be a scan."""
    if len(points) < 100 or len(triangles) < 100:
        raise ScanError(f"{where}: has {len(points)} vertices and {len(triangles)} faces; expected a scanned "
                        f"body with thousands of faces (is the file empty or truncated?)")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise ScanError(f"{where}: vertex {int(np.argmax(bad))} has a non-finite coordinate")
    if triangles.min() < 0 or triangles.max() >= len(points):
        raise ScanError(f"{where}: a face refers to vertex {int(triangles.max())}, the file has {len(points)}")


def check_upright(points: np.ndarray, where: str, up: str = "y") -> None:
    """A standing body near the dress pose is taller along the up axis than it is wide."""
    ext = np.ptp(points, axis=0)
    height, horiz = ext[1], max(ext[0], ext[2])
    if height < 0.9 * horiz:  # standing near the dress pose: taller than wide; lying: at most ~0.7
        longest = "XYZ"[int(np.argmax(ext))] if up.lower() == "y" else "XZY"[int(np.argmax(ext))]
        other = "z" if up.lower() == "y" else "y"
        hint = (f"pass --mesh-up {other.upper()} if the file's up axis is {other.upper()}"
                if longest.lower() == other else "stand the scan upright along Y or Z first")
        raise ScanError(f"{where}: does not stand upright: it is {height:.3g} units along its up axis "
                        f"({up.upper()}) but {horiz:.3g} across, longest along the file's {longest}; "
                        f"a scan must stand on the floor ({hint})")


def check_units(points: np.ndarray, where: str, scale: float) -> None:
    """The up-axis extent is a plausible adult stature in metres."""
    height = float(np.ptp(points[:, 1]))
    lo, hi = STATURE_RANGE
    if lo <= height <= hi:
        return
    raw = height / scale
    for factor, unit in _UNITS:
        if lo <= raw * factor <= hi and factor != scale:
            raise ScanError(f"{where}: is {height:.4g} m tall with --mesh-scale {scale:g}, expected a standing "
                            f"adult {lo:g}-{hi:g} m; if the file is in {unit}, pass --mesh-scale {factor:g}")
    raise ScanError(f"{where}: is {height:.4g} m tall with --mesh-scale {scale:g}; expected a standing adult "
                    f"{lo:g}-{hi:g} m tall (set --mesh-scale to the file's metres per unit)")


def check_footprint(points: np.ndarray, where: str) -> None:
    """A standing body's footprint is long (the shoulders or arms) and shallow (front to back)."""
    xz = points[:, [0, 2]] - points[:, [0, 2]].mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov(xz.T))
    spread = np.ptp(xz @ evecs, axis=0)  # minor, major
    height = float(np.ptp(points[:, 1]))
    if spread[0] > 0.5 * height:
        raise ScanError(f"{where}: is not a standing body: its footprint is {spread[1]:.2f} x {spread[0]:.2f} m "
                        f"for a height of {height:.2f} m (a body is at most half as deep as it is tall)")


def check_fit(where: str, share_scan: float, coverage: float, mean_scan: float) -> None:
    """After fitting: the body explains the scan, and the scan covers the body (holes allowed)."""
    if share_scan < 0.85 or mean_scan > 0.02:
        raise ScanError(f"{where}: does not look like a body: after fitting, only {100 * share_scan:.0f} % of the "
                        f"scan lies within 2 cm of the fitted body (mean distance {1000 * mean_scan:.0f} mm); "
                        f"expected a whole standing person near the template's pose")
    if coverage < 0.8:
        raise ScanError(f"{where}: covers only {100 * coverage:.0f} % of the fitted body (within 3 cm); expected a "
                        f"whole body with holes a few cm wide (is it a partial scan?)")
