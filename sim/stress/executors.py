"""Where episodes run: a local pool of spawned processes (armsim.sim.workers) or a Ray cluster."""

from __future__ import annotations

from armsim.sim.interrupts import was_terminated
from armsim.sim.stress.errors import StressError, StressInterruptedError
from armsim.sim.stress.runner import EpisodeTask, run_episode
from armsim.sim.workers import completed, process_pool

BACKENDS = ("local", "ray")
#: Seconds to wait for a Ray head before giving up.
RAY_CONNECT_TIMEOUT = 10.0


def _local_results(tasks: list[EpisodeTask], workers: int, run=run_episode):
    """Yield rows as episodes finish (``run(task)``, default :func:`~sim.stress.runner.run_episode`), from a pool of
    spawned processes that end with this one.

    On an interrupt, what has not started is dropped and what runs is stopped (its rows are not needed; resume
    redoes it).
    """

    with process_pool(workers) as pool:
        futures = [pool.submit(run, task) for task in tasks]
        for future in completed(pool, futures):
            yield future.result()


def _check_ray_address(address: str) -> None:
    """Fail fast (within :data:`RAY_CONNECT_TIMEOUT`) when nothing listens at a Ray address."""
    import socket

    if address in ("auto", "local"):
        return
    target = address.split("://", 1)[-1]
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise StressError(f"--address {address!r} is not HOST:PORT (or ray://HOST:PORT)")
    try:
        with socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT):
            pass
    except OSError as exc:
        raise StressError(f"cannot reach a Ray cluster at {address!r} within {RAY_CONNECT_TIMEOUT:g} s "
                          f"({exc.strerror or exc})") from None


def _import_ray():
    try:
        import ray
    except ImportError:
        raise StressError("--backend ray needs Ray: pip install -e \".[cluster]\"") from None
    return ray


def _ray_results(tasks: list[EpisodeTask], workers: int, address: str | None, run=run_episode):
    """Yield rows (``run(task)``) as episodes finish on a Ray cluster (``address``) or a local Ray started here."""
    ray = _import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        kwargs = {"address": address, "log_to_driver": False, "include_dashboard": False}
        if not address:
            kwargs.update(num_cpus=workers)
        # Ray's workers must import this project: on a local Ray they share this environment; remote nodes need
        # armsim installed (pip install -e ".[cluster]").
        try:
            ray.init(**{k: v for k, v in kwargs.items() if v is not None}, logging_level="ERROR")
        except Exception as exc:  # noqa: BLE001 - any failure to start or join becomes one clear line
            raise StressError(f"cannot start or join Ray ({'address ' + address if address else 'local'}): "
                              f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    remote = ray.remote(num_cpus=1, max_retries=2)(run)
    pending = [remote.remote(task) for task in tasks]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


def collect(results, write, bar, kept: list, where) -> None:
    """Write each row of ``results`` as its episode finishes (``write(row)``), keep it in ``kept`` and advance the
    progress ``bar``; then close ``results`` (a pool's or Ray's unfinished work is stopped). An interrupt (Ctrl-C,
    or SIGTERM, which may surface as another error) becomes a :class:`StressInterruptedError` saying how many rows
    are kept ``where`` (``where(len(kept))``: "N of M episodes kept in PATH")."""
    try:
        for row in results:
            write(row)
            kept.append(row)
            bar.update(1)
    except BaseException as exc:
        if not (isinstance(exc, KeyboardInterrupt) or was_terminated()):
            raise
        raise StressInterruptedError(f"interrupted: {where(len(kept))}; run again with --resume to finish") from None
    finally:
        results.close()
