"""Dask (``dask.distributed``) as a back-end of sweeps; imported only when asked for.

The trailing underscore keeps this module from shadowing the ``dask`` package.
``pip install loadcap[dask]`` installs it.

Workers rebuild the robot from the task description, so every worker must see the same
files: an example-robot-data robot (``[robot] name = "ur5"``) works anywhere loadcap is
installed; a task with ``[robot] urdf = ...`` needs that absolute path on every worker.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import uuid
from collections.abc import Iterator

from ..errors import InputError


def _distributed():
    try:
        import distributed
    except ImportError as exc:
        raise InputError(
            f"Dask is not installed ({exc}); install it with: pip install loadcap[dask]"
        ) from None
    return distributed


def is_client(executor) -> bool:
    """True for a ``dask.distributed.Client`` (without importing Dask for anything else)."""
    if not type(executor).__module__.startswith("distributed"):
        return False
    return isinstance(executor, _distributed().Client)


@contextlib.contextmanager
def connect(scheduler: str, timeout_s: float = 10.0) -> Iterator:
    """A client of the running Dask scheduler at ``scheduler`` (``tcp://host:8786``)."""
    distributed = _distributed()
    try:
        client = distributed.Client(scheduler, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"cannot reach the Dask scheduler at {scheduler!r} ({exc})") from None
    try:
        yield client
    finally:
        client.close()


@contextlib.contextmanager
def local_cluster(workers: int) -> Iterator:
    """A client of a new ``LocalCluster`` of ``workers`` processes (one thread each)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"--dask-local needs a positive number of workers, got {workers!r}")
    distributed = _distributed()
    cluster = distributed.LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
    )
    try:
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


class DaskBackend:
    """Submit to a client; wait for whichever future finishes first."""

    def __init__(self, client) -> None:
        self.client = client
        self.distributed = _distributed()
        self.workers = max(1, len(client.scheduler_info().get("workers", {})))

    def submit(self, fn, job):
        return self.client.submit(
            fn, job, pure=False, key=f"loadcap-point-{job.index}-{uuid.uuid4().hex}"
        )

    def wait_any(self, futures):
        # a submission that failed here is a finished concurrent.futures.Future
        local = {f for f in futures if isinstance(f, cf.Future)}
        if local:
            return local
        done, _ = self.distributed.wait(list(futures), return_when="FIRST_COMPLETED")
        return done

    def cancel(self, futures) -> None:
        remote = [f for f in futures if not isinstance(f, cf.Future)]
        if remote:
            self.client.cancel(remote)

    def close(self) -> None:
        pass  # the caller owns the client
