"""One crowd person on a worker: E(x) + identity, moved to meet x, rigged, with optional variants."""

from __future__ import annotations

import os

import numpy as np


def make_person(model, template, x, r, name: str, sex: str):
    """(rigged Template, measured (p,)): the body E(x) + r (K,), moved by the modifier until its
    measured parameters meet x (p,) within modify's --exact tolerances (best iterate otherwise)."""
    from ..method.bodyvector import rebind
    from ..method.modifier import BodyModifier

    shape = model.decode(template, model.predict(np.asarray(x, float)) + np.asarray(r, float))
    if not np.isfinite(shape.points).all():
        from ..errors import ComputationError

        raise ComputationError(f"{name}: the drawn identity gives non-finite points")
    first = rebind(template, shape.points, shape.joints, name=name)
    first = first.replace(info={"sex": sex})
    modifier = BodyModifier(model, template, first, sex)
    # named=set(): every parameter is held at its target, keeping the closest iterate (never fails)
    result = modifier.variant(name, np.asarray(x, float), exact=False, named=set())
    person = result.shape.replace(info={"sex": sex, "crowd": {"drawn": {p: float(v) for p, v in
                                                                         zip(model.parameter_names, x)}}})
    return person, result.measured


def write_person(out, model, template, person, measured, sex, specs, exact: bool, model_path):
    """Write ``person`` to ``out``: a variant asset (original + ``specs``) as `modify` writes, with the
    SD sliders; returns {variant: measured (p,)}."""
    from ..method.modifier import BodyModifier
    from ..usdio.variants import ShapeVariant, sd_sliders, write_variant_asset

    params = model.parameter_names
    modifier = BodyModifier(model, template, person, sex, source=np.asarray(measured, float))
    variants = [ShapeVariant("original", person, params, tuple(measured), tuple(measured), tuple(measured))]
    out_measured = {"original": np.asarray(measured, float)}
    for n, values in specs:
        x = model.parameter_vector(values, base=modifier.source, what=f"--variant {n}")
        model.check_range(x, True, what=f"--variant {n}:")
        v = modifier.variant(n, x, exact=exact, named=set(values))
        variants.append(ShapeVariant(n, v.shape, params, tuple(v.target), tuple(modifier.source), tuple(v.measured),
                                     extra={"requested": [float(q) for q in v.requested], "iterations": v.iterations}))
        out_measured[n] = v.measured
    blend, blend_info = sd_sliders(model.parameters_, model.shape_per_unit(template))
    model_rel = os.path.relpath(os.path.abspath(model_path), os.path.dirname(os.path.abspath(out)))
    write_variant_asset(out, person, variants, default="original", variant_set="bodyShape",
                        blend_shapes=blend, blend_info=blend_info, model_asset=model_rel,
                        info={**dict(person.info), "model": model_rel})
    return out_measured


def person_job(job: dict, loaded) -> dict:
    """Worker side: make and write one person (job: name, x, r, sex, specs, exact, out, model)."""
    from .runner import guarded

    def work():
        from ..atomic import atomic_path

        model, template, _ = loaded
        person, measured = make_person(model, template, job["x"], job["r"], job["name"], job["sex"])
        with atomic_path(job["out"]) as tmp:
            got = write_person(tmp, model, template, person, measured, job["sex"], job["specs"], job["exact"],
                               job["model"])
        return {"measured": {k: [float(q) for q in v] for k, v in got.items()},
                "points": person.points.astype(np.float32) if job.get("return_points") else None}

    return guarded(work)
