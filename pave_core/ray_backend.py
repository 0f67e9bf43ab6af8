"""Episodes as Ray tasks, one per episode: the collection backend of a cluster (cluster.backend: ray).

Ray (an existing engine) schedules the tasks over its workers and retries a task whose worker
died (a killed process, a lost node) up to ``max_retries`` times; a task still lost after that is
handed back as ``TaskLost``, which the caller records as a censored episode. An exception raised
by the task itself is no lost worker but a bug, and propagates. Ray is imported here only, when the
backend runs. Workers import this project like the driver: on one machine Ray passes them the
driver's ``sys.path``; on a cluster every node needs the same install (docs/scale-out.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence


@dataclass(frozen=True)
class RayBackend:
    address: str | None = None  # None: start a local Ray instance of num_cpus CPUs for the call
    max_retries: int = 2
    num_cpus: int = 2
    gpus_per_task: float = 0.0  # Ray hides GPUs from a task that asks for none


@dataclass(frozen=True)
class TaskLost:
    """A task whose worker died on every try; ``reason`` is Ray's first line about the last one."""

    reason: str


def ray_map(function: Callable, calls: Sequence[tuple], backend: RayBackend) -> Iterator[tuple[int, Any]]:
    """``function(*call)`` for every call as Ray tasks; yields ``(index of the call, result)`` as
    tasks finish, the result a ``TaskLost`` where retries ran out. Joins ``backend.address``, or a
    Ray instance already started in this process, or starts a local one for the duration."""
    import ray
    from ray.exceptions import NodeDiedError, OutOfMemoryError, WorkerCrashedError

    started = not ray.is_initialized()
    if started:
        ray.init(address=backend.address, num_cpus=backend.num_cpus if backend.address is None else None,
                 include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        task = ray.remote(num_cpus=1, num_gpus=backend.gpus_per_task, max_retries=backend.max_retries,
                          retry_exceptions=False)(function)
        index_of = {task.remote(*call): i for i, call in enumerate(calls)}
        pending = list(index_of)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                result = ray.get(done[0])
            except (WorkerCrashedError, NodeDiedError, OutOfMemoryError) as err:
                result = TaskLost(str(err).strip().splitlines()[0])
            yield index_of[done[0]], result
    finally:
        if started:
            ray.shutdown()
