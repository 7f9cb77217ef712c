"""Rebuild sample_assets/scans/anna.ply: a scan-like mesh of a held-back MakeHuman woman (not in the sample sets).

The body is woman 0 of seed 777 (the sample sets use seeds 1 and 2), remeshed at 8 mm with a
voxel remesh and Taubin smoothing, with 0.7 mm noise, no soles, a 3.5 cm hole, shuffled vertices,
turned to a random heading and put at a random place on the floor (usdbody.registration.synthetic).
Byte for byte reproducible. Needs scikit-image (the test extra).

Run from the repository root:  python tools/build_sample_scan.py
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_assets"
OUT = SAMPLE / "scans" / "anna.ply"
SEED = 777


def build(out: Path = OUT) -> Path:
    import trimesh

    from usdbody.makehuman.source import MakeHumanSource
    from usdbody.makehuman.population import sample_population
    from usdbody.registration.synthetic import make_scan
    from usdbody.usdio import skel as skel_io

    template = skel_io.read_template(SAMPLE / "template.usda")
    body = sample_population(MakeHumanSource(SAMPLE / "makehuman"), 1, "female", SEED, template=template).points[0]
    v, f, _, _ = make_scan(body, template.face_vertex_counts, template.face_vertex_indices,
                           np.random.default_rng(SEED), pitch=0.008)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = trimesh.exchange.ply.export_ply(trimesh.Trimesh(v.astype(np.float32), f, process=False),
                                           encoding="binary", include_attributes=False)
    out.write_bytes(data)
    return out


if __name__ == "__main__":
    print(build(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
