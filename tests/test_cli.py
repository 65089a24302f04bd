"""The ``armsim`` command line: runs, run folders, and one clear line for every user error."""

import json
import subprocess
import sys

import numpy as np
import pytest

from armsim.sim.cli import main


def _armsim(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "armsim.sim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


def test_controller_does_not_import_mujoco():
    code = ("import sys, armsim.controller, armsim.controller.solvers, armsim.controller.terms; "
            "print('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_list_names_scenarios_and_experiments(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("circle-static", "circle-dynamic", "three-ring", "rmp-vs-man", "three-ring-rmp", "pinv-compare"):
        assert name in out


def test_run_writes_log_and_summary(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "circle-dynamic", "--mode", "kinematic", "--duration", "1.5", "--out", str(out),
                 "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "log.npz") as log:
        n = log["t"].size
        assert n == 1501 and np.allclose(np.diff(log["t"]), 1e-3)
        shapes = {k: log[k].shape for k in log.files}
    assert shapes["q"] == shapes["dq"] == shapes["ddq"] == (n, 4)
    assert shapes["ee"] == shapes["ee_des"] == shapes["nearest_point"] == (n, 2)
    assert shapes["link_nearest_point"] == (n, 4, 1, 2) and shapes["link_distance"] == (n, 4, 1)
    assert shapes["min_distance"] == shapes["tracking_relaxed"] == (n,) and shapes["obstacle_pos"] == (n, 1, 2)
    for field in ("scenario", "options", "max_tracking_error", "max_tracking_error_after_1s", "min_distance",
                  "min_distance_time", "joint_limit_violations", "relaxed_steps", "drift_at_periods",
                  "solver_failures", "wall_time"):
        assert field in summary, field
    assert summary["scenario"] == "circle-dynamic" and summary["options"]["mode"] == "kinematic"
    assert summary["min_distance"] >= 0.098
    assert "min distance" in capsys.readouterr().out


def _one_line_error(result, *fragments):
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_unknown_scenario_is_one_line_listing_valid_names(tmp_path):
    _one_line_error(_armsim("run", "circle", "--out", str(tmp_path / "x")), "circle-static", "three-ring")


def test_unknown_qp_solver_lists_installed_with_pip_hint(tmp_path):
    result = _armsim("run", "circle-static", "--mode", "kinematic", "--solver", "qp", "--qp-solver", "nope",
                     "--out", str(tmp_path / "x"))
    _one_line_error(result, "osqp", "pip install")
    assert not (tmp_path / "x").exists()  # nothing written


def test_non_empty_out_is_refused_unless_forced(tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ["run", "three-ring", "--mode", "kinematic", "--duration", "0.2", "--out", str(out), "--quiet"]
    _one_line_error(_armsim(*args), "not empty", "--force")
    assert main([*args, "--force"]) == 0
    assert (out / "notes.txt").read_text() == "mine"  # a user's file is never deleted
    assert (out / "log.npz").is_file()


def test_unwritable_out_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    _one_line_error(_armsim("run", "three-ring", "--mode", "kinematic", "--out", str(blocker / "sub")),
                    "cannot be created")


@pytest.mark.parametrize("args,fragment", [(["--duration", "-1"], "must be > 0"), (["--d1", "x"], "not a number")])
def test_invalid_options_are_refused(tmp_path, args, fragment):
    result = _armsim("run", "three-ring", "--mode", "kinematic", "--out", str(tmp_path / "x"), *args)
    assert result.returncode != 0 and fragment in result.stderr and "Traceback" not in result.stderr


def test_physics_is_the_default_mode_and_logs_mujoco_columns(tmp_path):
    out = tmp_path / "phys"
    assert main(["run", "circle-dynamic", "--duration", "1.0", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["options"]["mode"] == "physics"
    for field in ("max_distance_disagreement", "contact_steps", "mujoco_warnings", "max_joint_tracking_error"):
        assert field in summary
    with np.load(out / "log.npz") as log:
        assert log["mj_distance"].shape == log["link_distance"].shape
        assert log["contacts"].shape == log["joint_tracking_error"].shape == (1001,)


def test_bad_model_path_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "x"
    _one_line_error(_armsim("run", "circle-dynamic", "--model", str(tmp_path / "none.xml"), "--out", str(out)),
                    "does not exist")
    assert not out.exists()
