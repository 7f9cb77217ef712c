"""Run jobs on Dask: a LocalCluster on loopback or an existing scheduler; results as plain dicts.

A job function runs on a worker, takes its broadcast model as a Dask future argument and returns
``{"status": "ok"|"failed", "seconds", "message", ...}``; it never raises, so one failing job
cannot stop the others.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time

from ..errors import InputError, UsdBodyError


def require_dask():
    """Import dask.distributed, or an InputError saying how to install it."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise InputError("this command needs Dask: pip install 'usdbody[dask]' (dask[distributed])") from None
    return dask.distributed


_LOCK = threading.Lock()


def _has(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, processes: bool = True,
                dashboard: bool = True, say=None):
    """A dask.distributed Client: to ``scheduler`` (an address such as tcp://farm:8786) when given,
    else to a LocalCluster of ``workers`` single-threaded processes listening on 127.0.0.1 only.
    ``dashboard``: print the LocalCluster's dashboard link (a farm's is always printed)."""
    distributed = require_dask()
    say = say or (lambda line: print(line, file=sys.stderr))
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        cluster = None
    else:
        n = workers or max(1, min(os.cpu_count() or 1, 8))
        if n < 1:
            raise InputError(f"--workers {n}: must be at least 1")
        import dask

        from ..threads import worker_env

        # Dask's nanny sets MALLOC_TRIM_THRESHOLD_ for the workers it spawns; any explicit malloc
        # tunable turns off glibc's adaptive mmap threshold, so every large numpy temporary becomes
        # an mmap and fresh page faults, and a modify job ran 1.2-1.4x slower on a worker than in
        # this process. None unsets it (distributed.nanny._get_env_variables).
        with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None, "distributed.worker.profile.enabled": False}):
            cluster = distributed.LocalCluster(
                n_workers=n, threads_per_worker=1, processes=processes,
                **({"host": "127.0.0.1"} if processes else {}),  # threads talk inproc, no sockets
                # a free loopback port either way: Dask serves HTTP even without a dashboard, and a
                # fixed 8787 clashes with a second batch on the same node
                dashboard_address="127.0.0.1:0",
                # one BLAS and one USD thread per worker (usdbody.threads)
                env=worker_env() if processes else None)
        client = distributed.Client(cluster)
    try:
        link = None
        with contextlib.suppress(Exception):
            link = client.dashboard_link if (scheduler or dashboard) else None
        say(f"dask: {len(client.scheduler_info().get('workers', {}))} workers at "
            f"{client.scheduler.address}" + (f"; dashboard {link}" if link else "")
            + (" (needs bokeh: pip install bokeh)" if link and not _has("bokeh") and not scheduler else ""))
        if scheduler:
            slow = set()
            with contextlib.suppress(Exception):  # a worker that cannot answer is not a reason to stop
                for found in client.run(slow_settings).values():
                    slow.update(found)
            if slow:
                found = sorted(slow)
                listed = found[0] if len(found) == 1 else f"{', '.join(found[:-1])} and {found[-1]}"
                say(f"dask: the workers have {listed}, which slow each job "
                    f"(README, \"Many jobs, crowds and large samples\")")
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def slow_settings() -> list:
    """Worker side: which of the defaults that slow a job this process has (Dask's, and USD's
    thread pool; dask_client's LocalCluster turns them off, a farm's workers may not)."""
    import dask

    from ..threads import USD

    found = []
    if os.environ.get(USD) != "1":  # USD's pool would compete with the other workers' jobs
        found.append(f"{USD}={os.environ[USD]}" if os.environ.get(USD) else f"{USD} unset")
    if os.environ.get("MALLOC_TRIM_THRESHOLD_"):
        found.append(f"MALLOC_TRIM_THRESHOLD_={os.environ['MALLOC_TRIM_THRESHOLD_']}")
    if dask.config.get("distributed.worker.profile.enabled", False):
        found.append("distributed.worker.profile.enabled")
    return found


