"""episodes.csv: its columns, and rows appended and synced as episodes finish, read back, sorted."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from armsim.sim.stress.errors import StressError

#: The columns of ``episodes.csv``, in order.
COLUMNS = (
    "episode", "seed", "avoidance", "solver", "controller", "mode", "duration", "path", "n_obstacles", "motions",
    "speeds", "max_speed", "min_clearance", "min_surface_clearance", "min_clearance_time", "collision", "contact_steps",
    "first_contact_time", "collision_cause", "intrusion", "intrusion_steps", "max_tracking_error",
    "rms_tracking_error", "relaxed_steps", "infeasible_steps", "max_obstacle_violation", "solver_failures",
    "joint_limit_margin", "joint_limit_violations", "nonfinite", "error", "wall_time",
    # Up to the first contact, and what held there (see armsim.sim.stress.metrics.first_contact).
    "collision_conditions", "joints_at_limit", "infeasible_since", "relaxed_since", "saturated_since",
    "pre_contact_min_clearance", "pre_contact_intrusion", "pre_contact_joint_limit_margin", "stratum",
    # With --certify (armsim.sim.stress.certify): unavoidable, avoidable or undetermined, and its evidence.
    "certificate", "certificate_detail",
    # The task beside the safety: the share of the episode's steps with the tip near its path
    # (armsim.sim.stress.metrics.task_figures).
    "on_path_fraction",
)
#: The columns of earlier versions (their sweeps still resume: the new columns are left empty in their rows).
OLD_COLUMNS = (COLUMNS[:-1],)
#: Columns that are not deterministic (left out when sweeps are compared).
NONDETERMINISTIC = ("wall_time",)



def csv_text(row: dict, columns=COLUMNS) -> dict:
    """A row as every sweep's ``episodes.csv`` writes it: booleans as ``true`` and ``false``."""
    return {name: ("true" if value is True else "false" if value is False else value)
            for name, value in ((name, row.get(name, "")) for name in columns)}


def csv_bool(text: str) -> bool:
    """A boolean column read back (``true``; ``True`` in arm sweeps written before both sides agreed)."""
    return text in ("true", "True")


def csv_flag(row: dict, key: str) -> bool:
    """A row's boolean column, as written (``True``) or read back (:func:`csv_bool`)."""
    value = row[key]
    return value is True or (isinstance(value, str) and csv_bool(value))


def drop_partial_line(path: Path) -> None:
    """Cut a last line a kill left short from the CSV at ``path``, so that rows appended next start on a new line."""
    if path.exists():
        data = path.read_bytes()
        if data and not data.endswith(b"\n"):
            with path.open("r+b") as handle:
                handle.truncate(data.rfind(b"\n") + 1)


def read_rows(path: Path, columns=COLUMNS, old=OLD_COLUMNS) -> list[dict]:
    """Complete rows of an ``episodes.csv`` of ``columns`` as strings (a line cut short by a kill is dropped). A
    file of an earlier version's columns (one of ``old``) is read with the new columns empty, and rewritten with
    this version's, so that rows appended next match its header."""
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        text = handle.read()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a partial last line
    reader = csv.DictReader(text.splitlines())
    header = None if reader.fieldnames is None else tuple(reader.fieldnames)
    if header is not None and header != columns and header not in old:
        raise StressError(f"{path} has other columns than this version writes; use a new --out")
    rows = [{**dict.fromkeys(columns, ""), **row} for row in reader if None not in row and None not in row.values()]
    if header is not None and header != columns:
        write_sorted(path, rows, columns)
    return rows


def row_key(row: dict) -> tuple[int, bool]:
    avoidance = row["avoidance"]
    return int(row["episode"]), avoidance if isinstance(avoidance, bool) else csv_bool(avoidance)


class RowWriter:
    """Appends rows of ``columns`` to ``episodes.csv`` as episodes finish, each flushed and synced to disk."""

    def __init__(self, path: Path, columns=COLUMNS):
        self.path, self.columns = path, columns
        new = not path.exists() or path.stat().st_size == 0
        self.handle = path.open("a", newline="")
        self.writer = csv.DictWriter(self.handle, fieldnames=columns, lineterminator="\n")
        if new:
            self.writer.writeheader()
            self._sync()

    def _sync(self) -> None:
        self.handle.flush()
        os.fsync(self.handle.fileno())

    def write(self, row: dict) -> None:
        self.writer.writerow(csv_text(row, self.columns))
        self._sync()

    def close(self) -> None:
        self.handle.close()


def write_sorted(path: Path, rows: list[dict], columns=COLUMNS) -> None:
    """Rewrite ``episodes.csv`` in episode order, with avoidance first (atomically: a kill leaves the old file or
    the new one)."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for row in sorted(rows, key=lambda r: (row_key(r)[0], not row_key(r)[1])):
            writer.writerow(csv_text(row, columns))
    tmp.replace(path)
