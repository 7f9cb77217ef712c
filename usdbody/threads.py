"""One-thread settings: the environment variables that hold BLAS and USD's work pool to one thread.

Byte-identical outputs need one BLAS thread (threaded OpenBLAS sums in an order that depends on the
thread count). A Dask worker also holds USD's pool to one thread: it runs one job per core, so
USD's threads only compete with the other workers (in one process, a modify job spent 94 ms of
CPU for 85 ms of wall time with them, 81 ms for 82.5 ms without). Imports nothing, so the CLI can
set these before numpy loads.

USD's limit is only ever set through the environment, before pxr loads: in usd-core 26.11,
``Work.SetConcurrencyLimit(1)`` called after the pool has run leaves one of its threads spinning
at 100 % of a core for the life of the process.
"""

import os

BLAS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
USD = "PXR_WORK_THREAD_LIMIT"


def blas_env() -> dict:
    """{variable: "1"} for every BLAS thread variable."""
    return {k: "1" for k in BLAS}


def worker_env() -> dict:
    """The environment a job-per-core worker process starts with: one BLAS thread and one USD
    thread (a limit already in this environment is kept), without the banner Tf prints to stdout
    for an overridden setting."""
    return {**blas_env(), USD: os.environ.get(USD) or "1", "TF_ENV_SETTING_ALERTS_ENABLED": "0"}
