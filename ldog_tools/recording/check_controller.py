"""Re-run a recorded walk's controller in-process and compare its commands with the recorded ones.

Every recorded TorqueCommand answered one RobotState; a fresh ``WholeBodyController`` (the
core the ``ldog_controller`` node runs) is fed the same states in the same order, with the
WalkPlan in force at each state (the latest one logged before it), and its commands, as they
go on the wire, are compared with the recorded ones field by field: effort (u_ff, N m),
position (rad), velocity (rad/s), kp, kd, contact_forces_predicted (N) and kf. With the same
code and parameters the result is bit-identical; a changed gain (``overrides``) shows how
far the commands move.

Parameters: ``config/controller.yaml`` (the bag does not record them) with the variant the
recorded diagnostics name and the servo setting the recorded commands show (any command
with servo gains: ``onboard``, else ``host``), then ``variant`` and ``overrides``. A bag
whose TorqueCommand has the pure-torque layout from before the servo fields is checked
against a ``servo: host`` controller, effort only (its commands were whole torques).
Commands the node's wall-clock staleness path sent (``no_state``: damping with the last
tick, no matching step) cannot be replayed; they are skipped and counted. Safety-state
ticks (tilt, bad_plan) are compared: the fresh controller goes through the same logic.
"""

from __future__ import annotations

import bisect
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ldog_tools.recording.bag import BagError, BagMessage, BagReader, MessageDecoder
from msg_defs import contract
from msg_defs.errors import LdogError, MessageError, check_range
from msg_defs.servo_command import SERVO_SETTINGS

NO_STATE = "no_state"
"""The node's wall-clock staleness state (ldog_control/node.py): not replayable."""
CONFIG_FILE, CONFIG_NODE = "controller", "ldog_controller"
HOLD_KEYS: tuple[str, ...] = ("sway_amplitude", "sway_period")
"""Node keys that change the commands (the hold-mode sway); ``wait_for_plan`` does not matter here."""
HOST_SERVO, ONBOARD_SERVO = SERVO_SETTINGS
COMPARED_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("effort", "tau_ff", "N m"), ("position", "q_ref", "rad"), ("velocity", "v_ref", "rad/s"),
    ("kp", "kp", "N m/rad"), ("kd", "kd", "N m s/rad"), ("contact_forces_predicted", "f_hat", "N"),
    ("kf", "kf", ""))
"""(TorqueCommand field, ServoCommand attribute, unit) of everything compared."""
EFFORT_ONLY = COMPARED_FIELDS[:1]
LEGACY_LAYOUT = "recorded with the pure-torque TorqueCommand layout from before the servo fields"
LEGACY_LAYOUT_NOTE = f"{LEGACY_LAYOUT}: effort compared with a servo: {HOST_SERVO} controller"
_AXES = ("x", "y", "z")
_ELEMENTS = {"f_hat": tuple(f"{foot} {axis}" for foot in contract.FOOT_FRAMES for axis in _AXES),
             "kf": contract.FOOT_FRAMES}
"""Element labels of the per-foot fields; the others are per joint."""


class CheckInputError(LdogError):
    """The bag or the options cannot be checked (missing topics, unknown variant or parameter)."""


