"""Run folders: ``log.npz`` and ``summary.json``, and the rules for writing them."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from armsim.controller.errors import ArmSimError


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


def save_run(result, out: Path) -> None:
    """Write ``log.npz`` and ``summary.json`` into ``out`` (atomically: a temporary name, then a rename)."""
    tmp = out / "log.tmp.npz"
    np.savez_compressed(tmp, **result.log)
    tmp.replace(out / "log.npz")
    tmp_json = out / "summary.json.tmp"
    tmp_json.write_text(json.dumps(result.summary, indent=2) + "\n")
    tmp_json.replace(out / "summary.json")


def load_log(run_dir) -> dict[str, np.ndarray]:
    """The log of a finished run folder."""
    path = Path(run_dir) / "log.npz"
    if not path.is_file():
        raise ArmSimError(f"{str(run_dir)!r} holds no log.npz (is it a run folder written by `armsim run`?)")
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def load_summary(run_dir) -> dict:
    """The summary of a finished run folder."""
    path = Path(run_dir) / "summary.json"
    if not path.is_file():
        raise ArmSimError(f"{str(run_dir)!r} holds no summary.json")
    return json.loads(path.read_text())
