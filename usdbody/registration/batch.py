"""Many scans at once: worker processes, results in input order, a failing scan reported by name."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import UsdBodyError

_SHARED = {}


@dataclass(frozen=True, eq=False)
class Job:
    """One scan to register: name, points (s, 3) metres Y-up, triangles (f, 3), optional landmark pairs."""

    name: str
    points: np.ndarray
    triangles: np.ndarray
    landmarks: tuple | None = None
    where: str = ""  # how errors name the scan (default: name)


def _template_state(t) -> dict:
    """A template as plain arrays (Template.info is a mappingproxy, which does not pickle)."""
    reg = t.joint_regressor
    return {"points": np.asarray(t.points), "counts": np.asarray(t.face_vertex_counts),
            "indices": np.asarray(t.face_vertex_indices), "paths": t.rig.joint_paths, "parents": np.asarray(t.rig.parents),
            "bind": np.asarray(t.rig.bind_transforms), "rest": np.asarray(t.rig.rest_transforms),
            "ji": np.asarray(t.joint_indices), "jw": np.asarray(t.joint_weights), "name": t.name,
            "reg": None if reg is None else (np.asarray(reg.indices), np.asarray(reg.weights))}


def _template_from_state(d):
    from ..types import JointRegressor, Rig, Template

    rig = Rig(d["paths"], d["parents"], d["bind"], d["rest"])
    reg = None if d["reg"] is None else JointRegressor(*d["reg"])
    return Template(d["points"], d["counts"], d["indices"], None, rig, d["ji"], d["jw"], name=d["name"],
                    joint_regressor=reg)


def _init(template, prior, settings, hints=None):
    from threadpoolctl import threadpool_limits

    if isinstance(template, dict):
        template = _template_from_state(template)

    # One BLAS thread per worker: the same bytes as a serial run, and no oversubscription.
    _SHARED["limits"] = threadpool_limits(limits=1)
    _SHARED.update(template=template, prior=prior, settings=settings, hints=dict(hints or {}))


def _run(job: Job):
    from .register import register_surface

    try:
        return job.name, register_surface(_SHARED["template"], job.points, job.triangles, _SHARED["prior"],
                                          settings=_SHARED["settings"], landmarks=job.landmarks,
                                          where=job.where or job.name, **_SHARED["hints"])
    except UsdBodyError as exc:
        return job.name, exc


def register_many(template, jobs, prior, settings=None, n_jobs: int = 1, progress=None, hints=None) -> list:
    """[(name, Registration or the UsdBodyError that scan raised)] in the order of ``jobs``.

    n_jobs : worker processes (1 runs in this process) ; progress : callable(name) after each scan.
    hints : keyword arguments for register_surface's error hints (mesh_scale, mesh_up).
    Errors other than UsdBodyError (bugs) propagate.
    """
    from .register import RegistrationSettings

    settings = settings or RegistrationSettings()
    jobs = list(jobs)
    results = {}
    if n_jobs <= 1 or len(jobs) <= 1:
        _init(template, prior, settings, hints)
        try:
            for job in jobs:
                name, res = _run(job)
                results[name] = res
                if progress:
                    progress(name)
        finally:
            _SHARED.clear()
    else:
        import concurrent.futures
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")  # no fork of a process that holds USD's threads
        with concurrent.futures.ProcessPoolExecutor(max_workers=min(n_jobs, len(jobs)), mp_context=ctx,
                                                    initializer=_init,
                                                    initargs=(_template_state(template), prior, settings, hints)) as pool:
            futures = [pool.submit(_run, job) for job in jobs]
            for fut in concurrent.futures.as_completed(futures):
                name, res = fut.result()
                results[name] = res
                if progress:
                    progress(name)
    return [(job.name, results[job.name]) for job in jobs]
