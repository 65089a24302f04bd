"""The scenario file format: one definition of every key, from which the loader checks a file and the JSON Schema
(``sim/scenario_files/scenario.schema.json``) is generated.

A definition is a tree of :class:`Spec` nodes. ``Spec.check(value, key, problems)`` returns the value with its
defaults filled in and appends one line per problem to ``problems`` (all problems of a file, not the first);
``Spec.schema()`` returns the node's JSON Schema. :data:`FORMAT` is the whole file; :func:`dump_toml` writes a
checked file back as TOML that reads back to the same values (floats are written with ``repr``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re

from armsim.controller.params import (
    CONTROLLERS,
    DEFAULT_ARM_CONTROLLER,
    DEFAULT_CONTROLLER,
    GENERIC_NETWORK,
    JOINT_LIMIT_MODES,
    NON_NEGATIVE_PARAMS,
    OBSTACLE_ROW_MODES,
    POSITIVE_PARAMS,
    Params,
)
from armsim.controller.solvers import DEFAULT_QP_SOLVER, SOLVER_KINDS

#: The portable scenarios (:mod:`sim.portable` lays them out on any arm), each with what it is; here, beside the
#: format, so that the command line names them without loading MuJoCo.
PORTABLE = {
    "tip-circle-static": "0.1 m tip circle through the start tip, a static sphere beside the arm's middle",
    "tip-circle-dynamic": "the same circle, a sphere crossing it at 0.05 m/s",
    "elbow-sphere": "a 0.1 m tip circle in a plane tilted 30 degrees, a static sphere near the elbow",
    "crossing-sphere": "the tilted circle, a sphere crossing the workspace over the forearm at 0.3 m/s",
    "sweeping-bar": "the tilted circle, a box bar sweeping over the arm along its length at 0.1 m/s",
    "spinning-capsule": "the tilted circle, a capsule beside the forearm spinning at 1 rad/s",
    "periodic-circle": "the tilted circle for three turns past the elbow sphere: joint drift per turn",
    "mixed-obstacles": "the tilted circle, the elbow sphere, a box crossing over the forearm at 0.1 m/s and a "
                       "capsule spinning at 0.5 rad/s beside it",
}

#: The version of the format this code reads (the ``format`` key).
FORMAT_VERSION = 1
#: Marks a key that has no default: it must be given.
REQUIRED = object()
#: The longest run or episode [s] a scenario file or a command takes: 1e12 control steps, past what a log can hold
#: in memory anyway (the memory check then says how long a run can be on the machine).
MAX_DURATION = 1e9


def _show(value) -> str:
    text = json.dumps(value) if isinstance(value, (str, list, dict)) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "an array",
            dict: "a table"}.get(type(value), type(value).__name__)


class Spec:
    """One node of the format: what a value may be, its description, how to check it and its JSON Schema."""

    description = ""

    def check(self, value, key: str, problems: list[str]):
        raise NotImplementedError

    def schema(self) -> dict:
        raise NotImplementedError

    def _with_description(self, schema: dict) -> dict:
        return {"description": self.description, **schema} if self.description else schema


def _bounds(kind: str, **bounds) -> dict:
    """A JSON Schema of type ``kind`` with the bounds that are set (``minimum=...``, ``exclusiveMinimum=...``)."""
    return {"type": kind, **{name: value for name, value in bounds.items() if value is not None}}


class Number(Spec):
    """A finite number (an integer is taken as a float) within optional bounds."""

    def __init__(self, description: str = "", minimum=None, maximum=None, exclusive_minimum=None, nonzero=False):
        self.description, self.minimum, self.maximum = description, minimum, maximum
        self.exclusive_minimum, self.nonzero = exclusive_minimum, nonzero

    def allowed(self) -> str:
        parts = []
        if self.exclusive_minimum is not None:
            parts.append(f"> {self.exclusive_minimum:g}")
        if self.minimum is not None:
            parts.append(f">= {self.minimum:g}")
        if self.maximum is not None:
            parts.append(f"<= {self.maximum:g}")
        if self.nonzero:
            parts.append("not 0")
        return "a number" + (" " + " and ".join(parts) if parts else "")

    def check(self, value, key, problems):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            problems.append(f"{key} = {_show(value)}: expected {self.allowed()}, got {_type_name(value)}"
                            if not isinstance(value, float) else f"{key} = {value!r}: expected {self.allowed()}")
            return None
        value = float(value)
        if ((self.exclusive_minimum is not None and not value > self.exclusive_minimum)
                or (self.minimum is not None and value < self.minimum)
                or (self.maximum is not None and value > self.maximum) or (self.nonzero and value == 0)):
            problems.append(f"{key} = {value!r}: out of range; allowed: {self.allowed()}")
            return None
        return value

    def schema(self):
        out = _bounds("number", minimum=self.minimum, maximum=self.maximum, exclusiveMinimum=self.exclusive_minimum)
        if self.nonzero:
            out["not"] = {"const": 0}
        return self._with_description(out)


class Integer(Spec):
    """An integer within optional bounds."""

    def __init__(self, description: str = "", minimum=None, maximum=None):
        self.description, self.minimum, self.maximum = description, minimum, maximum

    def check(self, value, key, problems):
        if isinstance(value, bool) or not isinstance(value, int):
            problems.append(f"{key} = {_show(value)}: expected an integer, got {_type_name(value)}")
            return None
        if (self.minimum is not None and value < self.minimum) or (self.maximum is not None and value > self.maximum):
            bounds = " and ".join(x for x in (f">= {self.minimum}" if self.minimum is not None else "",
                                              f"<= {self.maximum}" if self.maximum is not None else "") if x)
            problems.append(f"{key} = {value}: out of range; allowed: an integer {bounds}")
            return None
        return value

    def schema(self):
        return self._with_description(_bounds("integer", minimum=self.minimum, maximum=self.maximum))


class Boolean(Spec):
    def __init__(self, description: str = ""):
        self.description = description

    def check(self, value, key, problems):
        if not isinstance(value, bool):
            problems.append(f"{key} = {_show(value)}: expected true or false, got {_type_name(value)}")
            return None
        return value

    def schema(self):
        return self._with_description({"type": "boolean"})


class String(Spec):
    """A string, one of ``choices`` if given."""

    def __init__(self, description: str = "", choices: tuple | None = None):
        self.description, self.choices = description, choices

    def check(self, value, key, problems):
        if not isinstance(value, str):
            problems.append(f"{key} = {_show(value)}: expected a string, got {_type_name(value)}")
            return None
        if self.choices is not None and value not in self.choices:
            problems.append(f"{key} = {_show(value)}: not allowed; allowed: {', '.join(map(repr, self.choices))}")
            return None
        return value

    def schema(self):
        out = {"type": "string"}
        if self.choices is not None:
            out["enum"] = list(self.choices)
        return self._with_description(out)


class Array(Spec):
    """An array of items of one spec, with a length between ``min_items`` and ``max_items``."""

    def __init__(self, item: Spec, description: str = "", min_items: int = 0, max_items: int | None = None):
        self.item, self.description, self.min_items, self.max_items = item, description, min_items, max_items

    def length_text(self) -> str:
        if self.max_items == self.min_items:
            return f"{self.min_items}"
        return f"{self.min_items} to {self.max_items}" if self.max_items is not None else f"at least {self.min_items}"

    def check(self, value, key, problems):
        if not isinstance(value, list):
            problems.append(f"{key} = {_show(value)}: expected an array of {self.length_text()} items, got "
                            f"{_type_name(value)}")
            return None
        if len(value) < self.min_items or (self.max_items is not None and len(value) > self.max_items):
            problems.append(f"{key}: {len(value)} items; allowed: {self.length_text()}")
            return None
        before = len(problems)
        out = [self.item.check(v, f"{key}[{i}]", problems) for i, v in enumerate(value)]
        if isinstance(self.item, (Table, Choice)):
            return out  # tables that failed are None: the others are checked further (every problem at once)
        return out if len(problems) == before else None

    def schema(self):
        out = {"type": "array", "items": self.item.schema(), "minItems": self.min_items}
        if self.max_items is not None:
            out["maxItems"] = self.max_items
        return self._with_description(out)


def vector(description: str, sizes=(2, 3), **number) -> Array:
    """An array of 2 or 3 numbers (the arm's dimension: 2 for the paper's planar arm, 3 for an MJCF arm)."""
    return Array(Number(**number), description, min(sizes), max(sizes))


class Table(Spec):
    """A table of known keys: ``fields`` maps each key to ``(spec, default)`` (default :data:`REQUIRED` or
    ``None`` for an optional key without a default). Unknown keys are problems."""

    def __init__(self, fields: dict, description: str = ""):
        self.fields, self.description = fields, description

    def check(self, value, key, problems):
        if not isinstance(value, dict):
            problems.append(f"{key or 'the file'}: expected a table, got {_type_name(value)}")
            return None
        where = f"[{key}]" if key else "the top level"
        out = {}
        for name in value:
            if name not in self.fields:
                problems.append(f"{where}: unknown key {name!r}; allowed: {', '.join(self.fields)}")
        for name, (spec, default) in self.fields.items():
            path = f"{key}.{name}" if key else name
            if name in value:
                checked = spec.check(value[name], path, problems)
                if checked is not None:
                    out[name] = checked
            elif default is REQUIRED:
                problems.append(f"{where}: missing key {name!r} ({spec.description or 'required'})")
            elif default is not None:  # checked too, so that a table's own defaults are filled in
                out[name] = spec.check(_copy(default), path, problems)
        return out

    def schema(self):
        return self._with_description({
            "type": "object", "additionalProperties": False,
            "properties": {name: _with_default(spec.schema(), default) for name, (spec, default) in
                           self.fields.items()},
            **({"required": required} if (required := [n for n, (_, d) in self.fields.items() if d is REQUIRED])
               else {})})


class Choice(Spec):
    """A table whose ``kind`` key picks one of ``variants`` (each a :class:`Table` without the ``kind`` key)."""

    def __init__(self, variants: dict[str, Table], description: str = "", default_kind: str | None = None):
        self.variants, self.description, self.default_kind = variants, description, default_kind

    def _kind_spec(self):
        return String("which kind: " + ", ".join(self.variants), tuple(self.variants))

    def check(self, value, key, problems):
        if not isinstance(value, dict):
            problems.append(f"{key}: expected a table, got {_type_name(value)}")
            return None
        kind = value.get("kind", self.default_kind)
        if kind is None:
            problems.append(f"[{key}]: missing key 'kind'; allowed: {', '.join(map(repr, self.variants))}")
            return None
        if self._kind_spec().check(kind, f"{key}.kind", problems) is None:
            return None
        variant = self.variants[kind]
        rest = {k: v for k, v in value.items() if k != "kind"}
        checked = Table({"kind": (self._kind_spec(), None), **variant.fields}).check(rest, key, problems)
        return None if checked is None else {"kind": kind, **checked}

    def schema(self):
        options = []
        for kind, variant in self.variants.items():
            body = variant.schema()
            body["properties"] = {"kind": {"const": kind}, **body["properties"]}
            if self.default_kind != kind:
                body["required"] = ["kind", *body.get("required", [])]
            options.append(body)
        return self._with_description({"type": "object", "oneOf": options})


def _with_default(schema: dict, default) -> dict:
    if default is REQUIRED or default is None:
        return schema
    return {**schema, "default": default}


def _copy(value):
    return json.loads(json.dumps(value))


# ------------------------------------------------------------------------------------------------ the format


def _params_table() -> Table:
    """Every :class:`~controller.params.Params` field, typed and bounded as ``Params`` checks it, described from
    its docstring."""

    described = _attribute_descriptions(Params.__doc__ or "")
    choices = {"barrier": ("exact", "paper"), "joint_limits": JOINT_LIMIT_MODES,
               "obstacle_rows": OBSTACLE_ROW_MODES}
    fields = {}
    for f in dataclasses.fields(Params):
        if f.name == "avoidance":  # a run option ([controller] avoidance), not a parameter to set twice
            continue
        text = described.get(f.name, "")
        text += (" (default: critical damping, 2 sqrt(kappa1))" if f.name == "angle_damping"
                 else f" (default {f.default!r})")
        if f.name == "safety_distance":
            text += "; MJCF arms: surface to surface (mj_geomDistance)"
        elif f.name == "q_limit":
            text += "; MJCF arms: the joints' ranges instead"
        elif f.name in GENERIC_NETWORK:
            text += f"; MJCF arms: {GENERIC_NETWORK[f.name]!r}"
        if f.name in choices:
            spec = String(text, tuple(choices[f.name]))
        elif f.name == "rnn_substeps":
            spec = Integer(text, minimum=1)
        elif f.name in POSITIVE_PARAMS:
            spec = Number(text, exclusive_minimum=0)
        else:  # non-negative, and angle_damping (None, the default, is critical damping: leave the key out)
            assert f.name in NON_NEGATIVE_PARAMS or f.name == "angle_damping", f.name
            spec = Number(text, minimum=0)
        fields[f.name] = (spec, None)
    return Table(fields, "controller parameters (controller/params.py; default: the paper's, changed by the "
                         "controller's name)")


def _attribute_descriptions(doc: str) -> dict[str, str]:
    """``name: text`` entries of a Google-style ``Attributes:`` section, one line each (``a, b: text`` names two)."""
    section = doc.split("Attributes:", 1)[-1]
    out: dict[str, str] = {}
    for match in re.finditer(r"^\s{8}([a-z_0-9, ]+):\s(.*?)(?=^\s{8}[a-z_0-9, ]+:\s|\Z)", section, re.M | re.S):
        text = re.sub(r":\w+:`~?([^`]+)`", r"\1", " ".join(match.group(2).split())).replace("``", "")
        first = re.split(r"\.\s+(?=[A-Z])", text)[0].rstrip(".")
        for name in match.group(1).split(","):
            out[name.strip()] = first
    return out


FRAME = String("'world': coordinates in the world; 'start-tip': relative to the tip's position at the start pose",
               ("world", "start-tip"))
AXES = Array(vector("a unit vector", sizes=(3,)), "3D arms only: the plane's two orthogonal unit vectors u, v "
             "(default [[1, 0, 0], [0, 1, 0]]); a point at plane coordinates (x, y) is centre + x u + y v", 2, 2)
POINTS = Array(vector("a point [m]"), "the points [m]", 2)
TIMES = Array(Number(minimum=0), "the time of each point [s], from 0, increasing", 2)

PATH = Choice({
    "circle": Table({
        "frame": (FRAME, "world"), "centre": (vector("centre [m]"), REQUIRED),
        "radius": (Number("radius [m]", exclusive_minimum=0), REQUIRED),
        "angular_speed": (Number("angular speed [rad/s] (negative: clockwise)", nonzero=True), REQUIRED),
        "phase": (Number("angle at t = 0 [rad]"), 0.0), "axes": (AXES, None)}),
    "epicycle": Table({
        "frame": (FRAME, "world"), "centre": (vector("centre [m]"), REQUIRED),
        "terms": (Array(Array(Number(), "[amplitude m, angular frequency rad/s]", 2, 2),
                        "circles added up: r = centre + sum a [cos(f t), sin(f t)]; the paper's three-ring is "
                        "[[0.05, pi/10], [-0.025, 4 pi/10]]", 1), REQUIRED),
        "period": (Number("the path's period [s] (the drift check's)", exclusive_minimum=0), REQUIRED),
        "axes": (AXES, None)}),
    "lissajous": Table({
        "frame": (FRAME, "world"), "centre": (vector("centre [m]"), REQUIRED),
        "amplitude": (Array(Number(minimum=0), "[a_x, a_y] along the plane's axes [m]", 2, 2), REQUIRED),
        "frequency": (Array(Number(), "[w_x, w_y] [rad/s]: r = centre + a_x sin(w_x t + p_x) u + "
                                      "a_y sin(w_y t + p_y) v", 2, 2), REQUIRED),
        "phase": (Array(Number(), "[p_x, p_y] [rad]", 2, 2), [0.0, 0.0]),
        "period": (Number("the path's period [s], if it has one (the drift check's)", exclusive_minimum=0), None),
        "axes": (AXES, None)}),
    "waypoints": Table({
        "frame": (FRAME, "world"), "points": (POINTS, REQUIRED), "times": (TIMES, REQUIRED),
        "timing": (String("'spline': through every point at its time (Catmull-Rom); 'minimum-jerk': at rest at "
                          "every point, minimum-jerk in between; either stays at the last point after its time",
                          ("spline", "minimum-jerk")), "minimum-jerk"),
        "period": (Number("the path's period [s], if it repeats (the drift check's)", exclusive_minimum=0), None)}),
}, "the tip's desired path")

SHAPES = ("sphere", "capsule", "cylinder", "box", "ellipsoid")
#: How many numbers each shape's ``size`` holds (MuJoCo's geom sizes).
SIZE_COUNT = {"sphere": 1, "capsule": 2, "cylinder": 2, "box": 3, "ellipsoid": 3}

MOTION = Choice({
    "static": Table({"frame": (FRAME, "world"), "position": (vector("centre [m]"), REQUIRED)}),
    "line": Table({"frame": (FRAME, "world"), "start": (vector("centre at t = 0 [m]"), REQUIRED),
                   "velocity": (vector("velocity [m/s]"), REQUIRED)}),
    "circle": Table({"frame": (FRAME, "world"), "centre": (vector("the circle's centre [m]"), REQUIRED),
                     "radius": (Number("radius [m]", exclusive_minimum=0), REQUIRED),
                     "angular_speed": (Number("angular speed [rad/s]"), REQUIRED),
                     "phase": (Number("angle at t = 0 [rad]"), 0.0), "axes": (AXES, None)}),
    "waypoints": Table({"frame": (FRAME, "world"), "points": (POINTS, REQUIRED), "times": (TIMES, REQUIRED)}),
}, "how the obstacle's centre moves; waypoints: a smooth path through each point at its time (Catmull-Rom), "
   "straight on after the last")

OBSTACLE = Table({
    "name": (String("a label for logs and messages"), None),
    "shape": (String("MuJoCo primitive (the paper's arm: sphere)", SHAPES), "sphere"),
    "size": (Array(Number(exclusive_minimum=0), "MuJoCo's geom size [m]: sphere [radius]; capsule, cylinder "
                   "[radius, half-length]; box [half-sizes x, y, z]; ellipsoid [semi-axes x, y, z]", 1, 3), REQUIRED),
    "solid": (Boolean("true: collides with the arm in physics; false: a ghost, distance only"), True),
    "orientation": (Array(Number(), "3D arms: unit quaternion [w, x, y, z] at t = 0", 4, 4), None),
    "spin": (vector("3D arms: angular velocity [rad/s] about the centre, world frame", sizes=(3,)), None),
    "motion": (MOTION, REQUIRED),
})

ARM = Table({
    "model": (String("'paper': the paper's planar four-link arm on its analytic fast path "
                     "(models/four_link_arm); else an MJCF file, relative to this file"), REQUIRED),
    "ee": (String("an MJCF arm's end effector: a site or a body"), None),
    "q0": (Array(Number(), "start pose [rad] (default: the model's 'home' keyframe, else its reference pose; the "
                           "paper's arm: required)", 1), None),
    "dq0": (Array(Number(), "the paper's arm: start joint velocities [rad/s] (default 0; MJCF arms start at rest)",
                  1), None),
    "link_lengths": (Array(Number(exclusive_minimum=0), "the paper's arm: link lengths [m] (default the paper's)",
                           2), None),
    "add_pairs": (Array(Array(String(), "", 2, 2), "MJCF arms: pairs of geom names added to the model as <pair>: "
                        "MuJoCo collides them and the barriers take them, whatever their collision bits", 1), None),
    "drop_pairs": (Array(Array(String(), "", 2, 2), "MJCF arms: pairs of geom names (a link's and a static scene "
                         "geom's, or two of the arm's) given no barrier row; MuJoCo still collides them, and a "
                         "contact still counts", 1), None),
})

CAMERA = Table({
    "name": (String("a camera of the model (the paper's arm: default 'top')"), None),
    "azimuth": (Number("3D arms, free camera: azimuth [deg]"), None),
    "elevation": (Number("3D arms, free camera: elevation [deg]"), None),
    "distance": (Number("3D arms, free camera: distance [m]", exclusive_minimum=0), None),
    "lookat": (vector("3D arms, free camera: the point looked at [m]", sizes=(3,)), None),
}, "the video's camera (default: the paper's arm the model's 'top'; 3D arms a three-quarter view framed on the "
   "arm and obstacles)")


def _controller_table() -> Table:

    return Table({
        "name": (String("paper: the paper's fold and barrier; reactive: joint limits that hold, rows that brake "
                        "early; predictive: a plan over a horizon; refuge: predictive, and a "
                        "global search for a clear pose when the obstacles' course closes on the plan (the default "
                        f"on the paper's arm; an MJCF arm's is {DEFAULT_ARM_CONTROLLER})", tuple(CONTROLLERS)),
                 DEFAULT_CONTROLLER),
        "solver": (String("rnn: neural dynamics; rnn-paper: the paper's own network; qp: exact QP; pinv: "
                          "pseudo-inverse (tracking only)", tuple(SOLVER_KINDS)), "rnn"),
        "qp_solver": (String("qpsolvers backend of solver 'qp'"), DEFAULT_QP_SOLVER),
        "objective": (String("bicriteria: minimum acceleration + repetitive motion; man: minimum acceleration "
                             "alone", ("bicriteria", "man")), "bicriteria"),
        "avoidance": (Boolean("include the obstacle rows"), True),
        "params": (_params_table(), {}),
    }, "the controller, its QP solver and its parameters")


def file_format() -> Table:
    """The whole scenario file's definition."""
    return Table({
        "format": (Integer(f"the file format's version ({FORMAT_VERSION})", FORMAT_VERSION, FORMAT_VERSION),
                   FORMAT_VERSION),
        "name": (String("the scenario's name (default: the file's name without .toml)"), None),
        "description": (String("one line"), ""),
        "duration": (Number("run length [s]", exclusive_minimum=0, maximum=MAX_DURATION), REQUIRED),
        "mode": (String("physics: MuJoCo in the loop; kinematic: ideal double integrator", ("physics", "kinematic")),
                 "physics"),
        "arm": (ARM, REQUIRED),
        "path": (PATH, REQUIRED),
        "obstacles": (Array(OBSTACLE, "the obstacles (each on a mocap body)"), []),
        "controller": (_controller_table(), {}),
        "camera": (CAMERA, {}),
    }, "An armsim scenario: an arm, a tip path, obstacles and a controller (docs/scenario_files.md)")


