"""Launchers: run a list of jobs (one picklable function over picklable arguments) on this
machine's processes, on a Ray cluster, or on SLURM through submitit, yielding each result as it
arrives.

    local            a process pool of ``workers`` (default: the CPU count), kept for the
                     launcher's later runs (``close`` ends it)
    ray              one Ray task per job (``num_cpus`` each, ``max_retries``): ``address`` a
                     running cluster (``ray start --head``; "auto"), or None for a local Ray
    slurm            one submitit job per job (``partition``, ``time_min``, ``cpus``); ``local``
                     runs them through submitit's LocalExecutor (tests, a workstation)

Ray and submitit are the ``scale`` extra (``pip install 'task-compiler[scale]'``); without them
the launcher says so. Whatever a job writes must go to a filesystem every worker sees (the
cache, the bundles, the runs), and each job must be safe to run twice: a job that dies is run
again (Ray's retries, a relaunched sweep).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from task_compiler.constants import LAUNCHERS  # noqa: F401 - named once there, read (and re-exported) here
from task_compiler.errors import TaskCompilerError


def _need(module: str, launcher: str) -> None:
    try:
        __import__(module)
    except ImportError:
        raise TaskCompilerError(f"--launcher {launcher} needs {module}", fix="pip install 'task-compiler[scale]' (ray and submitit)") from None


def _worker_init(parent: int) -> None:
    """A pool worker that dies with the driver (kill -9 included: ``workers.die_with_parent``),
    with its BLAS / OpenMP thread pools at one thread, as Ray's workers (num_cpus=1): a forked
    worker keeps the parent's (one per core), and N workers x N threads on N cores made each
    compile 55 % slower (bench/bench_scale.py: local pool 102.7 s, 65.7 s at one thread)."""
    from task_compiler.workers import die_with_parent

    die_with_parent(parent)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"  # for libraries loaded from here on
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)  # for those already loaded


@dataclass
class Local:
    workers: int | None = None
    name: str = "local"
    _pool: ProcessPoolExecutor | None = field(default=None, init=False, repr=False, compare=False)

    def run(self, fn: Callable[[Any], Any], jobs: list) -> Iterator[tuple[Any, Any]]:
        if self._pool is None:  # one pool for every run (workers keep their imports and caches)
            self._pool = ProcessPoolExecutor(self.workers or os.cpu_count() or 1, initializer=_worker_init, initargs=(os.getpid(),))
        try:
            futs = {self._pool.submit(fn, j): j for j in jobs}
            for f in as_completed(futs):
                yield futs[f], f.result()
        except BrokenProcessPool:  # a worker died: the next run starts a new pool
            self.close()
            raise

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def __enter__(self) -> Local:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class Ray:
    address: str | None = None
    num_cpus: float = 1.0
    max_retries: int = 3
    local_cpus: int | None = None  # a local Ray's CPUs (None: all)
    name: str = "ray"

    def run(self, fn: Callable[[Any], Any], jobs: list) -> Iterator[tuple[Any, Any]]:
        _need("ray", "ray")
        import ray

        if not ray.is_initialized():
            if not self.address:  # a local Ray's workers at the driver's priority, as the local pool's (Ray nices them to 15)
                os.environ.setdefault("RAY_worker_niceness", "0")
            kw = {"address": self.address} if self.address else {"num_cpus": self.local_cpus}
            ray.init(**kw, log_to_driver=False, include_dashboard=False)
        remote = ray.remote(num_cpus=self.num_cpus, max_retries=self.max_retries, retry_exceptions=False)(fn)
        refs = {remote.remote(j): j for j in jobs}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                yield refs[r], ray.get(r)


@dataclass
class Slurm:
    folder: Path
    partition: str | None = None
    time_min: int = 24 * 60
    cpus: int = 1
    local: bool = False
    name: str = "slurm"

    def run(self, fn: Callable[[Any], Any], jobs: list) -> Iterator[tuple[Any, Any]]:
        _need("submitit", "slurm")
        import submitit

        folder = Path(self.folder) / "submitit" / "%j"
        if self.local:
            ex = submitit.LocalExecutor(folder=folder)
            ex.update_parameters(timeout_min=self.time_min, cpus_per_task=self.cpus)
        else:
            ex = submitit.AutoExecutor(folder=folder, cluster="slurm")
            ex.update_parameters(timeout_min=self.time_min, cpus_per_task=self.cpus, **({"slurm_partition": self.partition} if self.partition else {}))
        submitted = [(ex.submit(fn, j), j) for j in jobs]
        while submitted:
            for job, j in list(submitted):
                if job.done():
                    submitted.remove((job, j))
                    yield j, job.result()
            time.sleep(0.5)


def make_launcher(name: str, *, workers: int | None = None, address: str | None = None, num_cpus: float = 1.0, folder: Path | None = None, partition: str | None = None, time_min: int = 24 * 60):
    """The launcher ``name`` (see the module docstring)."""
    if name == "local":
        return Local(workers)
    if name == "ray":
        _need("ray", "ray")
        return Ray(address, num_cpus, local_cpus=workers)
    if name in ("slurm", "slurm-local"):
        _need("submitit", "slurm")
        return Slurm(folder or Path("."), partition, time_min, max(1, int(num_cpus)), local=name == "slurm-local")
    raise TaskCompilerError(f"launcher '{name}' unknown", fix=f"--launcher {' | '.join(LAUNCHERS)}")
