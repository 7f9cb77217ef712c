"""Large-sample fit: body vectors spilled to disk in chunks, PCA by blocked subspace iteration.

Memory is bounded by the chunk (plus (n, l) and (f, l) sketches, l ≈ 2 × the component cap), not by
N × features: each pass reads the spilled (n, f) rows of a group chunk by chunk with plain file reads
(no memory map, so the page cache is not counted in this process's RSS).

The PCA of each group is the one :class:`usdbody.method.pca.GroupedPCA` fits (unweighted, divisor n − 1,
components by explained variance, capped, sign-oriented), computed by randomised subspace iteration
(Halko, Martinsson & Tropp 2011, alg. 4.4) on the centred data, iterated until the kept singular
values change by less than 1e-12 relative between iterations. Then the kept components agree with
the in-memory SVD to about (σ_{l+1}/σ_k)^(2q) — round-off in practice — and so does E(x).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import scipy.linalg

from ..method.pca import COMPONENTS, GroupedPCA, _n_keep, _orient, check_groups, flatten, _NULL

TOL = 1e-12
MAX_ITER = 40


class ChunkStore:
    """Rows of several (n, f_g) float64 arrays appended chunk by chunk to raw files in ``folder``."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.widths, self.n = {}, 0

    def append(self, arrays: dict) -> None:
        m = None
        for name, a in arrays.items():
            a = np.ascontiguousarray(a, dtype=np.float64)
            self.widths.setdefault(name, a.shape[1])
            m = a.shape[0]
            with open(self.folder / f"{name}.f64", "ab") as f:
                f.write(a.tobytes())
        self.n += m or 0

    def chunks(self, name: str, size: int):
        """Yield (start, (m, f) rows) of group ``name``, ``size`` rows at a time."""
        f_g = self.widths[name]
        with open(self.folder / f"{name}.f64", "rb") as f:
            for start in range(0, self.n, size):
                m = min(size, self.n - start)
                buf = np.empty((m, f_g))
                f.readinto(memoryview(buf).cast("B"))
                yield start, buf


def _orth(a: np.ndarray) -> np.ndarray:
    return scipy.linalg.qr(a, mode="economic", check_finite=False)[0]


def group_pca(store: ChunkStore, name: str, variance: float, cap, chunk: int, seed: int = 0) -> dict:
    """One group's PCA from its spilled rows: {mean (f,), components (k, f), explained_variance (k,),
    explained_variance_ratio (k,), n_components, total_variance, iterations}."""
    n, f = store.n, store.widths[name]
    mean = np.zeros(f)
    for _, x in store.chunks(name, chunk):
        mean += x.sum(axis=0)
    mean /= n
    total = 0.0
    for _, x in store.chunks(name, chunk):
        total += float(np.sum((x - mean) ** 2))
    total /= n - 1
    rank_cap = min(n, f)
    want = min(rank_cap, cap if cap is not None else rank_cap)
    l = min(rank_cap, max(2 * want, want + 10))
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((f, l))

    def times(z):  # (X − mean) z, (n, l)
        y = np.empty((n, z.shape[1]))
        mz = mean @ z
        for s, x in store.chunks(name, chunk):
            y[s:s + len(x)] = x @ z - mz
        return y

    def t_times(q):  # (X − mean)ᵀ q, (f, l)
        out = np.zeros((f, q.shape[1]))
        for s, x in store.chunks(name, chunk):
            out += x.T @ q[s:s + len(x)]
        return out - np.outer(mean, q.sum(axis=0))

    q = _orth(times(z))
    previous, iterations = None, 0
    while True:
        b = t_times(q).T  # (l, f) = Qᵀ (X − mean)
        iterations += 1
        if l >= rank_cap == n or iterations >= MAX_ITER:
            break  # Q spans every row: exact already
        # the convergence test needs only the singular values: those of the small (l, l) Gram
        singular = np.sqrt(np.clip(np.linalg.eigvalsh(b @ b.T)[::-1], 0, None))
        k_now = max(1, min(want, int(np.sum(singular > _NULL * singular[0])) if singular[0] > 0 else 1))
        if previous is not None and np.all(np.abs(singular[:k_now] - previous[:k_now]) <= TOL * singular[0]):
            break
        previous = singular
        q = _orth(times(_orth(b.T)))
    _, singular, vt = scipy.linalg.svd(b, full_matrices=False, check_finite=False)
    if singular.size == 0 or singular[0] == 0:
        singular, vt = singular[:0], np.zeros((0, f))
    rank = int(np.sum(singular > _NULL * singular[0])) if singular.size else 0
    var = singular[:rank] ** 2 / (n - 1)
    ratio = var / total if total > 0 else var
    k = _n_keep(ratio, variance, cap)
    return {"mean": mean, "components": _orient(vt[:k]), "explained_variance": var[:k],
            "explained_variance_ratio": ratio[:k], "n_components": k, "total_variance": total,
            "iterations": iterations}


