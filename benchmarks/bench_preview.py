"""Times usdbody.render.preview.render_views on 6 body variants x 2 views (plain script, prints timings).

Uses the MakeHuman base mesh (``$USDBODY_MAKEHUMAN`` or the vendored sample_assets/makehuman) when
present, otherwise a generated lumpy sphere of the same triangle budget.
Run: python benchmarks/bench_preview.py [OUT.png]
"""

from __future__ import annotations

import os
from pathlib import Path
import sys
import time

import numpy as np

from usdbody.render.preview import PreviewBody, render_views, write_png

N_BODY = 13380  # MakeHuman body vertices; the rest are helpers


def load_makehuman_obj(path: str) -> tuple:
    """Body points (n, 3) metres and faces (counts, indices) of the MakeHuman base.obj."""
    verts, counts, indices = [], [], []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                verts.append([float(v) for v in line.split()[1:4]])
            elif line.startswith("f "):
                face = [int(tok.split("/")[0]) - 1 for tok in line.split()[1:]]
                if max(face) < N_BODY:
                    counts.append(len(face))
                    indices.extend(face)
    pts = np.array(verts[:N_BODY]) * 0.1  # MakeHuman units are decimetres
    pts[:, 1] -= pts[:, 1].min()
    return pts, np.array(counts), np.array(indices)


def sphere_mesh(n_lat: int = 90, n_lon: int = 150) -> tuple:
    """A UV sphere of ~2 * n_lat * n_lon triangles: points (n, 3), quad faces (counts, indices)."""
    th = np.linspace(0, np.pi, n_lat + 1)
    ph = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    pts = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_lat), np.arange(n_lon), indexing="ij")
    a = i * n_lon + j
    b = i * n_lon + (j + 1) % n_lon
    quads = np.stack([a, a + n_lon, b + n_lon, b], -1).reshape(-1, 4)
    pts = pts * [0.25, 0.9, 0.15] + [0, 0.9, 0]
    return pts, np.full(len(quads), 4), quads.ravel()


def variants(pts: np.ndarray) -> list:
    """Six PreviewBody variants: widths and heights scaled about the body's vertical axis."""
    out = []
    for label, wide, tall in [("base", 1, 1), ("thin", 0.85, 1), ("heavy", 1.3, 1),
                              ("short", 1, 0.88), ("tall", 1, 1.12), ("heavy tall", 1.3, 1.12)]:
        out.append(PreviewBody(label, pts * [wide, tall, wide]))
    return out


def main() -> None:
    root = os.environ.get("USDBODY_MAKEHUMAN", str(Path(__file__).resolve().parents[1] / "sample_assets" / "makehuman"))
    obj = os.path.join(root, "3dobjs", "base.obj")
    if os.path.exists(obj):
        pts, counts, idx = load_makehuman_obj(obj)
        source = obj
    else:
        pts, counts, idx = sphere_mesh()
        source = "generated sphere"
    bodies = variants(pts)
    n_tri = int((counts - 2).sum())
    print(f"mesh: {source}: {len(pts)} vertices, {n_tri} triangles; {len(bodies)} bodies x 2 views")
    for ss in (1, 2):
        wall, cpu = np.inf, np.inf
        for _ in range(3):
            t0, c0 = time.perf_counter(), time.process_time()
            img = render_views(bodies, counts, idx, supersample=ss)
            wall = min(wall, time.perf_counter() - t0)
            cpu = min(cpu, time.process_time() - c0)
        print(f"render_views supersample={ss}: {wall:.3f} s wall, {cpu:.3f} s CPU (best of 3), "
              f"image {img.shape[1]}x{img.shape[0]}")
    t0 = time.perf_counter()
    out = sys.argv[1] if len(sys.argv) > 1 else "/tmp/bench_preview.png"
    write_png(out, img)
    print(f"write_png: {time.perf_counter() - t0:.3f} s -> {out} ({os.path.getsize(out)} bytes)")


if __name__ == "__main__":
    main()
