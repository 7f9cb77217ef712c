"""Timings of the statistics stages on 60 synthetic bodies: grouped PCA, calibration, WLS regression.

Run: python benchmarks/bench_stats.py [--bodies 60] [--vertices 13380] [--joints 53] [--repeat 5]

The body vectors are synthetic (a linear function of fat %, hip/waist ratio
and stature plus individual low-rank variation and noise), sized like the
MakeHuman template, so the numbers measure this code, not the data.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from usdbody.method.calibration import CalibrationWarning, calibrate
from usdbody.method.pca import GroupedPCA
from usdbody.method.regression import fit_parameters, prune
from usdbody.types import BodyVectors


def synthetic(n: int, n_joints: int, n_vertices: int, seed: int = 0) -> tuple:
    """-> (BodyVectors with leading axis n, {parameter: (n,)}) of a skewed sample (corr(fat, stature) ~ -0.6)."""
    rng = np.random.default_rng(seed)
    z = rng.multivariate_normal([0, 0], [[1, -0.6], [-0.6, 1]], size=n)
    params = {
        "fat_percent": 28 + 5 * z[:, 0] + 2 * (np.exp(0.6 * z[:, 0]) - 1),
        "stature_cm": 164 + 6.5 * z[:, 1],
        "hip_waist_ratio": 1.42 + 0.04 * rng.standard_normal(n),
    }
    p = np.column_stack([params[k] for k in ("fat_percent", "hip_waist_ratio", "stature_cm")])
    p = (p - p.mean(axis=0)) / p.std(axis=0)

    def block(count: int, base: float, amplitude: float) -> np.ndarray:
        latent = rng.standard_normal((n, 15)) * 0.7 ** np.arange(15)
        f = count * 3
        x = p @ rng.standard_normal((3, f)) + latent @ rng.standard_normal((15, f))
        return (base + amplitude * (x + 0.01 * rng.standard_normal((n, f)))).reshape(n, count, 3)

    bv = BodyVectors(block(n_joints, 0.0, 0.01), block(n_joints, 1.0, 0.05), block(n_vertices, 0.0, 0.003))
    return bv, params


def timed(label: str, repeat: int, func):
    """Run func `repeat` times, print the best and median wall time, return its last result."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - start)
    print(f"{label:<44} best {min(times) * 1e3:8.1f} ms   median {np.median(times) * 1e3:8.1f} ms")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bodies", type=int, default=60)
    parser.add_argument("--vertices", type=int, default=13380)
    parser.add_argument("--joints", type=int, default=53)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    bv, params = synthetic(args.bodies, args.joints, args.vertices)
    print(f"{args.bodies} bodies, {args.joints} joints, {args.vertices} vertices")

    pca = timed("GroupedPCA.fit", args.repeat, lambda: GroupedPCA().fit(bv))
    coefficients, residual = timed("GroupedPCA.transform", args.repeat, lambda: pca.transform(bv))
    back = timed("GroupedPCA.inverse_transform", args.repeat, lambda: pca.inverse_transform(coefficients, residual))
    print(pca.summary())
    error = max(np.abs(getattr(back, c) - getattr(bv, c)).max() for c in ("translations", "scales", "displacements"))
    print(f"round-trip max |error| in body-vector space: {error:.3g}")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        cal = timed("calibrate (least norm, Cholesky)", args.repeat, lambda: calibrate(params))
    print(cal.summary())
    bounded = timed("calibrate (bounded [0.1, 10])", args.repeat, lambda: calibrate(params, bounds=(0.1, 10)))
    print(bounded.summary())

    y = pca.stack_coefficients(coefficients)
    fit = timed(
        f"fit_wls ({y.shape[1]} responses on 3 parameters)",
        args.repeat,
        lambda: fit_parameters(params, y, bounded.weights, response_names=pca.coefficient_names_),
    )
    timed("prune (alpha 0.05)", args.repeat, lambda: prune(fit, 0.05))
    print(fit.summary(max_responses=6))


if __name__ == "__main__":
    main()