@dataclass(frozen=True)
class CheckResult:
    """How a fresh controller's commands compare with a bag's (torques in N m)."""

    bag: Path
    variant: str
    variant_source: str
    overrides: dict[str, Any]
    ticks_compared: int
    first_tick: int
    last_tick: int
    max_abs_deviation: float
    worst_tick: int | None
    worst_field: str | None
    """The TorqueCommand field of the largest deviation (``effort``, ``kp`` ...)."""
    worst_element: str | None
    """Its joint (or foot, and axis of F̂)."""
    worst_recorded: float
    worst_fresh: float
    ticks_differing: int
    identical: bool
    skipped_no_state: int
    skipped_unmatched: int
    safety_mismatches: int
    refused_plans: int
    duration_s: float
    warnings: list[str] = field(default_factory=list)
    servo: str = ONBOARD_SERVO
    servo_source: str = ""
    legacy_layout: bool = False
    """The bag's TorqueCommand has the pure-torque layout from before the servo fields (effort only)."""
    resent_plans: int = 0
    """Plans logged again unchanged (sent to a late subscriber): kept running, as the node does."""

    @property
    def worst_unit(self) -> str:
        return next((unit for name, _, unit in COMPARED_FIELDS if name == self.worst_field), "")

    def passed(self, tolerance: float = 0.0) -> bool:
        """Identical, or no compared value deviates more than ``tolerance`` (in its field's unit)."""
        return self.identical or self.max_abs_deviation <= tolerance

    def report_lines(self, tolerance: float = 0.0) -> list[str]:
        """A human-readable report; the last line says PASS or FAIL."""
        given = ", ".join(f"{k}={v}" for k, v in self.overrides.items()) or "none"
        lines = [f"check-controller   bag {self.bag}",
                 f"variant            {self.variant} ({self.variant_source})",
                 f"servo              {self.servo} ({self.servo_source})",
                 f"parameters         config/{CONFIG_FILE}.yaml; overrides: {given}",
                 f"ticks compared     {self.ticks_compared} (ticks {self.first_tick}..{self.last_tick}) "
                 f"in {self.duration_s:.1f} s",
                 f"skipped            {self.skipped_no_state} {NO_STATE} command(s) (wall-clock staleness, "
                 f"not replayable); {self.skipped_unmatched} without a recorded state",
                 f"bit-identical      {'yes' if self.identical else 'no'}"
                 + ("" if self.identical else f" ({self.ticks_differing} tick(s) differ)")]
        if self.legacy_layout:
            lines.insert(1, f"command layout     {LEGACY_LAYOUT_NOTE}")
        if self.worst_tick is None:
            lines.append("largest deviation  0")
        else:
            lines.append(f"largest deviation  {self.max_abs_deviation:.6g} {self.worst_unit} at tick "
                         f"{self.worst_tick}, {self.worst_field} {self.worst_element} (recorded "
                         f"{self.worst_recorded:.6g}, fresh {self.worst_fresh:.6g})")
        if self.safety_mismatches:
            lines.append(f"safety state       differs from the recorded one at {self.safety_mismatches} tick(s)")
        if self.refused_plans:
            lines.append(f"plans              {self.refused_plans} malformed plan(s) refused, as the node does")
        if self.resent_plans:
            lines.append(f"plans              {self.resent_plans} plan(s) sent again unchanged, the running one kept "
                         f"as the node does")
        lines += [f"warning            {w}" for w in self.warnings]
        verdict = "PASS" if self.passed(tolerance) else "FAIL"
        lines.append(f"result             {verdict} (tolerance {tolerance:g} in each field's unit)")
        return lines


_Recorded = BagMessage
"""One logged message (log time, CDR bytes, recorded schema)."""
_DECODER = MessageDecoder()


@dataclass
class _Diag:
    safety_state: str
    used: bool = False


@dataclass
class _Bag:
    """The messages the check needs, grouped (states per tick in log order)."""

    states: dict[int, list[_Recorded]] = field(default_factory=lambda: defaultdict(list))
    commands: list[_Recorded] = field(default_factory=list)
    plans: list[_Recorded] = field(default_factory=list)
    diagnostics: dict[int, list[_Diag]] = field(default_factory=lambda: defaultdict(list))
    """Per tick in log order: the node publishes each command, then its diagnostics."""
    variants: list[str] = field(default_factory=list)
    has_diagnostics: bool = False


