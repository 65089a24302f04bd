"""Write the seven-joint arm's built-in scenario files and the format's JSON Schema into sim/scenario_files/, and
the key reference of docs/scenario_files.md.

The seven-joint arm's files are the portable scenarios (sim/portable.py) laid out on models/seven_dof_arm: every
position as the layout computes it, written with full precision, so that each file runs the same log as the layout,
bit for bit (tests/test_scenario_files.py checks both this and the schema). Run it after a change to the layout,
the arm or the format:

    python scripts/write_scenario_files.py
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from armsim.sim.portable import CLEARANCE, DEFAULT_ARM, PORTABLE, lay_out, obstacle_specs
from armsim.sim.scenario_file import BUILTIN_DIR, SCHEMA_PATH
from armsim.sim.scenario_format import dump_toml, json_schema, reference_markdown

DOCS = Path(__file__).resolve().parent.parent / "docs" / "scenario_files.md"


def arm_scenario_content(name: str) -> dict:
    """Portable scenario ``name`` laid out on the seven-joint arm, as the tables of a scenario file."""
    from armsim.sim.model import prepare_arm
    from armsim.sim.mujoco_robot import MujocoRobot

    model, ee = DEFAULT_ARM
    arm = prepare_arm(model, ee, obstacle_specs(name))
    robot = MujocoRobot(arm.model, ee)
    laid = lay_out(name, arm.model, robot, arm.home)
    path = laid.path
    obstacles = []
    for plan in laid.obstacles:
        size = [float(x) for x in plan.size]
        size = size[:{"sphere": 1, "capsule": 2, "cylinder": 2}.get(plan.kind, 3)]
        moving = bool(np.any(np.asarray(plan.velocity) != 0))
        motion = ({"kind": "line", "start": plan.start.tolist(), "velocity": np.asarray(plan.velocity).tolist()}
                  if moving else {"kind": "static", "position": plan.start.tolist()})
        entry = {"shape": plan.kind, "size": size}
        if np.any(np.asarray(plan.orientation) != np.array([1.0, 0.0, 0.0, 0.0])):
            entry["orientation"] = np.asarray(plan.orientation).tolist()
        if np.any(np.asarray(plan.spin) != 0):
            entry["spin"] = np.asarray(plan.spin).tolist()
        obstacles.append({**entry, "motion": motion})
    return {
        "format": 1, "description": PORTABLE[name], "duration": float(laid.duration),
        "arm": {"model": os.path.relpath(model, BUILTIN_DIR), "ee": ee},
        "path": {"kind": "circle", "centre": list(path.centre), "radius": path.radius,
                 "angular_speed": path.angular_speed, "axes": [list(a) for a in path.axes]},
        "obstacles": obstacles,
        "controller": {"name": "reactive", "solver": "rnn", "params": {"safety_distance": CLEARANCE}},
    }


HEADER = ("{description}.\n"
          "The portable scenario {name!r} (sim/portable.py) laid out on the seven-joint arm of models/seven_dof_arm:\n"
          "written by scripts/write_scenario_files.py, every number as the layout computes it. On another arm the\n"
          "layout itself runs: armsim run {name} --model ARM.xml --ee NAME.")


def main() -> None:
    for name in PORTABLE:
        content = arm_scenario_content(name)
        path = BUILTIN_DIR / f"{name}.toml"
        path.write_text(dump_toml(content, HEADER.format(description=PORTABLE[name][0].upper() + PORTABLE[name][1:],
                                                         name=name)))
        print(f"wrote {path}")
    SCHEMA_PATH.write_text(json.dumps(json_schema(), indent=1) + "\n")
    print(f"wrote {SCHEMA_PATH}")
    DOCS.write_text(with_reference(DOCS.read_text()))
    print(f"wrote the key reference of {DOCS}")


def with_reference(text: str) -> str:
    """docs/scenario_files.md's text with the key reference between its markers generated afresh."""
    begin, end = "<!-- keys begin -->\n", "<!-- keys end -->"
    head, rest = text.split(begin, 1)
    return head + begin + reference_markdown() + end + rest.split(end, 1)[1]


if __name__ == "__main__":
    main()
