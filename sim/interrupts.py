"""SIGTERM handled like Ctrl-C: both end a command through the same clean-up paths.

A ``kill PID`` (SIGTERM) used to end the process at once, leaving partial files (``NAME.mp4.part.mp4``). With
:func:`terminate_like_interrupt` installed, SIGTERM raises :class:`Terminated`, a ``KeyboardInterrupt``, so every
``except KeyboardInterrupt`` / ``finally`` that cleans up after Ctrl-C cleans up after SIGTERM too; the command line
then exits with 143 (128 + SIGTERM) instead of 130 (128 + SIGINT).
"""

from __future__ import annotations

import _thread
import signal
import sys
import threading

#: Exit statuses of a command ended by a signal, the shell's convention (128 + signal number).
EXIT_INTERRUPTED = 128 + signal.SIGINT
EXIT_TERMINATED = 128 + signal.SIGTERM


#: How long after a dropped :class:`Terminated` a pool worker raises the signal again [s].
REDELIVER_SECONDS = 0.01


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when the process receives SIGTERM."""


_received = {"sigterm": False}


def _raise_terminated(signum, frame) -> None:
    _received["sigterm"] = True
    raise Terminated(f"terminated (signal {signum})")


def _drop_terminated(unraisable) -> None:
    """``sys.unraisablehook``: a :class:`Terminated` that Python could not raise (it came inside a callback whose
    exceptions Python drops, such as the import lock's or a weak reference's) is not printed: the handler recorded
    it, and the command still ends with 143 (:func:`was_terminated`), with its one line. In a pool worker
    (:func:`drop_terminated_tracebacks` with ``redeliver``) the signal is raised again, so that the task still stops
    and cleans up at the next point where Python can raise. Anything else goes to the hook before."""
    if isinstance(unraisable.exc_value, Terminated):
        if _previous_hook["redeliver"]:  # from a thread, after this hook has returned (raised here, it is dropped)
            threading.Timer(REDELIVER_SECONDS, _thread.interrupt_main, (signal.SIGTERM,)).start()
        return
    _previous_hook["hook"](unraisable)


_previous_hook = {"hook": sys.unraisablehook, "redeliver": False}


def drop_terminated_tracebacks(redeliver: bool = False) -> None:
    """Keep a :class:`Terminated` that Python dropped from printing a traceback (see :func:`_drop_terminated`)."""
    _previous_hook["redeliver"] = bool(redeliver)
    if sys.unraisablehook is not _drop_terminated:
        _previous_hook["hook"] = sys.unraisablehook
        sys.unraisablehook = _drop_terminated


def terminate_like_interrupt() -> None:
    """Make SIGTERM raise :class:`Terminated` in the main thread (call from the main thread), and keep a dropped one
    from printing a traceback."""
    signal.signal(signal.SIGTERM, _raise_terminated)
    drop_terminated_tracebacks()


def was_terminated() -> bool:
    """Whether SIGTERM has been received (an interrupt that arrives as another exception still tells its cause)."""
    return _received["sigterm"]


def exit_status(error: BaseException | None = None) -> int:
    """130 for Ctrl-C, 143 for SIGTERM."""
    return EXIT_TERMINATED if isinstance(error, Terminated) or was_terminated() else EXIT_INTERRUPTED
