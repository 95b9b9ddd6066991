"""The executor every study runs its cases on: local processes by default, or a Dask
distributed client (``--dask ADDRESS`` or ``--dask local``), both behind the
``concurrent.futures`` interface. A case that raises is recorded as an error and never
stops the study; results are handed over as cases finish.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import sys
from typing import Any, Callable, Iterator, Sequence

from ..errors import ConfigError


@contextlib.contextmanager
def make_executor(dask: str | None = None, max_workers: int = 2) -> Iterator[cf.Executor]:
    """A ``concurrent.futures`` executor: local processes, or a Dask client's executor.

    Args:
        dask: None for a ProcessPoolExecutor; "local" for a Dask LocalCluster of
            ``max_workers`` single-threaded worker processes; else a scheduler address.
        max_workers: local worker processes.
    """
    if dask is None:
        import multiprocessing

        # spawn: workers start clean (no inherited threads or Pinocchio state)
        with cf.ProcessPoolExecutor(max_workers=max_workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            yield pool
        return
    try:
        from distributed import Client, LocalCluster
    except ModuleNotFoundError:
        raise ConfigError("--dask needs the 'distributed' package (pip install 'biped5[dask]')") from None
    if dask == "local":
        cluster = LocalCluster(n_workers=max_workers, threads_per_worker=1, dashboard_address=None)
        client = Client(cluster)
    else:
        cluster, client = None, Client(dask)
    try:
        yield dask_executor(client)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def dask_executor(client) -> cf.Executor:
    """The ``concurrent.futures`` face of a Dask client (calls are not cached: pure=False)."""
    return client.get_executor(pure=False)


def run_parallel(fn: Callable[[Any], dict], items: Sequence, executor: cf.Executor | None,
                 on_result: Callable[[dict], None] | None = None, progress: bool = True,
                 error_record: Callable[[Any, str], dict] | None = None, desc: str = "runs") -> list[dict]:
    """Map ``fn`` over ``items`` on ``executor`` (in this process if None), results in
    completion order; ``on_result`` is called on each as it arrives. A future that raises
    (e.g. a dead worker) becomes ``error_record(item, message)``. On KeyboardInterrupt the
    pending work is cancelled and the interrupt re-raised (results so far already passed
    to ``on_result``)."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(items), unit="run", desc=desc, file=sys.stderr)
    results = []

    def take(record: dict) -> None:
        results.append(record)
        if on_result is not None:
            on_result(record)
        if bar is not None:
            bar.update(1)

    def failed(item, error: BaseException) -> dict:
        message = f"{type(error).__name__}: {error}"
        return error_record(item, message) if error_record else {"item": repr(item), "error": message}

    try:
        if executor is None:
            for item in items:
                try:
                    take(fn(item))
                except Exception as error:
                    take(failed(item, error))
            return results
        futures = {executor.submit(fn, item): item for item in items}
        try:
            for future in cf.as_completed(futures):
                try:
                    take(future.result())
                except Exception as error:
                    take(failed(futures[future], error))
        except BaseException:
            for future in futures:
                future.cancel()
            raise
        return results
    finally:
        if bar is not None:
            bar.close()