def json_schema() -> dict:
    """The JSON Schema (draft 7, which editors' TOML tools take more widely than later drafts) of the format."""
    return {"$schema": "http://json-schema.org/draft-07/schema#", "title": "armsim scenario",
            **file_format().schema()}


# ------------------------------------------------------------------------------------------- writing TOML


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML for {type(value).__name__}")


def dump_toml(content: dict, header: str = "") -> str:
    """``content`` (a checked file: tables, arrays of tables, scalars and arrays) as TOML text."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]

    def is_table(v):
        return isinstance(v, dict)

    def is_table_array(v):
        return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)

    def table(prefix: str, body: dict, array: bool = False):
        scalars = {k: v for k, v in body.items() if not is_table(v) and not is_table_array(v)}
        if prefix:
            lines.append("")
            lines.append(f"[[{prefix}]]" if array else f"[{prefix}]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items())
        for k, v in body.items():
            if is_table(v) and v:
                table(f"{prefix}.{k}" if prefix else k, v)
            elif is_table_array(v):
                for item in v:
                    table(f"{prefix}.{k}" if prefix else k, item, array=True)

    table("", content)
    return "\n".join(lines).lstrip("\n") + "\n"


# -------------------------------------------------------------------------------------- the key reference


def _type_text(spec: Spec) -> str:
    if isinstance(spec, Number):
        return spec.allowed()
    if isinstance(spec, Integer):
        return "an integer" + (f" >= {spec.minimum}" if spec.minimum is not None else "")
    if isinstance(spec, Boolean):
        return "true or false"
    if isinstance(spec, String):
        return " or ".join(f"`{c}`" for c in spec.choices) if spec.choices else "a string"
    if isinstance(spec, Array):
        return f"{spec.length_text()} x ({_type_text(spec.item)})"
    if isinstance(spec, Choice):
        return "a table: `kind` = " + ", ".join(f"`{k}`" for k in spec.variants)
    return "a table"


def reference_rows(spec: Table | None = None, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """``(key, allowed, default, description)`` of every key of the format, tables' keys after their table's."""
    spec = spec or file_format()
    rows = []
    for name, (child, default) in spec.fields.items():
        key = f"{prefix}{name}"
        shown = ("required" if default is REQUIRED else "-" if default is None or default == {} or default == []
                 else f"`{_toml_value(default)}`")
        item = child.item if isinstance(child, Array) and isinstance(child.item, Table) else child
        rows.append((key + ("[]" if item is not child else ""), _type_text(child) if item is child else
                     "array of tables", shown, child.description))
        if isinstance(item, Choice):
            for kind, variant in item.variants.items():
                rows.extend((f"{k} ({kind})", a, d, text) for k, a, d, text in
                            reference_rows(variant, f"{key}{'[]' if item is not child else ''}."))
        elif isinstance(item, Table):
            rows.extend(reference_rows(item, f"{key}{'[]' if item is not child else ''}."))
    return rows


def reference_markdown() -> str:
    """The key reference of docs/scenario_files.md, as a table."""
    lines = ["| key | allowed | default | what |", "|---|---|---|---|"]
    for key, allowed, default, text in reference_rows():
        lines.append(f"| `{key}` | {allowed} | {default} | {text.replace('|', '/')} |")
    return "\n".join(lines) + "\n"
