"""Worker processes: spawned, one core each, a per-worker state built once, jobs in any order;
or the same as Ray actors on a cluster (``backend="ray"``).

DESIGN.md section 7: on these VMs threads talking across cores ran 1.3-3x slower, so each
worker is pinned to its own core when there are enough cores, and Mesa's software rasteriser
runs without helper threads (``LP_NUM_THREADS=0``). Workers are spawned, never forked: a fork
would copy the parent's GL and MuJoCo state. Results must not depend on the worker count, so
a job carries everything that decides its result (its seed), never the worker it ran on.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

J = TypeVar("J")
R = TypeVar("R")
BACKENDS = ("local", "ray")

# The state of this worker process, built once by the pool's ``setup``.
_worker_state: dict[str, Any] = {}


def usable_cores() -> list[int]:
    """The cores this process may run on, sorted (one core where the OS cannot say)."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return [0]


def pin_to_core(core: int | None = None) -> int | None:
    """Pins this process to ``core`` (default: the first usable one) where the OS allows it.

    Returns:
        The core pinned to, or None where the OS has no affinity call.
    """
    if not hasattr(os, "sched_setaffinity"):
        return None
    core = usable_cores()[0] if core is None else core
    os.sched_setaffinity(0, {core})
    return core


def worker_cores(workers: int) -> list[int | None]:
    """The core each of ``workers`` processes is pinned to: a core of its own when there are
    at least as many usable cores as workers, else None for all (they share)."""
    cores = usable_cores()
    return cores[:workers] if len(cores) >= workers else [None] * workers


def enter_worker(core: int | None) -> None:
    """What a worker process does first, before any rendering: no rasteriser threads, and
    pinned to ``core`` (None: unpinned).

    ``LP_NUM_THREADS`` is read when the first GL context is made; it is forced to 0 whatever
    the parent chose, as several workers each with rasteriser threads crowd the cores.
    """
    os.environ["LP_NUM_THREADS"] = "0"
    if core is not None:
        with contextlib.suppress(OSError):  # a core taken away since: run unpinned
            pin_to_core(core)


def _start_worker(cores, setup: Callable[..., Any], setup_args: tuple) -> None:
    enter_worker(cores.get())  # each worker takes the next core of worker_cores
    _worker_state["state"] = setup(*setup_args)


def _run_job(job: Callable[[Any, J], R], item: J) -> R:
    return job(_worker_state["state"], item)


class WorkerDiedError(RuntimeError):
    """A worker process ended without finishing its job (killed, out of memory, crashed)."""


def run_in_workers(
    job: Callable[[Any, J], R],
    items: Iterable[J],
    workers: int,
    setup: Callable[..., Any],
    setup_args: tuple = (),
    backend: str = "local",
) -> Iterator[tuple[int, R]]:
    """Runs ``job(state, item)`` for every item in ``workers`` spawned processes.

    With ``backend="ray"`` the workers are Ray actors (one CPU each, anywhere on the cluster
    this process is connected to, or a local one started for them) and everything else is the
    same, ``workers == 1`` included: one actor.

    Each worker first runs ``enter_worker`` with its core of ``worker_cores``, then builds its
    ``state = setup(*setup_args)`` once. ``job``, ``setup`` and their arguments must be picklable
    (module-level functions). With ``workers == 1`` everything runs here, in this process,
    which is neither pinned nor changed, and the state's ``close()`` (where it has one) is
    called at the end; a worker process frees its state by exiting.

    Yields:
        ``(index, result)`` as each job finishes (not in item order).

    Raises:
        ValueError: ``workers`` below 1, or an unknown backend.
        WorkerDiedError: a worker process died; the message says so.
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got '{backend}'")
    items = list(items)
    if not items:
        return
    if backend == "ray":
        yield from _run_on_ray(job, items, workers, setup, setup_args)
        return
    if workers == 1:
        state = setup(*setup_args)
        try:
            for k, item in enumerate(items):
                yield k, job(state, item)
        finally:
            if hasattr(state, "close"):
                state.close()
        return
    workers = min(workers, len(items))
    ctx = mp.get_context("spawn")
    core_queue = ctx.Queue()
    for core in worker_cores(workers):
        core_queue.put(core)
    pool = ProcessPoolExecutor(workers, ctx, _start_worker, (core_queue, setup, setup_args))
    try:
        pending = {pool.submit(_run_job, job, item): k for k, item in enumerate(items)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                k = pending.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool as e:
                    raise WorkerDiedError(
                        f"a worker process died (killed, out of memory or crashed; its own "
                        f"output, if any, is above) with {len(pending) + 1} of {len(items)} "
                        "jobs unfinished"
                    ) from e
                yield k, result
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        core_queue.close()


class _JobActor:
    """A Ray actor holding one worker's state, as a worker process of the pool does."""

    def __init__(self, rank: int, workers: int, setup: Callable[..., Any], setup_args: tuple):
        enter_worker(worker_cores(workers)[rank])
        self.state = setup(*setup_args)

    def run(self, job: Callable[[Any, J], R], item: J) -> R:
        return job(self.state, item)


def _run_on_ray(job, items: list, workers: int, setup, setup_args: tuple) -> Iterator[tuple]:
    """``run_in_workers`` on Ray: one job in flight per actor, the next item to whichever is
    free first."""
    from hpsp.platform.env.remote import init_ray, require_ray

    ray = require_ray()
    started = init_ray()
    workers = min(workers, len(items))
    actor = ray.remote(_JobActor).options(num_cpus=1)
    actors = [actor.remote(rank, workers, setup, setup_args) for rank in range(workers)]
    todo = iter(enumerate(items))
    pending = {}
    try:
        for a, (k, item) in zip(actors, todo, strict=False):  # one item per actor
            pending[a.run.remote(job, item)] = (k, a)
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            k, a = pending.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayActorError as e:
                raise WorkerDiedError(
                    f"a worker actor died (killed, out of memory, its node lost) with "
                    f"{len(pending) + 1} of {len(items)} jobs unfinished"
                ) from e
            for k_next, item in todo:  # its actor takes the next job, if one is left
                pending[a.run.remote(job, item)] = (k_next, a)
                break
            yield k, result
    finally:
        for a in actors:
            ray.kill(a)
        if started:
            ray.shutdown()