def chunk_sizes(n_jobs: int, n_threads: int) -> list:
    """How many jobs go in each Dask task, in order: guided scheduling, each task half the
    remaining jobs' share per worker thread (at most 8 jobs), so the tasks shrink to single jobs
    at the end of a batch, where a long last task would keep one worker busy while the others idle.

    Dask costs some milliseconds of scheduler and client CPU per task, which on a small machine
    competes with the workers: 40 CPU-bound 70 ms jobs on 2 workers took 1.50 s one per task and
    1.43 s five per task (1.40 s ideal).
    """
    sizes, left = [], n_jobs
    while left > 0:
        sizes.append(min(8, -(-left // (2 * max(1, n_threads)))))
        left -= sizes[-1]
    return sizes


def run_jobs(client, fn, jobs, shared: dict, progress: bool | None = None, desc: str = "jobs",
             content: dict | None = None) -> list:
    """Submit ``fn(job, shared_object)`` per job; returns results in job order.

    shared : {key: object} sent to every worker once (broadcast); job["shared"] names its key.
    content : optional {key: content id} (a digest of the bytes the object was read from). A worker
        that received an object with the same id in an earlier batch keeps using that one, so the
        caches built on it (skinning model, measuring bands, decoder maps) survive from batch to batch.

    Consecutive jobs on the same shared object go to Dask in tasks of :func:`chunk_sizes` jobs; each
    job still has its own result, and a lost worker fails only the jobs of its task.
    """
    from tqdm import tqdm

    distributed = require_dask()
    futures_of = {k: client.scatter(v, broadcast=True, hash=False) for k, v in shared.items()}
    content = content or {}
    chunks = []  # (first job's index, jobs)
    sizes = iter(chunk_sizes(len(jobs), sum(client.nthreads().values())))
    for i, job in enumerate(jobs):
        last = chunks[-1] if chunks else None
        if last is None or len(last[1]) == size or last[1][0].get("shared") != job.get("shared"):
            chunks.append((i, [job]))
            size = next(sizes, 1)
        else:
            last[1].append(job)
    # One map, not a submit per task: the scheduler gets the whole graph in one message.
    stamp = time.time_ns()
    futures = client.map(_call, [fn] * len(chunks), [c for _, c in chunks],
                         [futures_of.get(c[0].get("shared")) for _, c in chunks],
                         [content.get(c[0].get("shared")) for _, c in chunks],
                         key=[f"usdbody-{desc}-{i}-{stamp}" for i, _ in chunks], pure=False, retries=0)
    where = {f.key: chunk for f, chunk in zip(futures, chunks)}
    results = [None] * len(jobs)
    enabled = sys.stderr.isatty() if progress is None else progress
    with tqdm(total=len(jobs), desc=desc, file=sys.stderr, disable=not enabled, leave=False) as bar:
        # with_results: each result arrives with its completion, not through a round trip of its own
        done = distributed.as_completed(futures, with_results=True, raise_errors=False)
        for f, result in done:
            first, group = where[f.key]
            if f.status != "finished":  # a worker lost mid-task, or cancelled (jobs never raise)
                why = f.exception() if f.status == "error" else f.status
                result = [{"status": "failed", "seconds": None, "message": f"worker error: {why}"} for _ in group]
            results[first:first + len(group)] = result
            bar.update(len(group))
    return results


def _call(fn, jobs, shared, content_id):
    """Worker side of :func:`run_jobs`: ``[fn(job, shared) for job in jobs]``, with the worker's
    first copy of ``shared`` when it has seen the same content before."""
    from .cache import interned

    shared = shared if content_id is None else interned(content_id, shared)
    return [fn(job, shared) for job in jobs]


_CONTROLLER = []


def _blas_controller():
    """This process's threadpoolctl controller, made once: ``threadpool_limits`` re-reads
    /proc/self/maps on every call (1-3 ms a job). A BLAS loaded after it reads the environment
    variables that guarded sets first."""
    from threadpoolctl import ThreadpoolController

    with _LOCK:
        if not _CONTROLLER:
            _CONTROLLER.append(ThreadpoolController())
        return _CONTROLLER[0]


def guarded(fn):
    """Call ``fn()`` with one-thread BLAS; a dict of status/seconds/message (never raises)."""
    import warnings

    # threadpoolctl limits the BLAS libraries loaded so far; a job that loads scipy's (register)
    # on a farm worker started without these variables would run it threaded, and threaded
    # OpenBLAS sums in an order that depends on the thread count (as usdbody.cli does).
    from ..threads import blas_env

    os.environ.update(blas_env())
    t0 = time.perf_counter()
    try:
        with _blas_controller().limit(limits=1), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a job's warnings reach the summary through its own result
            extra = fn() or {}
        return {"status": "ok", "seconds": round(time.perf_counter() - t0, 3), "message": "", **extra}
    except UsdBodyError as exc:
        return {"status": "failed", "seconds": round(time.perf_counter() - t0, 3), "message": str(exc)}
    except Exception as exc:  # noqa: BLE001 - an unexpected fault still must not stop the other jobs
        return {"status": "failed", "seconds": round(time.perf_counter() - t0, 3),
                "message": f"internal error: {type(exc).__name__}: {exc}"}
