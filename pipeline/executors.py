"""Where a run's jobs run: this machine's pool (``--executor local``) or a Dask cluster (``dask``).

A job is one call of a plain module-level function on one item (a sample task, a sweep run); it
starts one fresh ``sample`` process (pipeline/runner.py) and returns what it made.  Both
executors hand back ``(item, result, error)`` as jobs finish, ``error`` a line that says why a job
made no result.

Dask: ``--scheduler ADDRESS`` joins a running cluster; ``--cluster local|ssh|slurm`` starts one
from the config file (pipeline/cluster_config.py) and closes it at the end.  A job whose worker
dies is run again elsewhere (Dask's ``allowed-failures``, 3 by default); a job that raises
(storage unreachable) is retried ``TASK_RETRIES`` times; a sample that fails is a result, not an
error, so it runs once.  A config file's sample resources (``cores``, ``GPU``) are Dask resources:
a worker runs as many GPU samples at once as it has GPU slots.  ``distributed`` and
``dask_jobqueue`` are imported on use: the command line and Blender's registration do not pay
for them.
"""

from __future__ import annotations

import logging
import os
import sys
import uuid
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from ..common.errors import UserError
from . import cluster_config
from .cluster_config import ClusterConfig
from .runner import run_sample, stop_running

EXECUTORS = ("local", "dask")
CLUSTERS = ("local", "ssh", "slurm")
DEFAULT_TIMEOUT_S = 7200.0  # a sample process running longer is stopped: a stuck Blender, not a slow one
TASK_RETRIES = 2  # a job that raised (not a failed sample: that is a result) is run again this often


@dataclass(frozen=True)
class ExecutorOptions:
    kind: str = "local"
    workers: int = 1  # local: processes at a time; dask --cluster local without a config file: worker processes
    scheduler: str | None = None
    cluster: str | None = None
    config: ClusterConfig = field(default_factory=ClusterConfig)
    timeout_s: float | None = None  # --sample-timeout; else the config file's, else DEFAULT_TIMEOUT_S

    @classmethod
    def from_arguments(cls, executor: str = "local", workers: int = 1, scheduler: str | None = None,
                       cluster: str | None = None, config_path: Path | None = None,
                       timeout_s: float | None = None) -> ExecutorOptions:
        if not 1 <= workers <= 64:
            raise UserError(f"{workers} is not allowed; allowed: 1 to 64 workers", field="--workers")
        if timeout_s is not None and not timeout_s > 0:
            raise UserError(f"{timeout_s:g} is not allowed; allowed: seconds > 0", field="--sample-timeout")
        if executor == "local" and (scheduler or cluster or config_path):
            flag = "--scheduler" if scheduler else "--cluster" if cluster else "--cluster-config"
            raise UserError(f"{flag} needs --executor dask; allowed: --executor dask {flag} ...", field=flag)
        if executor == "dask" and bool(scheduler) == bool(cluster):
            raise UserError("--executor dask needs one of --scheduler ADDRESS or --cluster local|ssh|slurm",
                            field="--scheduler")
        if cluster in ("ssh", "slurm") and config_path is None:
            raise UserError(f"--cluster {cluster} needs --cluster-config FILE (its hosts or its jobs' resources)",
                            field="--cluster-config")
        config = cluster_config.load(config_path)
        if cluster == "ssh" and len(config.hosts) < 2:
            raise UserError("ssh.hosts names fewer than 2 hosts; allowed: the scheduler's host, then the workers'",
                            field="--cluster-config")
        return cls(executor, workers, scheduler, cluster, config, timeout_s)

    def sample_timeout_s(self) -> float:
        return self.timeout_s or self.config.timeout_s or DEFAULT_TIMEOUT_S

    def describe(self) -> str:
        if self.kind == "local":
            return f"{self.workers} local process{'es' if self.workers > 1 else ''}"
        return f"dask scheduler {self.scheduler}" if self.scheduler else f"dask {self.cluster} cluster"


def open_executor(options: ExecutorOptions, say=print):
    """The executor for ``options``, to use in a ``with`` block; ``say`` prints a line (the dashboard's address)."""
    return DaskExecutor(options, say) if options.kind == "dask" else LocalExecutor(options.workers)


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class LocalExecutor:
    """Threads that each wait on one ``sample`` process; Ctrl-C stops those processes."""

    def __init__(self, workers: int):
        self.pool = ThreadPoolExecutor(max_workers=workers)
        self.futures = []
        self.dashboard = None

    def __enter__(self) -> LocalExecutor:
        return self

    def run(self, function, items: list, key=str):
        futures = {self.pool.submit(function, item): item for item in items}
        self.futures = list(futures)
        for future in as_completed(futures):
            try:
                yield futures[future], future.result(), None
            except Exception as exc:  # a bug in the job shows as that job's failure, the run goes on
                yield futures[future], None, one_line(exc)

    def __exit__(self, kind, value, traceback) -> None:
        if kind is not None:
            for future in self.futures:
                future.cancel()
            stop_running()  # each sample removes its staging folder on SIGTERM
        self.pool.shutdown(wait=True)


