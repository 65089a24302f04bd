"""scripts/horizon_variants.py's scoring against certified sweeps (--classes)."""

import csv
import importlib.util
from pathlib import Path

import pytest

from armsim.controller.errors import ArmSimError

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "horizon_variants.py"


def _script():
    spec = importlib.util.spec_from_file_location("horizon_variants", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _sweep(path: Path, classes: dict[int, str]) -> Path:
    """An episodes.csv (the sweep's own columns) whose episodes have only a class."""
    from armsim.sim.stress.store import COLUMNS

    rows = ({name: (e if name == "episode" else c if name == "certificate" else "") for name in COLUMNS}
            for e, c in classes.items())
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_an_episode_is_avoidable_if_any_sweep_has_a_witness_and_a_contradiction_is_an_error(tmp_path):
    script = _script()
    a = _sweep(tmp_path / "a.csv", {0: "avoidable", 1: "undetermined", 2: "undetermined", 3: "unavoidable"})
    b = _sweep(tmp_path / "b.csv", {0: "undetermined", 1: "avoidable", 2: "undetermined", 3: "undetermined"})
    assert script.episode_classes([a, b]) == {0: "avoidable", 1: "avoidable", 2: "undetermined", 3: "unavoidable"}
    c = _sweep(tmp_path / "c.csv", {3: "avoidable"})
    with pytest.raises(ArmSimError, match="episode 3 is both unavoidable and avoidable"):
        script.episode_classes([a, c])


def test_bad_classes_are_one_line_and_exit_2(tmp_path, capsys):
    script = _script()
    assert script.main(["{}", "--classes", str(tmp_path / "missing.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("horizon_variants: --classes:") and err.count("\n") == 1