def parse_overrides(items: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """``["kp_knee=20", "id_method=kkt"]`` -> ``{"kp_knee": 20, "id_method": "kkt"}`` (YAML scalars)."""
    from msg_defs.params import parse_key_values

    return parse_key_values(items, "--param", CheckInputError)


def controller_setup(variant: str, overrides: dict[str, Any] | None = None) -> tuple[Any, float, float]:
    """(ControllerConfig, sway_amplitude, sway_period) from the config file, ``variant`` and ``overrides``."""
    from ldog_control.control_law import VARIANT_NAMES, ControllerConfig
    from ldog_control.node_keys import controller_section
    from msg_defs.resources import node_parameters

    if variant not in VARIANT_NAMES:
        raise CheckInputError(f"unknown controller variant {variant!r}; valid: {', '.join(VARIANT_NAMES)}")
    defaults = node_parameters(CONFIG_FILE, CONFIG_NODE)
    valid = (*ControllerConfig.param_names(), *HOLD_KEYS)
    params = {k: v for k, v in defaults.items() if k in valid}
    for key, value in (overrides or {}).items():
        if key not in valid:
            raise CheckInputError(f"unknown controller parameter {key!r}; valid: {', '.join(valid)}")
        default = params.get(key)
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)  # 20 means 20.0, as for the node's parameters
        params[key] = value
    params["variant"] = variant
    config = ControllerConfig.from_params(controller_section({k: v for k, v in params.items()
                                                              if k not in HOLD_KEYS}))
    amplitude = check_range("sway_amplitude", params["sway_amplitude"], 0.0)
    period = check_range("sway_period", params["sway_period"], 0.0, low_open=True)
    return config, amplitude, period


def _deserialize(record: _Recorded) -> Any:
    """``record`` as an installed message (by its recorded schema if the layout differs)."""
    try:
        return _DECODER.decode(record.type, record.data, record.schema)
    except BagError as exc:
        raise CheckInputError(f"a recorded {record.topic} message cannot be decoded: {exc}") from exc


def _read_bag(reader: BagReader) -> _Bag:
    t = contract.TOPICS
    bag = _Bag(has_diagnostics=_has_messages(reader, t.controller_diagnostics))
    wanted = (t.robot_state, t.torque_command, t.plan, t.controller_diagnostics)
    message: BagMessage
    for message in reader.messages(wanted):
        if message.topic == t.robot_state:
            bag.states[int(_deserialize(message).tick)].append(message)
        elif message.topic == t.torque_command:
            bag.commands.append(message)
        elif message.topic == t.plan:
            bag.plans.append(message)
        else:
            d = _deserialize(message)
            bag.diagnostics[int(d.tick)].append(_Diag(d.safety_state))
            if d.variant and (not bag.variants or bag.variants[-1] != d.variant):
                bag.variants.append(d.variant)
    return bag


def _has_messages(reader: BagReader, topic: str) -> bool:
    info = reader.topics.get(topic)
    return info is not None and info.count > 0


def _open(bag_path: str | Path) -> BagReader:
    try:
        reader = BagReader(bag_path, require_metadata=False)
    except BagError as exc:
        raise CheckInputError(f"cannot read {bag_path}: {exc}") from exc
    t = contract.TOPICS
    missing = [name for name in (t.robot_state, t.torque_command) if not _has_messages(reader, name)]
    if missing:
        present = ", ".join(sorted(n for n, i in reader.topics.items() if i.count)) or "none"
        raise CheckInputError(f"bag {bag_path} has no {' and no '.join(missing)} messages; --check-controller "
                              f"needs the recorded robot states and torque commands (topics with messages: "
                              f"{present})")
    return reader


def _state_for(states: list[_Recorded], command_ns: int) -> _Recorded:
    """The state a command answered: the latest of its tick logged before it (else the first one)."""
    times = [s.log_time_ns for s in states]
    i = bisect.bisect_right(times, command_ns)
    return states[i - 1] if i > 0 else states[0]


