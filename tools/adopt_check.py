"""Acceptance check of adopt-template on the Blender studio rig (tests/fixtures/rig/char_rig.usdc).

Adopts the rig through the bundled MakeHuman template and reports:
  1. measurements of the adopted rig against the template it came from (stature, girths, fat %);
  2. joints: held-back MakeHuman bodies (seed 5150, both sexes) mapped onto the rig's topology and
     rigged with the adopted template, against MakeHuman's rig rules for the original joints;
  3. modification: a model fitted on the sample women transferred onto the rig; held-back women
     (seed 4242, as tools/heldback_check.py) at weight 0.1-0.3, mapped onto the rig, modified toward
     their own 0.7-0.9 twin's measured parameters: RMS vertex error to the twin against unchanged.

Run from the repository root:  python tools/adopt_check.py [N_JOINT_BODIES] [N_PAIRS]
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_assets"
RIG = ROOT / "tests" / "fixtures" / "rig" / "char_rig.usdc"
JOINT_SEED = 5150
PAIR_SEED = 4242


def rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def adopted(work: Path):
    """(adopted template path, transferred women path) made by the CLI in ``work``."""
    from usdbody.cli import main

    tpl, women = work / "char_template.usda", work / "char_female.usdc"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["adopt-template", str(RIG), "--sex", "female", "--out", str(tpl)]) == 0
        assert main(["transfer", str(SAMPLE / "examples_female.usdc"), "--to", str(tpl), "--out", str(women)]) == 0
    return tpl, women


def measurements(tpl: Path) -> dict:
    from usdbody.method.anthropometry import measure
    from usdbody.method.landmarks import template_landmarks
    from usdbody.usdio import skel as skel_io

    ref = skel_io.read_template(SAMPLE / "template.usda")
    t = skel_io.read_template(tpl)
    a = measure(t.points, t.face_vertex_counts, t.face_vertex_indices, "female", template_landmarks(t)).as_records()[0]
    b = measure(ref.points, ref.face_vertex_counts, ref.face_vertex_indices, "female").as_records()[0]
    return {k: (a[k], b[k], 100 * (a[k] - b[k]) / b[k]) for k in a if k.endswith("_cm") or k == "fat_percent"}


def joint_errors(tpl: Path, n: int, seed: int = JOINT_SEED):
    """(errors (b, m_matched) metres, names) for held-back bodies of both sexes."""
    from usdbody.commands.rig import rig_loaded
    from usdbody.makehuman.source import MakeHumanSource
    from usdbody.makehuman.population import sample_population
    from usdbody.usdio import skel as skel_io
    from usdbody.usdio.bodies import LoadedBody
    from usdbody.usdio.surface_map import read_surface_maps

    source = MakeHumanSource(SAMPLE / "makehuman")
    ref = skel_io.read_template(SAMPLE / "template.usda")
    t = skel_io.read_template(tpl)
    maps = read_surface_maps(tpl)
    matches = dict(t.info["joint_matches"])
    rig_j = [t.rig.joint_names.index(r) for r in matches]
    ref_j = [ref.rig.joint_names.index(f) for f in matches.values()]
    errs = []
    for k, sex in enumerate(("female", "male")):
        bodies = sample_population(source, n, sex, seed + k, template=ref)
        on_rig = maps.from_reference(bodies.points)
        for i in range(len(bodies)):
            rigged = rig_loaded(t, LoadedBody(f"b{i}", sex, on_rig[i]))
            errs.append(np.linalg.norm(rigged.rig.bind_positions[rig_j] - bodies.reference_joints[i][ref_j], axis=1))
    return np.array(errs), list(matches)


def modification(tpl: Path, women: Path, n: int, seed: int = PAIR_SEED, fit_args=()) -> np.ndarray:
    """(n, 2) RMS errors (metres) to the heavier twin: unchanged, modified. fit_args: extra `fit` options."""
    from usdbody.cli import main
    from usdbody.commands.rig import rig_loaded
    from usdbody.makehuman.source import MakeHumanSource
    from usdbody.makehuman.population import body_from_provenance, sample_population
    from usdbody.method.modifier import BodyModifier, measure_params
    from usdbody.usdio import skel as skel_io
    from usdbody.usdio.bodies import LoadedBody
    from usdbody.usdio.model import read_model
    from usdbody.usdio.surface_map import read_surface_maps

    source = MakeHumanSource(SAMPLE / "makehuman")
    ref = skel_io.read_template(SAMPLE / "template.usda")
    t = skel_io.read_template(tpl)
    maps = read_surface_maps(tpl)
    with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()):
        mp = Path(d) / "m.usdc"
        assert main(["fit", "--template", str(tpl), "--examples", str(women), *fit_args, "--out", str(mp)]) == 0
        model = read_model(mp)[0]
    people = sample_population(source, n, "female", seed, skew=0.0, template=ref)
    rng = np.random.default_rng(seed)
    rows = []
    for i, prov in enumerate(people.provenance):
        lo, hi = rng.uniform(0.1, 0.3), rng.uniform(0.7, 0.9)
        a = maps.from_reference(body_from_provenance(source, prov, weight=lo))
        b = maps.from_reference(body_from_provenance(source, prov, weight=hi))
        x_b = measure_params(model, t, b, "female")
        mod = BodyModifier(model, t, rig_loaded(t, LoadedBody(f"p{i}", "female", a)), "female")
        rows.append((rms(a, b), rms(mod.shape_for(x_b).points, b)))
    return np.array(rows)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    n_joint = int(argv[0]) if argv else 20
    n_pairs = int(argv[1]) if len(argv) > 1 else 20
    with tempfile.TemporaryDirectory() as d:
        tpl, women = adopted(Path(d))
        print("measurements, adopted rig vs the sample template (cm; fat %):")
        for k, (a, b, pct) in measurements(tpl).items():
            print(f"  {k:<14} {a:8.2f} {b:8.2f}  {pct:+.2f} %")
        e, names = joint_errors(tpl, n_joint)
        print(f"joints on {len(e)} held-back bodies (seeds {JOINT_SEED}, {JOINT_SEED + 1}) mapped onto the rig, "
              f"{len(names)} matched joints: mean {1e3 * e.mean():.2f} mm, p95 {1e3 * np.percentile(e, 95):.2f} mm, "
              f"worst {1e3 * e.max():.2f} mm ({names[int(np.argmax(e.max(axis=0)))]})")
        no_root = [i for i, n in enumerate(names) if not n.endswith("Root")]
        print(f"  without the unweighted Root: mean {1e3 * e[:, no_root].mean():.2f} mm, "
              f"p95 {1e3 * np.percentile(e[:, no_root], 95):.2f} mm")
        for label, extra in (("default model", ()), ("--method linear (the paper's)", ("--method", "linear"))):
            r = modification(tpl, women, n_pairs, fit_args=extra)
            print(f"modification ({label}), {len(r)} held-back women (seed {PAIR_SEED}) on the rig's topology: "
                  f"unchanged {1e3 * r[:, 0].mean():.2f} mm, modified {1e3 * r[:, 1].mean():.2f} mm, ratio "
                  f"{r[:, 1].mean() / r[:, 0].mean():.3f}; better on {int(np.sum(r[:, 1] < r[:, 0]))}/{len(r)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
