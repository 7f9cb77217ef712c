"""Coarse placement of a standing scan: floor, horizontal centre and candidate headings about the up axis."""

from __future__ import annotations

import numpy as np


def heading_rotation(theta: float) -> np.ndarray:
    """(3, 3) rotation by ``theta`` radians about +Y (column vectors)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def footprint_axis(points: np.ndarray, weights: np.ndarray | None = None) -> tuple:
    """The horizontal principal axis of a point set and how elongated the footprint is.

    Returns (angle of the major axis in the XZ plane, atan2(z, x)), ratio of major to minor SD).
    """
    xz = points[:, [0, 2]]
    w = np.ones(len(points)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    mu = w @ xz
    d = xz - mu
    cov = (d * w[:, None]).T @ d
    evals, evecs = np.linalg.eigh(cov)
    major = evecs[:, 1]
    return float(np.arctan2(major[1], major[0])), float(np.sqrt(evals[1] / max(evals[0], 1e-12)))


def candidate_placements(scan_points: np.ndarray, scan_weights: np.ndarray, model_points: np.ndarray,
                         n_headings: int = 2) -> list:
    """Rigid maps model -> scan, (R, t) with ``scan ~ R @ model + t``, one per candidate heading.

    The model's shoulder line (its footprint's major axis) is turned onto the scan's, in both
    directions (facing either way), and with ``n_headings=4`` also at right angles. Floors
    (lowest points) and footprint centres are matched.
    """
    a_scan, _ = footprint_axis(scan_points, scan_weights)
    a_model, _ = footprint_axis(model_points)
    c_scan = np.average(scan_points, axis=0, weights=scan_weights)
    c_model = model_points.mean(axis=0)
    out = []
    steps = (0.0, np.pi) if n_headings == 2 else (0.0, np.pi, 0.5 * np.pi, 1.5 * np.pi)
    for extra in steps:
        # R turns the model's axis direction onto the scan's: rotation about Y by -(a_scan - a_model)
        # in the atan2(z, x) convention, since heading_rotation(theta) maps angle phi to phi - theta.
        r = heading_rotation(a_model - a_scan + extra)
        t = np.zeros(3)
        moved = model_points @ r.T
        t[[0, 2]] = c_scan[[0, 2]] - (c_model @ r.T)[[0, 2]]
        t[1] = scan_points[:, 1].min() - moved[:, 1].min()
        out.append((r, t))
    return out
