"""The worker plugin of the campaign's own LocalCluster (orchestrator.campaign.executor.make_client).

A module of its own: it imports dask's distributed, which the campaign's command line imports on the
thread that starts the cluster (in parallel with its checks), not when it starts.
"""
from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin


class QuickWorkerExit(WorkerPlugin):
    """On the workers of the campaign's own LocalCluster: once a worker is closed, its process ends at once.

    A worker that flew runs holds FMU instances and compiled kernels; the interpreter's teardown of
    them after the worker has closed took 2-3.5 s per worker (measured: from the worker's exit
    handlers to the process's end; 0.1 s without), which the user waits for at the end of every
    campaign. At exit, after the exit handlers registered since the worker started, the worker
    removes the unpacked files of its reused instances (:func:`~orchestrator.campaign.runners.end_worker_process`)
    and ends with ``os._exit(0)``: nothing is lost, the results are stored by the parent. Only a worker
    closed by its nanny (this plugin's teardown) ends so; not registered on a cluster of ``--scheduler``.
    """

    name = "orchestrator-campaign-quick-exit"

    def setup(self, worker) -> None:
        import atexit

        from orchestrator.campaign import runners

        atexit.register(runners.end_worker_process)

    def teardown(self, worker) -> None:
        from orchestrator.campaign import runners

        runners.WORKER_CLOSED.set()
