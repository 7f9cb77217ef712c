"""``usdbody batch``: many modify / synthesize jobs from a manifest, on Dask, resumable."""

from __future__ import annotations

import json
import os
from pathlib import Path

from .manifest import Job, file_digest, job_of, provenance, read_rows


def plan(manifest, out_dir, resume: bool = False, suffix: str = ".usdc") -> tuple:
    """(jobs, models, skipped): every manifest row as a Job (error set when it cannot run, digest
    when it can); models maps a model key to (model path, template path, read_model's result or
    None, content id: the digests of the model's and template's bytes) for the broadcast, so the
    model is read once; skipped holds the rows whose outputs are finished, under --resume."""
    from ..usdio.model import read_model

    out_dir = Path(out_dir)
    base = Path(manifest).resolve().parent
    rows = read_rows(manifest)
    jobs = [job_of(r, i + 1, base, suffix) for i, r in enumerate(rows)]
    seen = {}
    for j in jobs:
        if j.error is None and j.output in seen:
            j.error = f"output {j.output} is also row {seen[j.output]}'s; give the rows distinct names"
        seen.setdefault(j.output, j.row)
    digests, refs, models = {}, {}, {}
    for j in jobs:
        if j.error:
            continue
        try:
            if j.command == "register":
                j.digest = provenance(j, None, digests)  # its template is a column (an input already)
                continue
            if j.template is None:
                if j.model not in refs:
                    refs[j.model] = read_model(j.model)
                template = refs[j.model][1]
            else:
                template = j.template
            j.digest = provenance(j, str(template) if template else None, digests)
        except OSError as exc:
            j.error = f"{exc.filename}: {exc.strerror}" if exc.filename else str(exc)
            continue
        except Exception as exc:  # noqa: BLE001 - reported as the row's failure
            j.error = str(exc)
            continue
        key = (os.path.abspath(j.model), j.template and os.path.abspath(j.template))
        if key not in models:
            content = file_digest(j.model, digests) + (file_digest(str(template), digests) if template else "")
            models[key] = (j.model, j.template, refs.get(j.model), content)
    skipped = set()
    if resume:
        from ..usdio.provenance import read_stamp

        for j in jobs:
            if j.error is None:
                s = read_stamp(out_dir / j.output)
                if s is not None and s.get("hash") == j.digest:
                    skipped.add(j.row)
    return jobs, models, skipped


def load_shared(models: dict) -> dict:
    """{key: (model, template, template path)} read once on the client, to broadcast."""
    from ..commands.modify import load_model_and_template

    return {k: load_model_and_template(m, t, read) for k, (m, t, read, _) in models.items()}


def _key(job: Job):
    """The broadcast model a job uses, or None (register reads its own shape prior)."""
    if job.command == "register":
        return None
    return (os.path.abspath(job.model), job.template and os.path.abspath(job.template))


def run_job(job: dict, loaded) -> dict:
    """Worker side: run one row's command through its library entry point, output written atomically
    and stamped with the provenance hash."""
    from .runner import guarded

    def work():
        import importlib

        from ..atomic import atomic_path
        from ..usdio.provenance import stamp, stamping
        from .cache import preloaded
        from .capture import captured
        from .manifest import command_parser

        final = Path(job["out_dir"]) / job["output"]
        parser = command_parser(job["command"])
        mod = importlib.import_module(f"..commands.{job['command']}", __package__)
        from ..usdio import holding_layers

        with atomic_path(final) as tmp, holding_layers():
            args = parser.parse_args(job["argv"] + ["--out", tmp, "--json"])
            import contextlib

            slot = preloaded(job["model"], job["template"], loaded) if loaded is not None else contextlib.nullcontext()
            fields = {"hash": job["digest"], "command": job["command"], "row": job["row"], "name": job["name"]}
            with slot, captured() as (out, err), stamping(tmp, fields) as stamped:
                rc = mod.run(args)
            if rc:
                from ..errors import ComputationError

                raise ComputationError(f"{job['command']} exited {rc}: {err.getvalue().strip()}")
            if not stamped["done"]:  # written without save_layer
                stamp(tmp, fields)
        doc = json.loads(out.getvalue())
        warnings = [w for v in doc.get("variants", []) for w in v.get("warnings", [])] + list(doc.get("warnings", []))
        return {"warnings": warnings}

    return guarded(work)


def run_batch(manifest, out_dir, client, resume: bool = False, progress=None, suffix: str = ".usdc") -> dict:
    """Plan and run a manifest on ``client`` (a dask Client, or a callable returning a context manager
    that yields one, entered only when some job needs to run); the summary {"jobs": [...], "ok",
    "failed", "skipped"}."""
    out_dir = Path(out_dir)
    jobs, models, skipped = plan(manifest, out_dir, resume, suffix)
    runnable = [j for j in jobs if j.error is None and j.row not in skipped]
    shared = load_shared({_key(j): models[_key(j)] for j in runnable if _key(j) is not None})
    keys = {k: f"model{i}" for i, k in enumerate(shared)}
    from .runner import run_jobs

    payload = [{"row": j.row, "command": j.command, "name": j.name, "output": j.output, "argv": j.argv,
                "model": j.model, "template": j.template, "digest": j.digest, "out_dir": str(out_dir),
                "shared": keys.get(_key(j))} for j in runnable]
    results = []
    if payload:
        import contextlib

        with (client() if callable(client) else contextlib.nullcontext(client)) as c:
            results = run_jobs(c, run_job, payload, {keys[k]: v for k, v in shared.items()}, progress, "batch",
                               content={keys[k]: models[k][3] for k in shared})
    by_row = {p["row"]: r for p, r in zip(payload, results)}
    summary = []
    for j in jobs:
        entry = {"row": j.row, "command": j.command, "name": j.name, "output": str(out_dir / j.output),
                 "hash": j.digest}
        if j.error is not None:
            entry.update(status="failed", seconds=None, message=j.error)
        elif j.row in skipped:
            entry.update(status="skipped", seconds=0.0, message="output exists with the same provenance hash")
        else:
            entry.update(by_row[j.row])
        entry["file"] = str(manifest)
        summary.append(entry)
    count = {s: sum(1 for e in summary if e["status"] == s) for s in ("ok", "failed", "skipped")}
    return {"jobs": summary, **count}
