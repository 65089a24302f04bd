"""Run folders: ``log.npz`` and ``summary.json``, and the rules for writing them."""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from armsim.controller.errors import ArmSimError
from armsim.sim.interrupts import Terminated, was_terminated


class OutputDirError(ArmSimError):
    """The output folder cannot be used (not writable, or not empty without ``--force``)."""


def prepare_out_dir(path, force: bool = False, keep: tuple[str, ...] = ()) -> Path:
    """Create ``path`` or check it may be written: an existing non-empty folder needs ``force``.

    With ``force`` the files this project writes are overwritten; nothing else in the folder is deleted.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"--out {str(out)!r} exists and is not a folder")
    if out.exists() and any(out.iterdir()) and not force:
        raise OutputDirError(f"--out {str(out)!r} is not empty; choose another folder or pass --force to overwrite")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputDirError(f"--out {str(out)!r} cannot be created: {exc.strerror}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputDirError(f"--out {str(out)!r} is not writable")
    return out


@contextmanager
def new_out_dir(path, force: bool = False, keep_finished: bool = False):
    """:func:`prepare_out_dir` for the block's work. If the block fails or is interrupted, a folder this call
    created is removed again: whole, or with ``keep_finished`` only if nothing was finished in it (the block
    removes its own unfinished parts). A failed or killed command leaves no empty or half-written folder.

    A SIGTERM whose :class:`~sim.interrupts.Terminated` was lost (Python drops an exception raised while it runs a
    callback it cannot raise from, such as the import lock's) is raised here, at the block's end, so the command
    still ends as terminated."""

    existed = Path(path).exists()
    out = prepare_out_dir(path, force=force)
    try:
        yield out
        if was_terminated():
            raise Terminated("terminated (SIGTERM, raised where it was lost)")
    except BaseException:
        if not existed:
            if not keep_finished:
                shutil.rmtree(out, ignore_errors=True)
            elif out.is_dir() and not any(out.iterdir()):
                out.rmdir()
        raise


def _write_atomically(path: Path, write) -> None:
    """``write(tmp)`` under a temporary name next to ``path``, then rename; no temporary file is left on failure."""
    tmp = path.with_name(path.name + ".tmp" + path.suffix)
    try:
        write(tmp)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_run(result, out: Path, scenario_text: str | None = None) -> None:
    """Write a run's ``log.npz`` and ``summary.json`` (``result.log``, ``result.summary``) into ``out``, and with
    ``scenario_text`` its ``scenario.toml``: each atomically (a temporary name, then a rename), for every arm."""
    _write_atomically(out / "log.npz", lambda tmp: np.savez_compressed(tmp, **result.log))
    _write_atomically(out / "summary.json",
                      lambda tmp: tmp.write_text(json.dumps(result.summary, indent=2) + "\n"))
    if scenario_text is not None:
        _write_atomically(out / "scenario.toml", lambda tmp: tmp.write_text(scenario_text))


#: Log columns a replay needs (``armsim render``).
LOG_REQUIRED = ("t", "q", "ee", "ee_des", "min_distance", "obstacle_pos")


def load_log(run_dir) -> dict[str, np.ndarray]:
    """The log of a finished run folder."""
    path = Path(run_dir) / "log.npz"
    if not path.is_file():
        raise ArmSimError(f"{str(run_dir)!r} holds no log.npz (is it a run folder written by `armsim run`?)")
    try:
        with np.load(path, allow_pickle=False) as data:
            log = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile) as exc:
        raise ArmSimError(f"{str(path)!r} is not a readable run log (damaged or cut short: {type(exc).__name__}); "
                          "run the scenario again") from None
    missing = [name for name in LOG_REQUIRED if name not in log]
    if missing:
        raise ArmSimError(f"{str(path)!r} lacks the columns {', '.join(missing)} (not a log of `armsim run`)")
    return log


def load_summary(run_dir) -> dict:
    """The summary of a finished run folder."""
    path = Path(run_dir) / "summary.json"
    if not path.is_file():
        raise ArmSimError(f"{str(run_dir)!r} holds no summary.json")
    try:
        summary = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        where = f" (line {exc.lineno}, column {exc.colno})" if isinstance(exc, json.JSONDecodeError) else ""
        raise ArmSimError(f"{str(path)!r} is not valid JSON{where}; run the scenario again") from None
    if not isinstance(summary, dict) or not isinstance(summary.get("obstacles"), list):
        raise ArmSimError(f"{str(path)!r} is not a run summary written by `armsim run`")
    return summary
