"""Local process pools that never outlive their parent, shared by ``stress`` and ``reproduce``.

Workers are spawned (not forked: a forked child inherits the parent's EGL state and can hang in it). Each worker
ends when its parent dies, however it dies (``kill -9`` included): on Linux through the kernel's parent-death signal
(``prctl(PR_SET_PDEATHSIG)``), elsewhere, and as a second guard, through a thread that watches the parent's pid.
A worker handles SIGTERM like Ctrl-C (:mod:`armsim.sim.interrupts`), so that a terminated worker cleans up what it
was writing.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

from armsim.sim.interrupts import Terminated, drop_terminated_tracebacks

#: How often a worker checks that its parent is still alive [s] (the fallback to the parent-death signal).
PARENT_POLL_SECONDS = 0.5
#: How long a stopped pool's workers get to clean up after SIGTERM before they are killed [s].
STOP_GRACE_SECONDS = 5.0


def _die_with_parent(parent_pid: int) -> None:
    """In a worker: end this process when the process ``parent_pid`` ends."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            pr_set_pdeathsig = 1
            libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watcher below still acts

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:  # re-parented: the parent is gone
                os._exit(1)
            time.sleep(PARENT_POLL_SECONDS)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)


_busy = {"task": False}


def _on_sigterm(signum, frame) -> None:
    """In a worker: SIGTERM during a task raises (the task cleans up what it was writing); when idle, just exit."""
    if _busy["task"]:
        raise Terminated(f"terminated (signal {signum})")
    os._exit(128 + signum)


def _init_worker(parent_pid: int) -> None:
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGTERM, _on_sigterm)
    drop_terminated_tracebacks(redeliver=True)  # one raised inside a weak reference's callback is raised again
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the parent, which stops the pool


def _call(function, args):
    _busy["task"] = True
    try:
        return function(*args)
    finally:
        _busy["task"] = False


class _Pool(ProcessPoolExecutor):
    def submit(self, function, /, *args, **kwargs):
        if kwargs:
            raise TypeError("keyword arguments are not passed to pool tasks")
        return super().submit(_call, function, args)


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes that end with this process."""
    import multiprocessing

    return _Pool(max_workers=max(1, int(workers)), mp_context=multiprocessing.get_context("spawn"),
                 initializer=_init_worker, initargs=(os.getpid(),))


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Drop what has not started and stop what runs: SIGTERM (the workers clean up), then SIGKILL after a grace."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + STOP_GRACE_SECONDS
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join(1.0)


def completed(pool: ProcessPoolExecutor, futures):
    """Yield each future's result as it finishes; on an interrupt or error, stop the pool (see :func:`stop_pool`)."""
    finished = False
    try:
        yield from as_completed(futures)
        finished = True
    finally:
        if not finished:
            stop_pool(pool)
