"""A newcomer's first hour: the GL default on a headless machine, one-line errors for damaged or impossible input
(before any work, nothing left behind), signals (SIGTERM like Ctrl-C; workers die with their parent), compile time
kept apart, one default solver, and summaries that say what ran."""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from armsim.controller.solvers import DEFAULT_QP_SOLVER
from armsim.sim.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent


def _headless_env(**extra) -> dict:
    """This machine's environment without a GL choice and without a display, as on a fresh headless machine."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
    return {**env, **extra}


def _python(code: str, **env):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env=_headless_env(**env))


def _armsim(*args, **popen):
    return subprocess.run([sys.executable, "-m", "armsim.sim.cli", *args], capture_output=True, text=True,
                          timeout=600, env=_headless_env(), **popen)


def _one_line_error(result, *fragments, status=2):
    assert result.returncode == status, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


# ------------------------------------------------------------------------------------------- GL default

@pytest.mark.parametrize("entry", ["armsim.sim", "armsim.sim.physics", "armsim.sim.cli", "armsim.sim.render",
                                   "armsim.sim.stress"])
def test_every_import_path_gets_the_gl_default_before_mujoco_and_renders_headless(entry):
    """No MUJOCO_GL, no display: importing any module of armsim.sim sets egl before MuJoCo loads, and a frame
    renders (with GLFW, MuJoCo's own default, this aborted the interpreter)."""
    code = (f"import {entry}, os, mujoco\n"
            "from armsim.sim.render import make_renderer\n"
            "r = make_renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 32, 32)\n"
            "print(os.environ['MUJOCO_GL'], r.render().shape)\n")
    result = _python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["egl", "(32,", "32,", "3)"]


def test_a_user_choice_of_gl_is_kept():
    result = _python("import armsim.sim, os; print(os.environ['MUJOCO_GL'])", MUJOCO_GL="osmesa")
    assert result.stdout.strip() == "osmesa"


def test_mujoco_imported_first_without_gl_is_one_clear_error_not_an_abort():
    code = ("import mujoco\n"
            "from armsim.sim.render import RenderError, make_renderer\n"
            "try:\n"
            "    make_renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 16, 16)\n"
            "except RenderError as e:\n"
            "    print('refused:', e)\n")
    result = _python(code)
    assert result.returncode == 0, result.stderr
    assert "refused:" in result.stdout and "import armsim.sim before mujoco" in result.stdout


def test_ci_runs_the_readme_test_command_as_printed():
    readme = (ROOT / "README.md").read_text()
    command = re.search(r"Run the tests:\s*```bash\n(.+?)\n```", readme, re.S).group(1).strip()
    assert command == "python -m pytest"
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert command in ci and not any(line.strip().endswith(command) and "=" in line.split(command)[0] for line in ci)


# ---------------------------------------------------------------------------------------- damaged run folders

@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    assert main(["run", "circle-dynamic", "--mode", "kinematic", "--duration", "0.5", "--out", str(out),
                 "--quiet"]) == 0
    return out


def _damaged_copy(finished_run, tmp_path, log=None, summary=None):
    folder = tmp_path / "damaged"
    folder.mkdir()
    (folder / "log.npz").write_bytes(log if log is not None else (finished_run / "log.npz").read_bytes())
    (folder / "summary.json").write_text(summary if summary is not None
                                         else (finished_run / "summary.json").read_text())
    return folder


@pytest.mark.parametrize("damage", ["truncated", "random", "summary-not-json", "summary-not-a-summary"])
def test_render_of_a_damaged_run_folder_is_one_line_and_writes_nothing(finished_run, tmp_path, damage):
    good = (finished_run / "log.npz").read_bytes()
    changes = {"truncated": {"log": good[: len(good) // 2]},
               "random": {"log": np.random.default_rng(3).bytes(4096)},
               "summary-not-json": {"summary": '{"scenario": "circle-dynamic", '},
               "summary-not-a-summary": {"summary": "[1, 2, 3]"}}[damage]
    folder = _damaged_copy(finished_run, tmp_path, **changes)
    video = folder / "v.mp4"
    _one_line_error(_armsim("render", str(folder), "--video", str(video), "--quiet"), str(folder))
    assert sorted(p.name for p in folder.iterdir()) == ["log.npz", "summary.json"]


# -------------------------------------------------------------------------- impossible requests, refused first

def _refused_before_work(tmp_path, *args, fragments=()):
    out = tmp_path / "run"
    start = time.monotonic()
    result = _armsim("run", "circle-dynamic", "--out", str(out), *args)
    _one_line_error(result, *fragments)
    assert not out.exists() and not list(tmp_path.rglob("*.mp4*"))
    return time.monotonic() - start


def test_video_in_a_folder_that_cannot_be_created_is_refused_before_the_run(tmp_path):
    _refused_before_work(tmp_path, "--video", "/proc/armsim-nowhere/v.mp4",
                         fragments=("/proc/armsim-nowhere", "cannot be written"))
    assert not Path("/proc/armsim-nowhere").exists()


def test_checking_a_video_folder_creates_nothing(tmp_path):
    from armsim.sim.render import check_video_request

    check_video_request(tmp_path / "a" / "b" / "v.mp4", 30, 64, 48, probe_gl=False)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("size,fragments", [("100000x100000", ("H.264", "macroblocks")),
                                            ("17024x1024", ("H.264", "16880")),
                                            ("100x100", ("multiples of 16",))])
def test_frame_sizes_h264_cannot_carry_are_refused_before_the_run(tmp_path, size, fragments):
    _refused_before_work(tmp_path, "--video", str(tmp_path / "v.mp4"), "--size", size, fragments=fragments)


def test_frame_sizes_beyond_this_gl_are_refused_with_its_limit(tmp_path, monkeypatch):
    import armsim.sim.render.encoding as render

    monkeypatch.setattr(render, "gl_max_size", lambda renderer: 4096)
    with pytest.raises(render.RenderError, match="at most 4096x4096"):
        render.check_video_request(tmp_path / "v.mp4", 30, 8192, 1024)
    assert render.gl_max_size.__name__ == "<lambda>"  # the patched limit, not a real one, refused it


def test_the_real_gl_limit_is_read():
    import mujoco

    from armsim.sim.render import gl_max_size, make_renderer

    renderer = make_renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16)
    try:
        assert gl_max_size(renderer) >= 2048
    finally:
        renderer.close()


def test_fps_is_bounded_by_the_log_rate(tmp_path):
    _refused_before_work(tmp_path, "--video", str(tmp_path / "v.mp4"), "--fps", "100000",
                         fragments=("at most 1000", "1 ms"))


def test_a_run_too_long_for_memory_says_how_long_it_can_be_and_leaves_no_folder(tmp_path):
    from armsim.sim.run import available_memory

    _refused_before_work(tmp_path, "--duration", "1e7", fragments=("--duration 1e+07 s", "GiB available", "at most"))
    line = _armsim("run", "circle-dynamic", "--out", str(tmp_path / "run"), "--duration", "1e7").stderr
    longest = float(re.search(r"at most ([\d,]+) s", line).group(1).replace(",", ""))
    # The bound is half the memory available, at the log's bytes per step: of the order of an hour per 10 GiB.
    assert 0 < longest < available_memory() / 2**20
    assert not (tmp_path / "run").exists()


def test_a_duration_too_large_to_count_steps_is_one_line_naming_the_option(tmp_path):
    """1e308 s overflowed the step count (OverflowError) before the memory check could refuse it."""
    _refused_before_work(tmp_path, "--duration", "1e308", fragments=("--duration", "too long"))


def _circle_file(tmp_path, duration: str) -> Path:
    text = (Path(__file__).resolve().parent.parent / "sim" / "scenario_files" / "circle-static.toml").read_text()
    text = re.sub(r"(?m)^duration = .*$", f"duration = {duration}", text)
    path = tmp_path / "long.toml"
    path.write_text(text)
    return path


def test_a_file_duration_too_large_to_count_steps_is_one_line_naming_the_key(tmp_path):
    result = _armsim("run", str(_circle_file(tmp_path, "1e308")), "--out", str(tmp_path / "run"))
    _one_line_error(result, "long.toml", "duration = 1e+308", "out of range")
    assert not (tmp_path / "run").exists()


def test_a_file_that_is_not_utf8_text_is_one_line(tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00duration = 1")
    result = _armsim("run", str(path), "--out", str(tmp_path / "run"))
    _one_line_error(result, "binary.toml", "not UTF-8 text")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("option, value", [("--seed", "-1"), ("--episodes", "0"), ("--workers", "0"),
                                           ("--videos", "-2")])
def test_a_stress_option_out_of_range_is_one_line_and_leaves_no_folder(tmp_path, option, value):
    """--seed -1 reached numpy's generator inside the workers (ValueError) and left its --out behind."""
    args = {"--episodes": "2", option: value}
    result = _armsim("stress", "--out", str(tmp_path / "sweep"), *[x for pair in args.items() for x in pair])
    _one_line_error(result, option, value)
    assert not (tmp_path / "sweep").exists()


def test_a_run_on_an_mjcf_arm_too_long_for_memory_is_refused(tmp_path):
    result = _armsim("run", "tip-circle-static", "--out", str(tmp_path / "run"), "--duration", "1e8")
    _one_line_error(result, "--duration 1e+08 s", "at most")
    assert not (tmp_path / "run").exists()


def test_model_that_is_a_folder_says_so(tmp_path):
    _refused_before_work(tmp_path, "--model", str(tmp_path), fragments=("is a folder", "scene.xml"))


@pytest.mark.parametrize("command", ["run", "compare", "stress"])
def test_qp_solver_without_solver_qp_is_refused(tmp_path, command):
    args = {"run": ["run", "circle-dynamic", "--out", str(tmp_path / "o")],
            "compare": ["compare", "circle-dynamic", "--video", str(tmp_path / "v.mp4")],
            "stress": ["stress", "--episodes", "2", "--out", str(tmp_path / "o")]}[command]
    _one_line_error(_armsim(*args, "--qp-solver", "osqp"), "--qp-solver osqp has no effect", "--solver qp")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args", [["run"], ["run", "circle-dynamic", "--out"], ["stress", "--episodes", "x"],
                                  ["bogus"], ["run", "circle-dynamic", "--out", "x", "--solver", "magic"]])
def test_usage_errors_are_one_line_with_the_help_hint(args):
    result = _armsim(*args)
    _one_line_error(result, "error:", "--help")


# ------------------------------------------------------------------------------------------------ signals

def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        parent = todo.pop()
        for task in Path(f"/proc/{parent}/task").glob("*"):
            try:
                children = (task / "children").read_text().split()
            except OSError:
                continue
            for child in map(int, children):
                if child not in found:
                    found.add(child)
                    todo.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads the process tree from Linux's /proc")
def test_sigkill_of_a_sweep_leaves_no_worker_alive(tmp_path):
    process = subprocess.Popen([sys.executable, "-m", "armsim.sim.cli", "stress", "--episodes", "40", "--workers",
                                "2", "--duration", "3", "--videos", "0", "--quiet", "--out", str(tmp_path / "s")],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_headless_env(),
                               start_new_session=True)
    csv = tmp_path / "s" / "episodes.csv"
    deadline = time.monotonic() + 240
    while not (csv.exists() and len(csv.read_text().splitlines()) > 1):
        assert process.poll() is None and time.monotonic() < deadline, "the sweep did not get going"
        time.sleep(0.1)
    children = _descendants(process.pid)
    assert len(children) >= 2  # the pool's workers (and multiprocessing's resource tracker)
    process.send_signal(signal.SIGKILL)  # the parent only, as `kill -9 PID` does
    process.wait(timeout=30)
    deadline = time.monotonic() + 20
    while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = [pid for pid in children if _alive(pid)]
    for pid in left:  # do not leave them to the next test
        os.kill(pid, signal.SIGKILL)
    assert not left, f"orphaned after the parent's SIGKILL: {left}"


def _wait_for(predicate, process, timeout=240, what="the command did not get going"):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


@pytest.mark.slow
def test_sigterm_during_video_keeps_the_finished_run_and_leaves_no_partial_mp4(tmp_path):
    out, video = tmp_path / "run", tmp_path / "run" / "video.mp4"
    process = subprocess.Popen([sys.executable, "-m", "armsim.sim.cli", "run", "circle-dynamic", "--mode",
                                "kinematic", "--out", str(out), "--video", str(video)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_headless_env())
    _wait_for(lambda: any(out.glob("*.part.mp4")) if out.exists() else False, process)
    time.sleep(0.3)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, stderr
    assert "terminated" in stderr and "Traceback" not in stderr
    assert sorted(p.name for p in out.iterdir()) == ["log.npz", "scenario.toml", "summary.json"]  # no video


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.05, 0.2, 0.5])
def test_sigterm_during_the_run_leaves_no_folder(tmp_path, delay):
    """At several moments of the run (loading kernels, the first steps, the loop): exit 143, one line, no folder.
    (A SIGTERM inside numba's or MuJoCo's C callbacks surfaces as a SystemError, not as the interrupt.)"""
    out = tmp_path / "run"
    process = subprocess.Popen([sys.executable, "-m", "armsim.sim.cli", "run", "circle-static", "--out", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_headless_env())
    _wait_for(out.exists, process)
    time.sleep(delay)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, stderr
    assert "Traceback" not in stderr and stderr.rstrip().endswith("armsim: terminated")
    assert not out.exists()


def test_a_sigterm_whose_exception_python_dropped_still_ends_the_command(tmp_path, monkeypatch, capsys):
    """Python drops an exception raised inside some callbacks (the import lock's: seen once in CI, the run then
    finished with exit 0 and its folder). The signal is still recorded: the output folder's block raises it at its
    end (the folder removed), and a command that returns still exits 143."""
    from armsim.sim import interrupts
    from armsim.sim.cli import main
    from armsim.sim.interrupts import Terminated
    from armsim.sim.output import new_out_dir

    monkeypatch.setitem(interrupts._received, "sigterm", True)  # received, its exception lost
    out = tmp_path / "run"
    with pytest.raises(Terminated), new_out_dir(out):
        (out / "log.npz").write_text("finished")
    assert not out.exists()
    monkeypatch.setattr("armsim.sim.cli.COMMANDS", {"show": lambda args: 0})
    assert main(["show", "circle-static"]) == 143
    assert capsys.readouterr().err.rstrip().endswith("armsim: terminated")
    # Python reports the dropped exception through sys.unraisablehook: a Terminated prints nothing (no
    # "Exception ignored ... Traceback" before the one line); any other exception is still reported.
    monkeypatch.setattr(sys, "unraisablehook", sys.__unraisablehook__)
    interrupts.terminate_like_interrupt()

    class RaisesWhenCollected:  # an exception in __del__ is one Python drops, through sys.unraisablehook
        def __init__(self, error):
            self.error = error

        def __del__(self):
            raise self.error

    try:
        for error in (Terminated("terminated (signal 15)"), ValueError("a real bug")):
            RaisesWhenCollected(error)
        err = capsys.readouterr().err
        assert "ValueError: a real bug" in err and "Terminated" not in err
    finally:
        import signal

        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def test_a_pool_worker_raises_a_dropped_sigterm_again_and_prints_no_traceback(monkeypatch, capsys):
    """In a pool worker, SIGTERM during a task can land inside a weak reference's callback (seen once in CI: the
    worker printed "Exception ignored ... Traceback"). The worker prints nothing for it and raises the signal again,
    so that the task still stops, with Terminated, at the next point where Python can raise."""
    import signal

    from armsim.sim import interrupts, workers
    from armsim.sim.interrupts import Terminated

    monkeypatch.setattr(sys, "unraisablehook", sys.__unraisablehook__)
    monkeypatch.setitem(interrupts._previous_hook, "redeliver", False)
    previous = signal.signal(signal.SIGTERM, workers._on_sigterm)
    interrupts.drop_terminated_tracebacks(redeliver=True)
    monkeypatch.setitem(workers._busy, "task", True)

    class RaisesWhenCollected:
        def __del__(self):
            raise Terminated("terminated (signal 15)")

    try:
        with pytest.raises(Terminated):
            RaisesWhenCollected()  # dropped by Python, then raised again by the hook's signal
            for _ in range(1000):
                time.sleep(0.001)
        assert "Traceback" not in capsys.readouterr().err
    finally:
        signal.signal(signal.SIGTERM, previous)


# ----------------------------------------------------------------------------------- first run and defaults

def test_the_first_steps_cost_is_kept_out_of_wall_time_and_real_time_factor(monkeypatch):
    """A controller whose first step takes 0.4 s (as the kernels' compile does on a fresh install): compile_time
    holds it, wall_time and the real-time factor do not."""
    import armsim.sim.run as run
    from armsim.sim.builtin import get_scenario
    from armsim.sim.scenarios import RunOptions

    make = run.make_controller

    def slow_start(*args, **kwargs):
        controller = make(*args, **kwargs)
        step_into, first = controller.step_into, [True]

        def step(*step_args):
            if first[0]:
                time.sleep(0.4)
                first[0] = False
            step_into(*step_args)

        controller.step_into = step
        return controller

    monkeypatch.setattr(run, "make_controller", slow_start)
    # The one-step controller: its 0.5 s run takes milliseconds, so a loaded machine still leaves the 0.4 s apart.
    summary = run.run_scenario(get_scenario("circle-dynamic"), RunOptions(mode="kinematic", duration=0.5,
                                                                          controller="reactive")).summary
    assert summary["compile_time"] >= 0.4
    assert summary["wall_time"] < 0.2
    assert summary["real_time_factor"] == pytest.approx(summary["duration"] / summary["wall_time"])


def test_one_default_exact_solver_for_every_command():
    from armsim.sim.cli import load_scenario
    from armsim.sim.scenarios import RunOptions
    from armsim.sim.stress import SweepOptions

    parser = build_parser()
    for argv in (["run", "circle-dynamic", "--out", "x", "--solver", "qp"],
                 ["compare", "circle-dynamic", "--video", "x.mp4", "--solver", "qp"]):
        assert load_scenario(parser.parse_args(argv)).options().qp_solver == DEFAULT_QP_SOLVER == "daqp"
    assert parser.parse_args(["stress", "--episodes", "1", "--out", "x"]).qp_solver is None  # -> the default
    assert RunOptions().qp_solver == SweepOptions(episodes=1).qp_solver == DEFAULT_QP_SOLVER


def test_pinv_summary_says_it_kept_no_obstacle_rows_nor_bounds(tmp_path):
    out = tmp_path / "pinv"
    assert main(["run", "circle-dynamic", "--mode", "kinematic", "--solver", "pinv", "--duration", "0.3",
                 "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["options"]["avoidance"] is False and summary["params"]["avoidance"] is False
    assert summary["obstacle_rows"] is False and summary["joint_bounds"] is False
    other = tmp_path / "rnn"
    assert main(["run", "circle-dynamic", "--mode", "kinematic", "--duration", "0.3", "--out", str(other),
                 "--quiet"]) == 0
    summary = json.loads((other / "summary.json").read_text())
    assert summary["obstacle_rows"] is True and summary["joint_bounds"] is True


# ------------------------------------------------------------------------------------------------ the README

def _readme_commands() -> list[str]:
    """Every `armsim ...` command the README gives in a code span or block (not the synopsis of options)."""
    readme = (ROOT / "README.md").read_text()
    spans = re.findall(r"`(armsim [^`]+)`", readme)
    blocks = [line.split("&&")[-1].strip() for line in re.findall(r"^(?:.*&& )?(armsim .+)$", readme, re.M)]
    commands = {c.strip() for c in spans + blocks if "[" not in c and "..." not in c}
    # A synopsis with placeholders (SCENARIO, RUN_DIR, N) is not a command to type.
    return sorted(c for c in commands if not re.search(r"\b[A-Z][A-Z_]+\b", c))


def test_every_readme_command_parses():
    parser = build_parser()
    commands = _readme_commands()
    assert any(c.startswith("armsim run circle-dynamic") for c in commands)
    assert any(c.startswith("armsim stress") for c in commands)
    for command in commands:
        words = shlex.split(command, comments=True)[1:]
        words = words[:next((i for i, w in enumerate(words) if w in (">", "|", "&&")), len(words))]  # shell
        try:
            parser.parse_args(words)
        except SystemExit:
            pytest.fail(f"README command does not parse: {command}")


def test_readme_states_reproduces_run_count():
    from armsim.sim.reproduce import reproduce_plan

    runs, compares = reproduce_plan("physics", "avoidance")
    readme = (ROOT / "README.md").read_text()
    assert f"{len(runs)} runs" in readme and f"{compares} compare videos" in readme


@pytest.mark.slow
def test_sigterm_during_reproduce_keeps_finished_runs_and_removes_the_rest(tmp_path):
    out = tmp_path / "rep"
    process = subprocess.Popen([sys.executable, "-m", "armsim.sim.cli", "reproduce", "--out", str(out), "--mode",
                                "kinematic", "--videos", "none", "--workers", "2", "--quiet"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_headless_env())
    # A run counts as finished once the parent has its result: wait until several are written, then a little.
    _wait_for(lambda: len(list((out / "runs").glob("*/summary.json"))) >= 4 if (out / "runs").exists() else False,
              process)
    time.sleep(0.3)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, stderr
    assert "Traceback" not in stderr and stderr.rstrip().endswith("armsim: terminated")
    runs = sorted((out / "runs").iterdir())
    assert runs and all((run / "summary.json").is_file() and (run / "log.npz").is_file() for run in runs)
    assert not list(out.rglob("*.tmp*")) and not list(out.rglob("*.part.mp4"))
    assert not (out / "report.md").exists()  # the report is not written from part of the runs


def test_kernels_are_cached_per_source_version(tmp_path, monkeypatch):
    """A fresh cache folder named by the source's hash gets the compiled kernels; any change to any source file
    (a callee in another file included) names another folder."""
    env = _headless_env(XDG_CACHE_HOME=str(tmp_path / "cache"))
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("ARMSIM_KERNEL_CACHE", None)
    # A few small kernels (the chain's state, its nearest points, the servo integrator), not a whole run: what is
    # checked is where compiled code goes, not how much of it there is.
    code = ("import os\nimport numpy as np\nfrom armsim.controller import PlanarChain, nearest_points\n"
            "from armsim.sim.servo import integrate_reference\n"
            "state = PlanarChain([0.3] * 4).state(np.zeros(4), np.zeros(4))\n"
            "nearest_points(state.points, np.zeros((1, 2)))\n"
            "integrate_reference(np.zeros(4), np.zeros(4), np.zeros(4), 1e-3)\n"
            "print(os.environ['NUMBA_CACHE_DIR'])\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr
    from armsim.controller import kernel_cache

    folder = Path(result.stdout.strip())
    assert folder == tmp_path / "cache" / "armsim" / f"numba-{kernel_cache.source_hash()}"
    assert len(list(folder.rglob("*.nbi"))) >= 3  # one index per kernel compiled
    copy = tmp_path / "src" / "controller"
    copy.mkdir(parents=True)
    (copy / "a.py").write_text("x = 1\n")
    monkeypatch.setattr(kernel_cache, "_PACKAGES", (copy,))
    before = kernel_cache.source_hash()
    (copy / "a.py").write_text("x = 2\n")
    assert kernel_cache.source_hash() != before


def test_a_simulation_and_the_video_checks_import_no_video_code():
    """``armsim run`` checks ``--video`` and runs the simulation before any frame: neither imports the frame,
    overlay or encoder code (PIL, imageio), which load only when a video is written."""
    code = ("import sys\n"
            "import armsim.sim.cli, armsim.sim.run\n"
            "from armsim.sim.render import check_video_request, check_gl_environment\n"
            "from armsim.sim.run import run_scenario\n"
            "from armsim.sim.scenarios import RunOptions\nfrom armsim.sim.builtin import get_scenario\n"
            "run_scenario(get_scenario('circle-dynamic').with_changes(duration=0.05), RunOptions())\n"
            "heavy = [m for m in sys.modules if m.split('.')[0] in ('PIL', 'imageio', 'imageio_ffmpeg')\n"
            "         or m in ('armsim.sim.render.frames', 'armsim.sim.render.overlay', 'armsim.sim.render.video')]\n"
            "print(sorted(heavy))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout
