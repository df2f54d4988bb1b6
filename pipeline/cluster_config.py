"""The cluster config file (``--cluster-config FILE``, TOML): what one sample needs, what a worker has.

::

    [sample]
    cores = 2            # CPU cores one sample uses: a worker runs cores(worker) // cores(sample) at a time
    memory = "4GiB"      # memory one sample needs (a SLURM job asks for it times the samples it runs)
    gpus = 0             # GPU slots one sample takes: a Dask resource named GPU
    timeout_s = 3600     # a sample process running longer is stopped and recorded as failed

    [workers]
    count = 4            # worker processes: local, on this machine; ssh, per host; slurm, jobs (one worker each)
    cores = 8            # cores of each worker
    gpus = 1             # GPU slots of each worker
    memory = "32GiB"     # memory of each worker (default: the sample's times the samples it runs)
    python = "/opt/venv/bin/python"   # ssh and slurm: the Python on the nodes that has rebar_synth

    [ssh]
    hosts = ["head", "node1", "node2"]   # the first runs the scheduler, the others the workers

    [slurm]
    walltime = "04:00:00"
    queue = "gpu"
    account = "proj42"
    directives = ["--gres=gpu:1"]        # extra #SBATCH lines

Every key is optional; ``[sample]`` and ``[workers]`` hold for every cluster kind.  With
``--scheduler`` (workers started by hand) the file says what those workers were started with:
``dask worker ADDRESS --resources "cores=8,GPU=1"``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

from ..common.errors import UserError

FIELD = "--cluster-config"


@dataclass(frozen=True)
class ClusterConfig:
    sample_cores: int = 1
    sample_memory: str = "4GiB"
    sample_gpus: int = 0
    timeout_s: float | None = None
    workers: int | None = None
    worker_cores: int | None = None
    worker_gpus: int = 0
    worker_memory: str | None = None
    python: str | None = None
    hosts: tuple[str, ...] = ()
    walltime: str = "02:00:00"
    queue: str | None = None
    account: str | None = None
    directives: tuple[str, ...] = ()
    from_file: bool = False  # the file declares the workers' resources, so tasks may ask for them

    def slots(self) -> int:
        """Samples one worker runs at a time."""
        return max(1, (self.worker_cores or self.sample_cores) // self.sample_cores)

    def worker_resources(self) -> dict[str, float]:
        resources = {"cores": float(self.worker_cores or self.sample_cores)}
        return resources | ({"GPU": float(self.worker_gpus)} if self.worker_gpus else {})

    def sample_resources(self) -> dict[str, float] | None:
        """What a task asks of its worker: only where the file declared the workers' resources."""
        if not self.from_file:
            return None
        return {"cores": float(self.sample_cores)} | ({"GPU": float(self.sample_gpus)} if self.sample_gpus else {})

    def job_memory(self) -> str:
        if self.worker_memory:
            return self.worker_memory
        number = "".join(c for c in self.sample_memory if c.isdigit() or c == ".")
        return f"{float(number) * self.slots():g}{self.sample_memory[len(number):]}"


# (table, key) -> field, and the type each value must have
_KEYS = {("sample", "cores"): ("sample_cores", int), ("sample", "memory"): ("sample_memory", str),
         ("sample", "gpus"): ("sample_gpus", int), ("sample", "timeout_s"): ("timeout_s", (int, float)),
         ("workers", "count"): ("workers", int), ("workers", "cores"): ("worker_cores", int),
         ("workers", "gpus"): ("worker_gpus", int), ("workers", "memory"): ("worker_memory", str),
         ("workers", "python"): ("python", str), ("ssh", "hosts"): ("hosts", list),
         ("slurm", "walltime"): ("walltime", str), ("slurm", "queue"): ("queue", str),
         ("slurm", "account"): ("account", str), ("slurm", "directives"): ("directives", list)}
_POSITIVE = ("sample_cores", "timeout_s", "workers", "worker_cores")
_NOT_NEGATIVE = ("sample_gpus", "worker_gpus")


def load(path: Path | None) -> ClusterConfig:
    """The file's settings over the defaults; None: the defaults (one sample per worker thread)."""
    if path is None:
        return ClusterConfig()
    try:
        document = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise UserError(f"cannot read '{path}' ({exc.strerror})", field=FIELD) from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"'{path}' is not TOML ({exc})", field=FIELD) from None
    values = {"from_file": True}
    for table, entries in document.items():
        if not isinstance(entries, dict):
            raise UserError(f"'{table}' is not a table; allowed: [sample], [workers], [ssh], [slurm]", field=FIELD)
        for key, value in entries.items():
            if (table, key) not in _KEYS:
                allowed = ", ".join(f"{t}.{k}" for t, k in _KEYS)
                raise UserError(f"{table}.{key} is not a setting; allowed: {allowed}", field=FIELD)
            name, kind = _KEYS[table, key]
            if not isinstance(value, kind) or isinstance(value, bool):
                raise UserError(f"{table}.{key} = {value!r} has the wrong type; allowed: {_type_name(kind)}",
                                field=FIELD)
            values[name] = tuple(str(v) for v in value) if isinstance(value, list) else value
    config = ClusterConfig(**values)
    _check(config)
    return config


def _type_name(kind) -> str:
    return {int: "a whole number", str: "a string", list: "a list of strings"}.get(kind, "a number")


def _check(config: ClusterConfig) -> None:
    table_of = {name: f"{t}.{k}" for (t, k), (name, _) in _KEYS.items()}
    for field in fields(config):
        value = getattr(config, field.name)
        if value is None:
            continue
        if field.name in _POSITIVE and value <= 0 or field.name in _NOT_NEGATIVE and value < 0:
            raise UserError(f"{table_of[field.name]} = {value} is not allowed; allowed: "
                            f"{'> 0' if field.name in _POSITIVE else '>= 0'}", field=FIELD)
    if config.worker_cores is not None and config.worker_cores < config.sample_cores:
        raise UserError(f"workers.cores = {config.worker_cores} is less than sample.cores = {config.sample_cores}; "
                        "allowed: a worker with at least one sample's cores", field=FIELD)
    if config.sample_gpus and config.worker_gpus < config.sample_gpus:
        raise UserError(f"workers.gpus = {config.worker_gpus} is less than sample.gpus = {config.sample_gpus}; "
                        "allowed: workers with the GPU slots a sample takes", field=FIELD)