def chunked_pca(store: ChunkStore, counts: dict, groups, variance: float, cap, chunk: int) -> GroupedPCA:
    """A fitted GroupedPCA (the attributes GroupedPCA.fit sets) from the spilled groups."""
    pca = GroupedPCA(groups, variance, cap)
    groups, variance, cap = pca._check_params()
    pca.means_, pca.components_ = {}, {}
    pca.explained_variance_, pca.explained_variance_ratio_ = {}, {}
    pca.n_components_, pca.total_variance_, pca.n_features_, pca.iterations_ = {}, {}, {}, {}
    for g in groups:
        r = group_pca(store, g.name, variance, cap, chunk)
        pca.means_[g.name], pca.components_[g.name] = r["mean"], r["components"]
        pca.explained_variance_[g.name] = r["explained_variance"]
        pca.explained_variance_ratio_[g.name] = r["explained_variance_ratio"]
        pca.n_components_[g.name], pca.total_variance_[g.name] = r["n_components"], r["total_variance"]
        pca.n_features_[g.name], pca.iterations_[g.name] = store.widths[g.name], r["iterations"]
    pca.groups_, pca.n_samples_, pca.counts_ = groups, store.n, dict(counts)
    pca.coefficient_names_ = tuple(f"{g.name}:{i}" for g in groups for i in range(pca.n_components_[g.name]))
    return pca


def coefficients(store: ChunkStore, pca: GroupedPCA, chunk: int) -> np.ndarray:
    """(n, K) stacked coefficients of the spilled bodies (as GroupedPCA.transform + stack)."""
    parts = []
    for g in pca.groups_:
        c = np.empty((store.n, pca.n_components_[g.name]))
        for s, x in store.chunks(g.name, chunk):
            c[s:s + len(x)] = (x - pca.means_[g.name]) @ pca.components_[g.name].T
        parts.append(c)
    return np.concatenate(parts, axis=1)


def fit_chunked(model, template, chunks, chunk: int = 200, progress=None, folder=None, check=True):
    """Fit ``model`` (a BodyShapeModel, unfitted) on bodies arriving as BodySet chunks; returns it.

    chunks : iterable of (BodySet, where) — e.g. :func:`usdbody.usdio.example_chunks.iter_chunks`;
    each chunk is checked (the plausibility guard), measured and decomposed, then dropped.
    """
    from ..method.anthropometry import MEASUREMENT_FIELDS, measure
    from ..method.landmarks import template_landmarks
    from ..method.bodyvector import decompose
    from ..plausibility import check_body, check_measurements

    say = progress or (lambda step: None)
    model._check_parameters()
    groups = check_groups(model.groups)
    landmarks = template_landmarks(template)  # an adopted template measures with its own
    values = {f: [] for f in MEASUREMENT_FIELDS}
    names, sexes, counts = [], [], None
    with tempfile.TemporaryDirectory(dir=folder, prefix="usdbody-fit-") as tmp:
        store = ChunkStore(tmp)
        say("reading, measuring and decomposing")
        for bodies, where in chunks:
            if check:
                for name, pts in zip(bodies.names, bodies.points):
                    check_body(pts, f"{where}:{name}", reference=template.points)
            m = measure(bodies.points, template.face_vertex_counts, template.face_vertex_indices,
                        bodies.sexes, landmarks, names=bodies.names)
            if check:
                check_measurements(m, [f"{where}:{n}" for n in bodies.names])
            for f in MEASUREMENT_FIELDS:
                values[f].append(np.asarray(m.column(f), dtype=np.float64))
            bv = decompose(template, bodies.points)
            counts = {c: getattr(bv, c).shape[-2] for c in COMPONENTS}
            store.append(flatten(bv, groups))
            names += list(bodies.names)
            sexes += list(bodies.sexes)
        from ..errors import ParameterError

        if len(names) < len(model.parameters) + 2:
            raise ParameterError(f"{len(names)} examples for {len(model.parameters)} parameters; need at least "
                                 f"{len(model.parameters) + 2}")
        say("PCA")
        pca = chunked_pca(store, counts, groups, model.variance, model.max_components, chunk)
        c = coefficients(store, pca, chunk)
    model.landmarks_ = landmarks
    return model.fit_coefficients(template, pca, c, {f: np.concatenate(v) for f, v in values.items()},
                                  names, sexes, progress)
