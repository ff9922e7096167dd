"""The ``ray`` engine: Ray tasks on a cluster (Ray is optional, imported here only)."""

from __future__ import annotations

import contextlib
import logging
import os

from simcars.replay import ConfigError, Recording

from .protocol import AnalyseFunction, Pending, Results, RunSettings, TaskFailure
from .tasks import _run_task_or_failure

logger = logging.getLogger("simcars.analysis.runner")


def require_ray():
    """The ``ray`` module, imported here only; ConfigError telling how to install it when it is missing."""
    try:
        import ray
    except ImportError as error:
        raise ConfigError(f"--engine ray needs the optional ray package ({error}): pip install 'simcars[ray]' "
                          f"(or pip install ray)") from None
    return ray


def _on_ray(pending: Pending, settings: RunSettings, analyse: AnalyseFunction,
            preloaded: dict[str, Recording]) -> Results:
    """The ``ray`` engine: one Ray task (1 CPU) per pending task, at most ``settings.jobs`` in flight (None: all
    queued, Ray runs as many as the cluster's CPUs). Connects to ``settings.address`` or starts a local instance
    (``jobs`` CPUs), unless this process is already connected to one; disconnects (and stops a started instance)
    afterwards. The workers must be able to import simcars (and ``analyse``)."""
    if not pending:
        return
    ray = require_ray()
    started = False
    if not ray.is_initialized():
        options = {"address": settings.address, "logging_level": logging.WARNING,
                   "log_to_driver": logger.isEnabledFor(logging.INFO)}
        if settings.address is None and not os.environ.get("RAY_ADDRESS"):  # ray.init starts a local instance
            options.update(include_dashboard=False, **({} if settings.jobs is None else {"num_cpus": settings.jobs}))
        try:
            ray.init(**options)
        except Exception as error:  # noqa: BLE001 - e.g. no cluster at the address
            address = settings.address or os.environ.get("RAY_ADDRESS")
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            raise ConfigError(f"--engine ray: cannot start or reach {where}: {type(error).__name__}: "
                              f"{error}") from None
        started = True
    remote = ray.remote(num_cpus=1)(_run_task_or_failure)
    queue = list(pending)[::-1]
    cap = settings.jobs or len(queue)
    in_flight: dict = {}
    try:
        while queue or in_flight:
            while queue and len(in_flight) < cap:
                task, needed = queue.pop()
                in_flight[remote.remote(task, needed, analyse, None, settings.include_time, settings.config)] = task
            [done], _ = ray.wait(list(in_flight), num_returns=1)
            task = in_flight.pop(done)
            try:
                result = ray.get(done)
            except Exception as error:  # noqa: BLE001 - e.g. the worker or its node died
                result = TaskFailure.of(error)
            yield task, result
    except BaseException:  # e.g. Ctrl-C: cancel the running and queued tasks; finished ones are written
        for ref in in_flight:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
