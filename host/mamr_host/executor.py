"""Where batches run: this machine's cores (the default) or an existing Dask cluster.

One small interface, chosen by URL as the links and mocap sources are: ``local`` (or nothing)
runs work items on a process pool with one worker per core (``local:N`` for N workers,
``local:1`` in this process), ``dask://HOST:PORT`` sends them to the scheduler of a running
``distributed`` cluster (the optional ``dask`` extra). No scheduling of our own: the process
pool and Dask decide who runs what; results always come back in the order of the items.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

from .errors import UserError

log = logging.getLogger(__name__)

#: ``progress(done, total)`` in the caller's units (items weighted by ``weights``).
Progress = Callable[[int, int], None]


def _in_order(finished, n: int, weights: Sequence[int] | None,
              progress: Progress | None) -> list:
    """The results of ``finished`` ((item index, result) as items finish) in item order,
    reporting ``progress`` with the items weighted by ``weights`` (default 1 each)."""
    weights = list(weights or [1] * n)
    total, done = sum(weights), 0
    results: list = [None] * n
    for i, result in finished:
        results[i] = result
        done += weights[i]
        if progress:
            progress(done, total)
    return results


class LocalExecutor:
    """Work items on ``jobs`` worker processes of this machine (1: in this process)."""

    def __init__(self, jobs: int | None = None) -> None:
        self.jobs = jobs or os.cpu_count() or 1
        if self.jobs < 1:
            raise UserError(f"local executor: expected >= 1 worker, found {self.jobs}")

    @property
    def workers(self) -> int:
        return self.jobs

    def map(self, fn: Callable, items: Sequence, progress: Progress | None = None,
            weights: Sequence[int] | None = None) -> list:
        if self.jobs == 1 or len(items) <= 1:
            return _in_order(((i, fn(item)) for i, item in enumerate(items)), len(items),
                             weights, progress)
        ctx = multiprocessing.get_context("spawn" if os.name == "nt" else "fork")
        with ProcessPoolExecutor(max_workers=min(self.jobs, len(items)), mp_context=ctx) as pool:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            return _in_order(((futures[f], f.result()) for f in as_completed(futures)),
                             len(items), weights, progress)

    def close(self) -> None:
        pass


class DaskExecutor:
    """Work items on an existing ``distributed`` cluster, reached through its scheduler."""

    def __init__(self, address: str) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise UserError("--executor dask://...: the 'distributed' package is not installed "
                            "(pip install 'mamr[dask]')") from None
        try:
            self.client = Client(address, timeout=10)
        except OSError as exc:
            raise UserError(f"--executor: no Dask scheduler at {address}: {exc}") from None
        log.info("dask executor: %s", self.client)

    @property
    def workers(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def map(self, fn: Callable, items: Sequence, progress: Progress | None = None,
            weights: Sequence[int] | None = None) -> list:
        from distributed import as_completed as dask_completed

        # pure=False: two equal items are two runs (a seed may repeat on purpose).
        futures = self.client.map(fn, list(items), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        return _in_order(((index[f.key], f.result()) for f in dask_completed(futures)),
                         len(items), weights, progress)

    def close(self) -> None:
        self.client.close()


def check_url(url: str) -> tuple[str, object]:
    """("local", workers or None) or ("dask", "tcp://HOST:PORT") of an executor URL."""
    url = url.strip()
    if url == "local":
        return "local", None
    if url.startswith("local:"):
        n = url.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise UserError(f"--executor {url!r}: expected local:N with N >= 1 workers")
        return "local", int(n)
    if url.startswith("dask://"):
        host, sep, port = url[len("dask://"):].rpartition(":")
        if not host or not sep or not port.isdigit():
            raise UserError(f"--executor {url!r}: expected dask://HOST:PORT")
        return "dask", f"tcp://{host}:{port}"
    raise UserError(f"--executor {url!r}: expected local, local:N or dask://HOST:PORT")


def make_executor(url: str | None = None):
    """``local`` / ``local:N`` / ``dask://HOST:PORT`` (None: local on all cores)."""
    kind, arg = check_url(url or "local")
    return LocalExecutor(arg) if kind == "local" else DaskExecutor(arg)
