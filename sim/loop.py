"""The one closed loop every run takes, whatever its arm, plant and log: each control step the controller's step,
then the plant's advance to the next step (the step's log row, the command applied, the next measurement), timed
apart from the first step's compile. :func:`~sim.physics.plant_loop` gives it the MuJoCo plant's advance, for the
paper's arm (:func:`~sim.run.run_scenario`) and any MJCF arm (:func:`~sim.generic_run.run_physics`) alike;
:func:`~sim.generic_run.run_kinematic`, the plant-free reference, a double integrator's."""

from __future__ import annotations

import sys
import threading
import time

#: After this long in the first control step [s], say that the kernels are being compiled.
COMPILE_NOTICE_SECONDS = 1.0


def closed_loop(steps: int, begin, step, advance, progress: str | None = None) -> tuple[float, float]:
    """Run ``steps`` control steps: ``begin()`` (the first measurement), then ``step(k)`` and ``advance(k)`` for
    each ``k``.

    Returns ``(wall_time, compile_time)`` [s]: the first step compiles the kernels (numba, cached on disk once
    per source version) or loads them, and its time is reported on its own, not in wall_time or
    real_time_factor. ``progress``: a progress bar with this label on stderr (none without one); if the first
    step takes longer than :data:`COMPILE_NOTICE_SECONDS`, it says why.
    """
    bar = notice = None
    if progress is not None:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", unit_scale=True, desc=progress, leave=False)
        notice = _compile_notice(bar)
    first_start = wall_start = time.perf_counter()
    try:
        begin()
        for k in range(steps):
            if k == 1:
                wall_start = time.perf_counter()
                if notice is not None:
                    notice.cancel()
                if bar is not None:  # the rate and ETA from here on, not from the compile
                    bar.set_description_str(progress)
                    bar.reset(total=steps)
            step(k)
            advance(k)
            if bar is not None and (k % 500 == 0 or k + 1 == steps):
                bar.update(k + 1 - bar.n)
        wall_time = time.perf_counter() - wall_start
    finally:
        if notice is not None:
            notice.cancel()
        if bar is not None:
            bar.close()
    return wall_time, wall_start - first_start


def _compile_notice(bar):
    """A timer that, if the first step is still running after :data:`COMPILE_NOTICE_SECONDS`, says why."""
    def say() -> None:
        message = "compiling kernels (once per version of the code; cached on disk after it) ..."
        if bar is not None:
            bar.set_description_str(message)
        else:
            print(message, file=sys.stderr, flush=True)

    timer = threading.Timer(COMPILE_NOTICE_SECONDS, say)
    timer.daemon = True
    timer.start()
    return timer