class _PlanTimeline:
    """The plans of a bag by log time; ``at(ns)`` is the one in force (malformed ones refused)."""

    def __init__(self, plans: list[_Recorded]) -> None:
        from ldog_common.plan_msg import plan_from_msg

        self.times: list[int] = []
        self.plans: list[tuple[Any, float]] = []
        self.refused = 0
        self.resent = 0
        last = None
        for record in plans:
            msg = _deserialize(record)
            if last is not None and msg == last:
                # the planner sends its plan again to each new subscriber (msg_defs.latched), and the
                # recorder logs that copy too; the node keeps the plan running as it is, so do we
                self.resent += 1
                continue
            try:
                converted = plan_from_msg(msg)
            except MessageError:
                self.refused += 1  # the node keeps the previous plan
                continue
            last = msg
            self.times.append(record.log_time_ns)
            self.plans.append(converted)

    def at(self, ns: int) -> tuple[Any, float] | None:
        i = bisect.bisect_left(self.times, ns)  # plans logged strictly before ``ns``
        return self.plans[i - 1] if i > 0 else None


def _match_diag(bag: _Bag, tick: int) -> _Diag | None:
    """The first unused diagnostics of ``tick``: the node publishes a command, then its diagnostics."""
    for d in bag.diagnostics.get(tick, ()):
        if not d.used:
            d.used = True
            return d
    return None


def _flat(command: Any, fields: tuple[tuple[str, str, str], ...]) -> np.ndarray:
    """The compared arrays of a ServoCommand, one after the other."""
    return np.concatenate([np.ravel(getattr(command, attr)) for _, attr, _ in fields])


def _labels(fields: tuple[tuple[str, str, str], ...]) -> list[tuple[str, str]]:
    """(field, element) of each value of ``_flat``."""
    return [(name, element) for name, attr, _ in fields
            for element in _ELEMENTS.get(attr, contract.JOINT_NAMES)]


def _recorded_servo(commands: list[Any]) -> str:
    """The servo setting the recorded commands show: ``onboard`` if any has servo gains."""
    from msg_defs.convert import GAIN_FIELDS

    return ONBOARD_SERVO if any(any(len(getattr(c, f)) and np.any(getattr(c, f)) for f in GAIN_FIELDS)
                                for c in commands) else HOST_SERVO


