"""The parameter schema of ham_rc, and reading ROS 2 parameter files against it.

A config file is a ROS 2 parameter file (``node_name: ros__parameters: {...}``). Parameters of
the experiment itself (mode, period, rate, reference, cost weights) live under ``/**`` so every
node sees them; parameters of one node live under that node's name (``plant``, ``supervisor``)
or under ``/**``. :data:`SCHEMA` is the one source of truth: the offline twin validates files
against it, the ROS nodes declare their parameters from it (descriptions, ranges, read-only
flags), and the README's parameter table is written from it. Pure Python: no rclpy here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ham_rc_msgs_py.errors import ConfigError

__all__ = [
    "SHARED",
    "NODES",
    "ConfigError",
    "Param",
    "SCHEMA",
    "params_for",
    "validate_value",
    "validate_parameters",
    "read_parameter_file",
    "parse_parameter_text",
    "merge_sections",
]

SHARED = "/**"
NODES = ("plant", "learner", "supervisor")


@dataclass(frozen=True)
class Param:
    """One parameter: name, type, default (None: required), bounds and documentation.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``float[]``, ``str[]``. ``owner`` is the
    node that uses it (``SHARED``: every node). ``read_only`` parameters cannot change while
    a node runs; ``lower``/``upper`` bound numbers (``lower_open``: strictly greater).
    """

    name: str
    kind: str
    default: Any
    description: str
    owner: str = SHARED
    lower: float | None = None
    upper: float | None = None
    lower_open: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None
    read_only: bool = True
    modes: tuple[str, ...] = ("tracking", "optimal")


_P = Param
SCHEMA: tuple[Param, ...] = (
    _P("mode", "str", None, "experiment: tracking (§4.1, cost 26) or optimal (§4.2, cost 28)",
       choices=("tracking", "optimal")),
    _P("period_s", "float", None, "period L of the task [s]", lower=0.0, lower_open=True),
    _P("rate_hz", "float", 1000.0, "sample rate of plant, learner and supervisor [Hz]",
       lower=0.0, lower_open=True),
    _P("joint_names", "str[]", ["joint1", "joint2"], "names of the two joints in JointState",
       length=2),
    _P("reference.theta2_start_fraction", "float", 0.375,
       "θ2_d bump starts at this fraction of L and ends at 1 minus it", lower=0.0, upper=0.499,
       modes=("tracking",)),
    _P("reference.theta2_amplitude", "float", 1.0, "peak of the θ2_d bump at L/2 [rad]",
       modes=("tracking",)),
    _P("optimal.k_d", "float", None, "weight k_d of the via-pose term of (28)", lower=0.0,
       modes=("optimal",)),
    _P("optimal.k_t", "float", None, "weight k_t of the time-symmetry term of (28)", lower=0.0,
       modes=("optimal",)),
    _P("optimal.k_u", "float", None, "weight k_u of the input term of (28)", lower=0.0,
       modes=("optimal",)),
    _P("optimal.delta_s", "float", None, "half-width δ of each window of F(t) [s]", lower=0.0,
       lower_open=True, modes=("optimal",)),
    _P("optimal.via_times_s", "float[]", None, "times t_i of the desired poses [s]",
       modes=("optimal",)),
    _P("optimal.via_poses", "float[]", None,
       "desired poses (θ1, θ2) at the t_i, flattened: [θ1(t_1), θ2(t_1), θ1(t_2), …] [rad]",
       modes=("optimal",)),
    # plant
    _P("arm.b1", "float", 2.292, "inertia parameter b1 [kg m²]", owner="plant", lower=0.0,
       lower_open=True),
    _P("arm.b2", "float", 0.600, "inertia parameter b2 [kg m²]", owner="plant", lower=0.0,
       lower_open=True),
    _P("arm.b3", "float", 0.750, "inertia parameter b3 [kg m²]", owner="plant", lower=0.0),
    _P("arm.d1", "float", 0.2415, "friction d1 [N m s/rad]", owner="plant", lower=0.0),
    _P("arm.d2", "float", 0.2457, "friction d2 [N m s/rad]", owner="plant", lower=0.0),
    _P("kp", "float[]", None, "diagonal of the PD stiffness K_P [N m/rad]", owner="plant",
       length=2, lower=0.0, lower_open=True),
    _P("kd", "float[]", None, "diagonal of the PD damping K_D [N m s/rad]", owner="plant",
       length=2, lower=0.0),
    _P("initial_position", "float[]", [0.0, 0.0], "joint angles at Step 0 [rad]",
       owner="plant", length=2),
    _P("substeps", "int", 1, "RK4 steps per sample (input held over all of them)",
       owner="plant", lower=1),
    _P("sim_time_consumers", "str[]", ["learner"],
       "sim time: nodes whose sample acks the plant waits for (flow control)", owner="plant"),
    _P("max_rest_s", "float", 30.0, "watchdog: longest rest waited for ‖x‖ < b before a fault [s]",
       owner="plant", lower=0.0, lower_open=True),
    _P("max_position", "float", 3.0, "watchdog: |θ_j| beyond this aborts the period (ū = 0) [rad]",
       owner="plant", lower=0.0, lower_open=True),
    _P("max_velocity", "float", 20.0, "watchdog: |θ̇_j| beyond this aborts the period (ū = 0) "
       "[rad/s]", owner="plant", lower=0.0, lower_open=True),
    _P("drop_samples", "float[]", [], "test hook: [first, count, ...] pairs of sample indices the "
       "plant integrates but does not publish", owner="plant"),
    _P("realtime_priority", "int", 0, "real time: SCHED_FIFO priority of the sample thread (1–99; "
       "0 = normal scheduling; needs the privilege, else a warning)", owner="plant", lower=0,
       upper=99),
    _P("clock_every", "int", 10, "sim time: publish /clock every this many samples", owner="plant",
       lower=1),
    _P("input_limit", "float[]", [500.0, 500.0],
       "saturation |ū_j| ≤ limit_j of the feed-forward torque [N m]", owner="plant", length=2,
       lower=0.0, lower_open=True),
    _P("input_policy", "str", "clip", "feed-forward beyond input_limit: clip (saturate) or "
       "refuse (play ū = 0 for that period)", owner="plant", choices=("clip", "refuse")),
    _P("checkpoint_path", "str", "", "learner: file its memory is saved to after every update "
       "and restored from at start ('' = none)", owner="learner"),
    # supervisor
    _P("gain", "float", None, "learning gain K of the update law", owner="supervisor",
       lower=0.0, lower_open=True, read_only=False),
    _P("gain_decay", "float", 1.0, "K(i) = gain · gain_decay^(i−1); 1 keeps K constant",
       owner="supervisor", lower=0.0, lower_open=True, upper=1.0, read_only=False),
    _P("epsilon", "float", 1.0, "perturbation size ε (1 reproduces the paper)",
       owner="supervisor", lower=0.0, lower_open=True, read_only=False),
    _P("error_bound", "float", None, "b of eq. (8): rest until ‖(q, q̇)‖ < b [rad, rad/s]",
       owner="supervisor", lower=0.0, lower_open=True, read_only=False),
    _P("max_periods", "int", 60, "periods to run in all (base, perturbed and frozen)",
       owner="supervisor", lower=1, read_only=False),
    _P("stop_rule", "str", "paper", "paper: freeze on the first cost increase (eq. 10); "
       "safeguarded: back off K and retry first", owner="supervisor",
       choices=("paper", "safeguarded"), read_only=False),
    _P("freeze_replay", "str", "stopped", "input replayed once frozen: stopped = ū(i_stp) as "
       "in the paper, best = the last accepted one", owner="supervisor",
       choices=("stopped", "best"), read_only=False),
    _P("backoff_factor", "float", 0.5, "safeguarded rule: K ← factor · K on a cost increase",
       owner="supervisor", lower=0.0, lower_open=True, upper=0.999, read_only=False),
    _P("max_backoffs", "int", 3, "safeguarded rule: consecutive back-offs before freezing",
       owner="supervisor", lower=0, read_only=False),
    _P("state_path", "str", "", "file the procedure's state is saved to after every event and "
       "restored from at start ('' = none)", owner="supervisor"),
    _P("autostart", "bool", True, "start the experiment as soon as the node is up (else call "
       "the start service)", owner="supervisor"),
)
_BY_NAME = {p.name: p for p in SCHEMA}


def validate_value(param: Param, value: Any, where: str | None = None) -> Any:
    """Return ``value`` converted to ``param``'s type; raise ConfigError naming the key."""
    key = where or param.name

    def fail(why: str) -> ConfigError:
        return ConfigError(f"{key}: {why}, got {value!r}")

    def number(v: Any, integral: bool) -> float | int:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise fail("must be a number")
        if integral and not (isinstance(v, int) or float(v).is_integer()):
            raise fail("must be a whole number")
        v = int(v) if integral else float(v)
        if not math.isfinite(v):
            raise fail("must be finite")
        if param.lower is not None:
            if param.lower_open and not v > param.lower:
                raise fail(f"must be > {param.lower:g}")
            if not param.lower_open and not v >= param.lower:
                raise fail(f"must be >= {param.lower:g}")
        if param.upper is not None and not v <= param.upper:
            raise fail(f"must be <= {param.upper:g}")
        return v

    if param.kind in ("float", "int"):
        return number(value, param.kind == "int")
    if param.kind == "bool":
        if not isinstance(value, bool):
            raise fail("must be true or false")
        return value
    if param.kind == "str":
        if not isinstance(value, str):
            raise fail("must be a string")
        if param.choices and value not in param.choices:
            raise fail(f"must be one of {', '.join(param.choices)}")
        return value
    if param.kind in ("float[]", "str[]"):
        if not isinstance(value, (list, tuple)):
            raise fail("must be a list")
        if param.length is not None and len(value) != param.length:
            raise fail(f"must have {param.length} elements")
        if param.kind == "str[]":
            if not all(isinstance(v, str) for v in value):
                raise fail("must be a list of strings")
            return list(value)
        return [number(v, False) for v in value]
    raise AssertionError(f"unknown kind {param.kind}")  # pragma: no cover


