"""Running independent calls on an executor: a Dask ``distributed.Client`` or any
:class:`concurrent.futures.Executor`, results handed back as they complete.

A campaign's chunks are independent (trial i depends only on the seed and i), so they can run
anywhere in any order; :func:`completed` yields ``(index, result)`` pairs as the executor
finishes them, so the caller can merge each one and drop it (memory stays bounded by what is
in flight). Dask's ``distributed`` is an optional dependency (``pip install estop[dask]``); it is
imported only when a Dask client is given.
"""

from __future__ import annotations

import concurrent.futures
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from estop._core import SimulationError

T = TypeVar("T")


def is_dask(executor: object) -> bool:
    """True for a Dask ``distributed.Client`` (it has ``submit`` and ``gather``)."""
    return callable(getattr(executor, "submit", None)) and callable(
        getattr(executor, "gather", None)
    )


def check(executor: object) -> None:
    """A TypeError naming `executor` unless it is a Dask client or a futures executor."""
    if not (is_dask(executor) or isinstance(executor, concurrent.futures.Executor)):
        raise TypeError(
            "`executor`: expected a dask.distributed.Client or a concurrent.futures.Executor, "
            f"got {type(executor).__name__}"
        )


def completed(
    executor: Any, function: Callable[[Any], T], arguments: Sequence[Any], *, name: str
) -> Iterator[tuple[int, T]]:
    """Runs ``function(arguments[i])`` for every i on `executor` and yields ``(i, result)`` in
    the order they finish. Dask tasks are keyed ``{name}-{i}`` (one argument each, so that no
    keyword of the function collides with ``Client.submit``'s own)."""
    check(executor)
    if is_dask(executor):
        from distributed import as_completed

        futures = [
            executor.submit(function, a, key=f"{name}-{i}", pure=False)
            for i, a in enumerate(arguments)
        ]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            # The client's own loop: a client made with set_as_default=False (as `connect`
            # makes it) is not the default client that as_completed would look up otherwise.
            done = as_completed(futures, loop=executor.loop)  # type: ignore[no-untyped-call]
            for future in done:
                yield index[future.key], future.result()
                future.release()
        finally:
            for f in futures:
                f.cancel()
        return
    pool: concurrent.futures.Executor = executor
    pending = {pool.submit(function, a): i for i, a in enumerate(arguments)}
    try:
        for future in concurrent.futures.as_completed(pending):
            yield pending[future], future.result()
    finally:
        for f in pending:
            f.cancel()


def connect(address: str, *, timeout: float) -> Any:
    """A Dask client connected to the scheduler at `address` (``tcp://host:port``), or a
    SimulationError naming `scheduler` within `timeout` seconds when it cannot be reached (or
    when Dask is not installed)."""
    try:
        from distributed import Client
    except ImportError as e:
        raise SimulationError(
            "invalid `scheduler`: Dask is not installed (pip install 'estop[dask]')"
        ) from e
    try:
        return Client(address, timeout=timeout, set_as_default=False)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as e:
        raise SimulationError(
            f"invalid `scheduler`: cannot reach the Dask scheduler at {address!r} within "
            f"{timeout:g} s ({type(e).__name__}: {e})"
        ) from None


__all__ = ["check", "completed", "connect", "is_dask"]
