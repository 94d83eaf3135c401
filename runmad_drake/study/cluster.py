"""Where many solves run: a Dask cluster (``dask.distributed``).

* default: a ``LocalCluster`` on this machine, one single-threaded worker process per
  solve (each solve uses one core: MUMPS with one BLAS thread);
* ``scheduler="tcp://host:8786"``: an existing cluster's scheduler;
* ``kind="slurm"`` (or ``"pbs"``, ``"sge"``): workers started as batch jobs through
  ``dask-jobqueue``, with the settings of :class:`JobQueueSettings` (or Dask's own
  ``jobqueue`` configuration file where a setting is not given).

Workers need only the installed package. Each worker process builds the model once; the
compiled dynamics library is cached per machine and written under a temporary name and
renamed (``dynamics.multibody``), so workers that start at once never share a half-written
file.
"""

from __future__ import annotations

import logging
import os
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from runmad_drake.constants import JOBQUEUE_KINDS

#: Environment of every worker process: one BLAS/OpenMP thread per solve.
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Most local workers by default (the parallel random starts' default, at most 4).
MAX_DEFAULT_STARTS = 4


def default_workers(limit: int | None = None) -> int:
    """This machine's cores (``os.cpu_count``, at least 1), at most ``limit``."""
    n = max(1, os.cpu_count() or 1)
    return n if limit is None else max(1, min(n, int(limit)))


@dataclass
class JobQueueSettings:
    """Workers as batch jobs (``dask-jobqueue``); ``None`` leaves a setting to Dask's
    ``jobqueue`` configuration (``~/.config/dask/jobqueue.yaml``).

    Attributes:
        kind: ``"slurm"``, ``"pbs"`` or ``"sge"``.
        queue: partition / queue name.
        account: project to charge.
        cores: cores per job; the job runs as many single-threaded worker processes.
        memory: memory per job, e.g. ``"16GB"``.
        walltime: e.g. ``"02:00:00"``.
        jobs: how many jobs to start.
        job_extra: further batch directives, e.g. ``["--constraint=intel"]``.
    """

    kind: str = "slurm"
    queue: str | None = None
    account: str | None = None
    cores: int | None = None
    memory: str | None = None
    walltime: str | None = None
    jobs: int = 1
    job_extra: list[str] = field(default_factory=list)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the field for a bad setting."""
        if self.kind not in JOBQUEUE_KINDS:
            raise ValueError(f"cluster kind must be one of {JOBQUEUE_KINDS}, got {self.kind!r}")
        if self.cores is not None and (not isinstance(self.cores, int) or self.cores < 1):
            raise ValueError(f"cluster cores must be an integer >= 1, got {self.cores!r}")
        if not isinstance(self.jobs, int) or self.jobs < 1:
            raise ValueError(f"cluster jobs must be an integer >= 1, got {self.jobs!r}")


def jobqueue_cluster(settings: JobQueueSettings):
    """The ``dask-jobqueue`` cluster object (no job submitted until it is scaled):
    ``cores`` single-threaded worker processes per job, this interpreter on the nodes,
    the workers' environment :data:`WORKER_ENV`."""
    settings.validate()
    import dask_jobqueue

    cls = {
        "slurm": dask_jobqueue.SLURMCluster,
        "pbs": dask_jobqueue.PBSCluster,
        "sge": dask_jobqueue.SGECluster,
    }[settings.kind]
    kwargs: dict[str, Any] = {
        "python": sys.executable,
        "job_script_prologue": [f"export {k}={v}" for k, v in WORKER_ENV.items()],
    }
    if settings.cores is not None:
        kwargs.update(cores=settings.cores, processes=settings.cores)
    for name in ("queue", "account", "memory", "walltime"):
        value = getattr(settings, name)
        if value is not None:
            kwargs[name] = value
    if settings.job_extra:
        kwargs["job_extra_directives"] = list(settings.job_extra)
    return cls(**kwargs)


@contextmanager
def open_client(
    workers: int | None = None,
    scheduler: str | None = None,
    jobqueue: JobQueueSettings | None = None,
    worker_env: dict[str, str] | None = None,
):
    """A ``distributed.Client`` for the duration of the ``with`` block; closes what it
    started (the local cluster's worker processes stop with it).

    Args:
        workers: local worker processes (default :func:`default_workers`).
        scheduler: address of an existing scheduler (then nothing is started).
        jobqueue: start the workers as batch jobs instead.
        worker_env: more environment variables of local workers (e.g. the model cache).
    """
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler is not None:
        client = Client(scheduler)
    elif jobqueue is not None:
        cluster = jobqueue_cluster(jobqueue)
        cluster.scale(jobs=jobqueue.jobs)
        client = Client(cluster)
    else:
        cluster = LocalCluster(
            n_workers=workers or default_workers(),
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # a free port: several studies on one machine
            silence_logs=logging.ERROR,
            env={**WORKER_ENV, **(worker_env or {})},
        )
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _has_dashboard() -> bool:
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


def dashboard_address(client) -> str | None:
    """The Dask dashboard's address, or ``None`` where it is not available (``bokeh`` not
    installed)."""
    return client.dashboard_link if _has_dashboard() else None


def worker_pids(client) -> dict[str, int]:
    """``{worker address: pid}`` of the cluster's worker processes."""
    return client.run(os.getpid)


def require_single_thread(what: str) -> None:
    """Raise ``RuntimeError`` when this Dask worker runs more than one task at a time:
    ``what`` (a solve, a study's task) keeps per-process state (the problem built, the
    captured output)."""
    from distributed import get_worker

    try:
        threads = get_worker().state.nthreads
    except ValueError:  # not on a worker: called directly, one at a time
        return
    if threads != 1:
        raise RuntimeError(
            f"{what} needs single-threaded Dask workers (dask worker --nthreads 1); this one "
            f"has {threads} threads"
        )


def stop_tasks(client, futures) -> list[str]:
    """Cancel ``futures`` and restart the workers that are running one of them (their
    processes end: a running solve cannot be interrupted inside a process). Returns the
    restarted workers' addresses."""
    futures = [f for f in futures if not f.done()]
    if not futures:
        return []
    keys = {f.key for f in futures}
    busy = [w for w, running in client.processing().items() if keys & set(running)]
    client.cancel(futures, force=True)
    if busy:
        done = client.restart_workers(busy, timeout=60, raise_for_error=False)
        failed = [w for w, status in (done or {}).items() if status != "OK"]
        if failed:  # e.g. a worker without a nanny: it goes on until its solve ends
            logging.getLogger(__name__).warning("could not restart workers %s", failed)
    return busy