class DaskExecutor:
    """A Dask client on a scheduler: joined (``--scheduler``) or started here (``--cluster``)."""

    def __init__(self, options: ExecutorOptions, say=print):
        self.options = options
        self.say = say
        self.cluster = self.client = None
        self.futures = []
        self.dashboard = None

    def __enter__(self) -> DaskExecutor:
        os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "warning")  # before the import: workers inherit it
        try:
            from distributed import Client  # deferred: see the module docstring
        except ImportError:
            raise UserError(f"Dask is not installed for {sys.executable}; allowed: --executor local, or install "
                            "requirements.txt's distributed there", field="--executor") from None

        try:
            if self.options.scheduler:
                self.client = Client(self.options.scheduler, timeout="30s")
            else:
                logging.getLogger("distributed.deploy.spec").setLevel(logging.ERROR)  # the error below says it
                self.cluster = start_cluster(self.options)
                self.client = Client(self.cluster)
        except (OSError, TimeoutError, RuntimeError) as exc:  # SpecCluster's "Cluster failed to start: ..."
            self.__exit__(None, None, None)
            what = f"reach {self.options.scheduler}" if self.options.scheduler else f"start the {self.options.cluster} cluster"
            raise UserError(f"cannot {what} ({one_line(exc)})",
                            field="--scheduler" if self.options.scheduler else "--cluster") from None
        self.dashboard = self.client.dashboard_link
        self.say(f"dask: {len(self.client.scheduler_info()['workers'])} workers now, dashboard {self.dashboard}")
        return self

    def run(self, function, items: list, key=str):
        from distributed import KilledWorker, as_completed as dask_completed

        resources = self.options.config.sample_resources()
        run_id = uuid.uuid4().hex[:8]  # a joined scheduler may hold another run's keys
        futures = {self.client.submit(function, item, key=f"{key(item)}-{run_id}", pure=False,
                                      retries=TASK_RETRIES, resources=resources): item for item in items}
        self.futures = list(futures)
        for future in dask_completed(self.futures):
            item = futures[future]
            try:
                yield item, future.result(), None
            except KilledWorker:
                yield item, None, "its worker died each time it ran it (Dask KilledWorker)"
            except Exception as exc:
                yield item, None, one_line(exc)
            future.release()

    def __exit__(self, kind, value, traceback) -> None:
        if self.client is not None:
            if kind is not None and self.futures:
                self.client.cancel(self.futures, force=True)
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()  # its workers go, and with them (Linux) the samples they ran


def start_cluster(options: ExecutorOptions):
    """A Dask cluster of the config file's workers, each declaring its cores and GPU slots as resources."""
    config = options.config
    if options.cluster == "local":
        from distributed import LocalCluster

        return LocalCluster(n_workers=config.workers or options.workers, threads_per_worker=config.slots(),
                            processes=True, resources=config.worker_resources(), dashboard_address=":0")
    worker = {"nthreads": config.slots(), "resources": config.worker_resources()}
    if options.cluster == "ssh":
        import warnings

        from distributed import SSHCluster

        warnings.filterwarnings("ignore", message="DSA is deprecated")  # asyncssh's import; nothing a user can act on
        # SSHCluster reads the scheduler's and workers' addresses from their INFO log lines: a node that
        # logs less (this client's quiet setting, which the nodes inherit, or their own Dask config)
        # would leave it waiting for ever.  The variable outranks both.
        python = f"env DASK_LOGGING__DISTRIBUTED=info {config.python or sys.executable}"
        return SSHCluster(list(config.hosts), worker_options=worker | {"n_workers": config.workers or 1},
                          scheduler_options={"dashboard_address": ":8787"}, remote_python=python)
    cluster = slurm_cluster(config)
    # Adaptive at a fixed size: a job whose allocation ends is replaced (a plain scale() leaves it gone).
    cluster.adapt(minimum_jobs=config.workers or 1, maximum_jobs=config.workers or 1)
    return cluster


def slurm_cluster(config: ClusterConfig):
    """SLURM jobs of one worker each, with the config file's cores, memory, walltime and GPU slots;
    no job is submitted until the cluster is scaled."""
    from dask_jobqueue import SLURMCluster

    resources = ",".join(f"{k}={v:g}" for k, v in config.worker_resources().items())
    return SLURMCluster(cores=config.worker_cores or config.sample_cores, processes=1, memory=config.job_memory(),
                        walltime=config.walltime, queue=config.queue, account=config.account,
                        job_extra_directives=list(config.directives), python=config.python,
                        worker_extra_args=["--resources", resources])  # its cores limit the samples at a time


def run_samples(runs: list[tuple[list[str], Path]], options: ExecutorOptions, desc: str,
                show_progress: bool = True) -> list[dict | str]:
    """``sample ARGS --out FOLDER`` for every run (a finished folder is reused), on ``options``'
    executor: each run's metrics, or the line that says why it made none, in the order of ``runs``.
    On a cluster the folders must be on a filesystem every worker shares."""
    jobs = [(tuple(args), str(Path(folder).absolute()), options.sample_timeout_s()) for args, folder in runs]
    results: dict[str, dict | str] = {}
    with tqdm(total=len(jobs), desc=desc, unit="run", disable=None if show_progress else True) as bar:
        with open_executor(options, say=lambda line: bar.write(line, file=sys.stderr)) as pool:
            for job, metrics, error in pool.run(reuse_or_run, jobs, key=_run_key):
                results[job[1]] = error if error else metrics
                bar.update(1)
    return [results[folder] for _, folder, _ in jobs]


def reuse_or_run(job: tuple[tuple[str, ...], str, float]) -> dict | str:
    """A worker's half of ``run_samples``: one run, or its finished folder."""
    args, folder, timeout_s = job
    return run_sample(list(args), Path(folder), timeout_s, reuse=True)


def _run_key(job) -> str:
    return "run-" + "-".join(Path(job[1]).parts[-2:])