def check_controller(bag_path: str | Path, variant: str | None = None,
                     overrides: dict[str, Any] | None = None) -> CheckResult:
    """Feed the bag's states to a fresh controller and compare its torques with the recorded ones.

    ``variant`` overrides the one the recorded diagnostics name; ``overrides`` are
    ControllerConfig (or sway) parameters. Raises CheckInputError for a bag or options
    that cannot be checked.
    """
    from ldog_common.robot_model import load_robot
    from ldog_control.control_law import DEFAULT_VARIANT, VARIANT_NAMES
    from ldog_control.controller import WholeBodyController
    from msg_defs.convert import servo_command_from_msg, state_from_msg, torque_command_msg

    started = time.monotonic()
    overrides = dict(overrides or {})
    variant = overrides.pop("variant", None) if variant is None else variant
    overrides.pop("variant", None)  # --variant wins over --param variant=...
    controller_setup(DEFAULT_VARIANT if variant is None else variant, overrides)  # bad options fail at once
    reader = _open(bag_path)
    if variant is None and not _has_messages(reader, contract.TOPICS.controller_diagnostics):
        raise CheckInputError(f"bag {bag_path} has no {contract.TOPICS.controller_diagnostics} to tell the "
                              f"variant; pass --variant (one of: {', '.join(VARIANT_NAMES)})")
    bag = _read_bag(reader)
    warnings = list(reader.warnings)
    if variant is not None:
        source = "given"
    elif bag.variants:
        variant, source = bag.variants[0], "from the recorded diagnostics"
        if len(set(bag.variants)) > 1:
            warnings.append(f"the diagnostics name several variants {sorted(set(bag.variants))}; using {variant}")
    else:
        raise CheckInputError(f"the diagnostics of bag {bag_path} name no variant; pass --variant "
                              f"(one of: {', '.join(VARIANT_NAMES)})")
    messages = [_deserialize(record) for record in bag.commands]
    legacy = not reader.current_layout(contract.TOPICS.torque_command)
    if legacy:
        given = overrides.get("servo", HOST_SERVO)
        if given != HOST_SERVO:
            raise CheckInputError(f"bag {bag_path} was {LEGACY_LAYOUT}: its commands are whole torques, checked "
                                  f"against a servo: {HOST_SERVO} controller (effort only); servo={given!r} "
                                  f"cannot be checked against them (valid: {HOST_SERVO})")
        servo, servo_source, fields = HOST_SERVO, "the bag's command layout", EFFORT_ONLY
    elif "servo" in overrides:
        servo, servo_source, fields = overrides["servo"], "given", COMPARED_FIELDS
    else:
        servo, servo_source, fields = _recorded_servo(messages), "from the recorded commands", COMPARED_FIELDS
    config, sway_amplitude, sway_period = controller_setup(variant, {**overrides, "servo": servo})
    controller = WholeBodyController(load_robot(), config, sway_amplitude, sway_period)
    plans = _PlanTimeline(bag.plans)
    labels = _labels(fields)

    compared = differing = skipped_no_state = unmatched = safety_mismatches = 0
    worst = (0.0, None, None, None, 0.0, 0.0)  # deviation, tick, field, element, recorded, fresh
    first_tick = last_tick = -1
    last_answered: tuple[int, int] | None = None  # (tick, log time of the state) of the last step
    for record, cmd in zip(bag.commands, messages, strict=True):
        tick = int(cmd.tick)
        states = bag.states.get(tick)
        try:
            recorded = _flat(servo_command_from_msg(cmd), fields)
        except MessageError as exc:
            warnings.append(f"tick {tick}: malformed recorded command skipped: {exc}")
            unmatched += 1
            continue
        if not states:
            unmatched += 1
            continue
        state_record = _state_for(states, record.log_time_ns)
        diag = None
        if bag.has_diagnostics:
            diag = _match_diag(bag, tick)
            if diag is None or diag.safety_state == NO_STATE:
                skipped_no_state += 1  # a staleness command: no step published it
                continue
        elif last_answered == (tick, state_record.log_time_ns):
            skipped_no_state += 1  # no fresh state since this tick was answered: a staleness command
            continue
        last_answered = (tick, state_record.log_time_ns)
        plan = plans.at(state_record.log_time_ns)
        if plan is not None and plan[0] is not controller.plan:
            controller.set_plan(*plan)
        s = state_from_msg(_deserialize(state_record))
        out = controller.step(s.t, s.q, s.v, s.foot_forces)
        if diag is not None and out.safety_state != diag.safety_state:
            safety_mismatches += 1
        fresh = _flat(servo_command_from_msg(torque_command_msg(tick, out.command)), fields)  # as sent
        deviation = np.abs(fresh - recorded)
        compared += 1
        first_tick = tick if first_tick < 0 else first_tick
        last_tick = tick
        if not np.array_equal(fresh, recorded):
            differing += 1
        j = int(np.argmax(deviation))
        if deviation[j] > worst[0]:
            worst = (float(deviation[j]), tick, *labels[j], float(recorded[j]), float(fresh[j]))
    if compared == 0:
        raise CheckInputError(f"bag {bag_path}: none of its {len(bag.commands)} torque commands answers a recorded "
                              f"robot state, nothing to compare")
    return CheckResult(Path(bag_path), variant, source, overrides, compared, first_tick, last_tick, worst[0],
                       worst[1], worst[2], worst[3], worst[4], worst[5], differing, differing == 0, skipped_no_state,
                       unmatched, safety_mismatches, plans.refused, time.monotonic() - started, warnings,
                       servo, servo_source, legacy, plans.resent)
