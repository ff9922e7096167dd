"""The ``local`` engine: in this process, or process pools whose workers die with the parent."""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
import sys

from simcars.replay import Recording

from ..config import AnalysisConfig
from .protocol import AnalyseFunction, Pending, Results, RunSettings, SceneTask, TaskFailure, TaskOutput
from .tasks import _run_task_or_failure


def _locally(pending: Pending, settings: RunSettings, analyse: AnalyseFunction,
             preloaded: dict[str, Recording]) -> Results:
    """The ``local`` engine: in this process for one job (or one task), else a process pool of ``jobs``
    (``_in_pools``)."""
    jobs = settings.jobs or 1                    # RunSettings makes None 1 for this engine
    if jobs == 1 or len(pending) <= 1:
        for task, needed in pending:
            yield task, _run_task_or_failure(task, needed, analyse, preloaded.get(task.name), settings.include_time,
                                             settings.config)
        return
    yield from _in_pools(pending, jobs, analyse, settings.include_time, settings.config)


def _in_pools(pending: Pending, jobs: int, analyse: AnalyseFunction, include_time: bool,
              config: AnalysisConfig) -> Results:
    """Process pools of ``jobs`` workers. When a worker dies (killed, e.g. out of memory) the pool breaks: the
    tasks its workers had started are retried once, each alone in a new one-worker pool (a second death fails
    only that task), and the tasks not yet started go on in a new pool."""
    context = multiprocessing.get_context("forkserver" if "forkserver" in
                                          multiprocessing.get_all_start_methods() else "spawn")
    queue = list(pending)
    while queue:
        unfinished, started = yield from _pool_round(queue, jobs, analyse, include_time, config, context)
        if unfinished and not started:   # the workers die before any task: no new pool would do better
            for task, _ in unfinished:
                yield task, TaskFailure("WorkerDied", "the worker processes died before starting it")
            return
        queue = [item for item in unfinished if item[0].name not in started]
        for item in unfinished:
            if item[0].name in started:
                again, _ = yield from _pool_round([item], 1, analyse, include_time, config, context)
                if again:
                    yield item[0], TaskFailure("WorkerDied", "its worker process died twice (killed, e.g. out of "
                                                             "memory)")


def _pool_round(pending: Pending, jobs: int, analyse: AnalyseFunction, include_time: bool, config: AnalysisConfig,
                context):
    """Run ``pending`` in one pool, yielding each result as it completes; returns (the pending items cut off by a
    dead worker, the names of the tasks the workers had started). Ctrl-C or SIGTERM (KeyboardInterrupt) or
    closing the generator ends the workers: the running scenes are lost, finished ones are already written."""
    started = context.SimpleQueue()
    lifeline, held = context.Pipe(duplex=False)     # this process alone holds ``held``: EOF in a worker = gone
    pool = concurrent.futures.ProcessPoolExecutor(min(jobs, len(pending)), mp_context=context,
                                                  initializer=_start_worker, initargs=(lifeline, started))
    cut_off = []
    try:
        futures = {pool.submit(_worker_task, task, needed, analyse, include_time, config): (task, needed)
                   for task, needed in pending}
        for future in concurrent.futures.as_completed(futures):
            try:
                result = future.result()
            except concurrent.futures.process.BrokenProcessPool:
                cut_off.append(futures[future])
                continue
            except Exception as error:  # noqa: BLE001 - e.g. a result that does not unpickle
                result = TaskFailure.of(error)
            yield futures[future][0], result
    except BaseException:
        _end_workers(pool)
        raise
    pool.shutdown(wait=True)
    held.close()
    names = set()
    while not started.empty():
        names.add(started.get())
    started.close()
    return [item for item in pending if item in cut_off], names


def _end_workers(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Kill the pool's workers now (``shutdown`` alone would let them finish their scenes)."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            process.kill()
    pool.shutdown(wait=False, cancel_futures=True)


_STARTED = None  # a worker's queue of the names of the tasks it starts


def _start_worker(lifeline, started) -> None:
    """Pool worker initializer: die with the parent, and report started tasks into ``started``.

    ``lifeline`` is the read end of a pipe whose write end only the parent holds: a daemon thread waits on it and
    ends this process at its EOF, which the kernel gives as soon as the parent is gone (SIGKILL included; a pid
    check would miss a parent that is a zombie not yet reaped). On Linux, PR_SET_PDEATHSIG also kills this
    worker when the process that forked it (the forkserver) exits."""
    global _STARTED
    _STARTED = started
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)   # 1: PR_SET_PDEATHSIG
    import threading

    threading.Thread(target=_die_with, args=(lifeline,), daemon=True, name="simcars-lifeline").start()


def _die_with(lifeline) -> None:
    """End this process when the write end of ``lifeline`` (a pipe Connection) closes, i.e. the parent is gone."""
    with contextlib.suppress(EOFError, OSError):
        while True:
            lifeline.recv()
    os._exit(1)


def _worker_task(task: SceneTask, needed: dict[str, tuple[float, ...]], analyse: AnalyseFunction,
                 include_time: bool, config: AnalysisConfig) -> list[TaskOutput] | TaskFailure:
    """A pool worker's task: report its name as started, then ``_run_task_or_failure``."""
    assert _STARTED is not None, "_start_worker sets it in every pool worker"
    _STARTED.put(task.name)
    return _run_task_or_failure(task, needed, analyse, None, include_time, config)
