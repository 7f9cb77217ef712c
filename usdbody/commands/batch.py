"""``usdbody batch``: many modify, synthesize or register jobs from a manifest, run on a Dask cluster."""

from __future__ import annotations

NAME = "batch"
HELP = "run many modify / synthesize / register jobs from a CSV or JSON manifest on Dask (local or a farm)"
DESCRIPTION = """Run one job per manifest row on dask.distributed and write one output per row,
DIR/<name or body stem>.usdc (column `out` picks another name; --format usda for text).

MANIFEST is a CSV file with a header row (or a JSON list of objects with the same keys):
  command   modify, synthesize or register
  model     model asset from `usdbody fit` (register: optional, the shape prior's bodies)
  body      modify: rigged asset, correspondence set, OBJ or PLY; register: the scan
  name      the body's --body name inside a set (and the output's name), or empty
  variants  modify: NAME:param=value,... entries joined by ';'
  ...       any other column is the command's own option: exact, sex, template, source,
            set (synthesize: param=value,...), allow_extrapolation, mesh_scale, ... ;
            flags take true/false; register rows need a template column
Relative paths are taken from the manifest's folder when the file is there.

With no --scheduler a LocalCluster of --workers single-threaded processes runs on this machine,
listening on 127.0.0.1 only. --scheduler ADDRESS uses an existing cluster (dask scheduler and
dask worker, dask-jobqueue, ...); its workers must see the same files at the same paths. Each
model is read once and sent to every worker once. Every output is written atomically and stamped
with a provenance hash (usdbody version, command line, every input's bytes) in its layer's
customLayerData; --resume skips rows whose output exists with the same hash. A failing row is
reported (row, file, message) and the others still run. Exit 0 when every row succeeded, 1 otherwise.

example:
  usdbody batch jobs.csv --workers 4 --out shapes/
  usdbody batch jobs.csv --scheduler tcp://farm-head:8786 --resume --json --out /show/shapes/"""


def add_arguments(p):
    p.add_argument("manifest", metavar="MANIFEST", help="jobs: a .csv (header row) or .json (list of objects)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://farm-head:8786")
    g.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes (default: CPU count, at most 8)")
    p.add_argument("--resume", action="store_true", help="skip rows whose output exists with the same provenance hash")
    p.add_argument("--format", choices=("usdc", "usda"), default="usdc",
                   help="output format: usdc (crate, default: large arrays belong in crate files) or usda (text)")
    p.add_argument("--progress", action="store_true", default=None, help="draw the progress bar even when stderr is not a terminal")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    from ..jsonout import add_json_argument

    add_json_argument(p)



def run(args, client=None) -> int:
    import sys
    import time

    from ..bulk.batch import run_batch
    from ..bulk.manifest import read_rows
    from ..bulk.runner import dask_client

    t0 = time.perf_counter()
    read_rows(args.manifest)  # a missing or malformed manifest fails before a cluster starts
    from .report import output_folder

    out = output_folder(args.out)
    if client is None:
        client = lambda: dask_client(args.scheduler, args.workers)  # noqa: E731 - started only if a job runs
    summary = run_batch(args.manifest, out, client, args.resume, args.progress, "." + args.format)
    seconds = round(time.perf_counter() - t0, 2)
    if args.json:
        from ..jsonout import print_json

        print_json("batch", manifest=str(args.manifest), out=str(out), seconds=seconds, ok=summary["ok"],
                   failed=summary["failed"], skipped=summary["skipped"],
                   jobs=[{k: e.get(k) for k in ("row", "command", "name", "status", "seconds", "output", "file",
                                                "message", "hash", "warnings")} for e in summary["jobs"]])
    else:
        for e in summary["jobs"]:
            if e["status"] == "failed":
                print(f"usdbody batch: {e['file']} row {e['row']} ({e['name']}): {e['message']}", file=sys.stderr)
        print(f"{out}: {summary['ok']} written, {summary['skipped']} skipped, {summary['failed']} failed "
              f"of {len(summary['jobs'])} jobs ({seconds:.1f} s)")
    return 1 if summary["failed"] else 0