def _flatten(prefix: str, tree: dict[str, Any], out: dict[str, Any]) -> None:
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            _flatten(f"{name}.", value, out)
        else:
            out[name] = value


def read_parameter_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file into ``{section: {dotted.name: value}}``.

    Raises ConfigError if the file is not a mapping of node sections with ``ros__parameters``.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    return parse_parameter_text(text, str(path))


def parse_parameter_text(text: str, source: str = "<text>") -> dict[str, dict[str, Any]]:
    """Parse the text of a ROS 2 parameter file into ``{section: {dotted.name: value}}``.

    ``source`` names the text in error messages (a path, or e.g. a bag's custom data key).
    Raises ConfigError if it is not a mapping of node sections with ``ros__parameters``.
    """
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML ({exc})") from None
    if not isinstance(tree, dict):
        raise ConfigError(f"{source}: a ROS parameter file is a mapping of node names")
    sections: dict[str, dict[str, Any]] = {}
    for node, body in tree.items():
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters"), dict):
            raise ConfigError(f"{node}: section needs a 'ros__parameters' mapping")
        flat: dict[str, Any] = {}
        _flatten("", body["ros__parameters"], flat)
        sections[str(node).lstrip("/") if node != SHARED else SHARED] = flat
    return sections


def merge_sections(sections: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Merge file sections into one flat dict, checking every key sits where its node sees it."""
    merged: dict[str, Any] = {}
    # /** first, so that a node's own section overrides it, as in ROS.
    for section in sorted(sections, key=lambda name: name != SHARED):
        if section != SHARED and section not in NODES:
            raise ConfigError(f"{section}: unknown node section (expected /** or {', '.join(NODES)})")
        for key, value in sections[section].items():
            param = _BY_NAME.get(key)
            where = key if section == SHARED else f"{section}.{key}"
            if param is None:
                raise ConfigError(f"{where}: unknown parameter")
            if section != SHARED and param.owner != section:
                owner = "/**" if param.owner == SHARED else param.owner
                raise ConfigError(f"{where}: belongs under {owner}")
            merged[key] = value
    return merged


def params_for(node: str) -> tuple[Param, ...]:
    """Return the parameters a node declares: the shared ones and its own."""
    return tuple(p for p in SCHEMA if p.owner in (SHARED, node))


def validate_parameters(values: dict[str, Any], params: tuple[Param, ...] = SCHEMA) -> dict[str, Any]:
    """Validate a flat ``{name: value}`` dict; fill defaults; return the checked values.

    Parameters not used by the configured ``mode`` are skipped. Raises ConfigError naming the
    key for an unknown key, a missing required value, or a value of the wrong type or range.
    """
    known = {p.name: p for p in params}
    for key in values:
        if key not in known:
            raise ConfigError(f"{key}: unknown parameter")
    if "mode" not in values:
        raise ConfigError("mode: missing (tracking or optimal)")
    mode = validate_value(_BY_NAME["mode"], values["mode"])
    checked: dict[str, Any] = {}
    for param in params:
        if mode not in param.modes:
            continue
        if param.name in values and values[param.name] is not None:
            checked[param.name] = validate_value(param, values[param.name])
        elif param.default is None:
            raise ConfigError(f"{param.name}: missing ({param.description})")
        else:
            checked[param.name] = param.default
    return checked


def schema_markdown() -> str:
    """Return the parameter table of the README (generated from :data:`SCHEMA`)."""
    rows = ["| parameter | node | type | default | tunable | meaning |",
            "|---|---|---|---|---|---|"]
    for p in SCHEMA:
        default = "required" if p.default is None else f"`{p.default}`"
        node = "all (`/**`)" if p.owner == SHARED else p.owner
        tunable = "no" if p.read_only else "yes"
        rows.append(f"| `{p.name}` | {node} | {p.kind} | {default} | {tunable} | "
                    f"{p.description.replace('|', '/')} |")
    return "\n".join(rows)


def update_readme(path: str | Path) -> bool:
    """Rewrite the table between the README's parameter markers; return True if it changed."""
    path = Path(path)
    text = path.read_text()
    begin, end = "<!-- parameters:begin -->\n", "\n<!-- parameters:end -->"
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    new = head + begin + schema_markdown() + end + tail
    path.write_text(new)
    return new != text


if __name__ == "__main__":  # python -m ham_rc_msgs_py.params README.md
    import sys

    print("updated" if update_readme(sys.argv[1]) else "unchanged")
