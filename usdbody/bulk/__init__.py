"""Work past one process: batch jobs and crowds on a Dask cluster (``usdbody batch``, ``usdbody crowd``)."""
