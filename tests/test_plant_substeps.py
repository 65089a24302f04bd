"""The MJCF plant's control step over several physics sub-steps: the fused step (physics._advance) leaves the
sub-steps after the split one to the plant and measures only after them; kinematic mode steps no physics. (An
arm's RK4 integrator never reaches the plant: prepare_arm sets implicitfast for the velocity servos.)"""

from pathlib import Path

import numpy as np
import pytest

from armsim.sim.portable import simulate

ARM = Path(__file__).resolve().parent.parent / "models" / "seven_dof_arm" / "seven_dof_arm.xml"


def _scene(tmp_path: Path, option: str) -> str:
    """The seven-joint arm with ``option`` (an ``<option>`` element's attributes) after its own."""
    path = tmp_path / f"arm_{abs(hash(option))}.xml"
    path.write_text(f'<mujoco model="substeps">\n  <include file="{ARM}"/>\n  <option {option}/>\n</mujoco>\n')
    return str(path)


def _run(model: str, mode: str):
    return simulate("tip-circle-dynamic", model, "ee", solver="rnn", mode=mode, controller="reactive",
                    duration=0.6)


@pytest.mark.parametrize("option", ['timestep="0.0005"', 'timestep="0.00025"'])
def test_physics_sub_steps_track_as_one_split_step_does(tmp_path, option):
    reference = _run(str(ARM), "physics")
    run = _run(_scene(tmp_path, option), "physics")
    s = run.summary
    assert s["contact_steps"] == 0 and s["joint_limit_violations"] == 0
    assert s["max_servo_error"] < 2e-3, s["max_servo_error"]
    # Another integration of the same servos: the same motion to within the servo's error, not to the bit.
    q, q_ref = run.arrays["q"], reference.arrays["q"]
    assert q.shape == q_ref.shape
    assert 0.0 < float(np.abs(q - q_ref).max()) < 5e-3
    tip_error = np.linalg.norm(run.arrays["tip"] - run.arrays["tip_des"], axis=1)
    assert float(tip_error[-100:].max()) < 5e-3


def test_kinematic_mode_steps_no_physics_whatever_the_timestep(tmp_path):
    """Kinematic mode integrates the joints exactly and only measures geometry: a model timestep of 0.5 ms (two
    physics sub-steps per control step) gives the same run to the bit as 1 ms."""
    reference = _run(str(ARM), "kinematic")
    run = _run(_scene(tmp_path, 'timestep="0.0005"'), "kinematic")
    for name in ("q", "dq", "tip", "min_distance"):
        assert np.array_equal(run.arrays[name], reference.arrays[name]), name
