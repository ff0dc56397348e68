"""SessionOptions: a small builder for ``dynamem.v1.SessionOptions``.

Each method sets one part of the options and returns the builder, so a session reads as one
expression::

    options = (dynamem.SessionOptions()
               .state("theta", -math.pi, math.pi, periodic=True)
               .state("omega", -10 * math.pi, 10 * math.pi)
               .actions([-3.0], [0.0], [3.0])
               .goal([-0.17, -0.3], [0.17, 0.3])
               .safe([-math.inf, -8.0], [math.inf, 8.0])
               .constant_reward(-1.0, goal=0.0)
               .model(interval_limit=[0.2094, 2.0944])
               .agent("ps", seed=1, planning={"model_steps": 3}))

Every field that the builder leaves unset takes the default documented in
proto/dynamem/v1/dynamem.proto (the thesis' settings); keyword arguments are the proto's field
names, enums by their short name ("l2", "q_learning", "uniform") or number, nested messages as
dicts. A wrong name or type raises ValueError naming it. Not thread-safe (a plain value).
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Iterable, Mapping, Optional, Sequence, Union

from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message

from dynamem.v1 import dynamem_pb2 as pb

Number = Union[int, float]

# The short names of Algorithm besides the enum's own (ALGORITHM_PRIORITIZED_SWEEPING is "ps",
# as in the CLI).
_ALGORITHM_ALIASES = {"ps": "PRIORITIZED_SWEEPING", "ladyna": "LOOK_AHEAD_DYNA", "qlearning": "Q_LEARNING"}


class SessionOptions:
    """Builds a ``dynamem.v1.SessionOptions``; ``proto()`` returns a copy of the message."""

    def __init__(self, proto: Optional[pb.SessionOptions] = None) -> None:
        self._proto = pb.SessionOptions()
        if proto is not None:
            self._proto.CopyFrom(proto)

    def state(self, name: str, lower: Number, upper: Number, *, periodic: bool = False) -> "SessionOptions":
        """Appends a state dimension: its name (may be ""), its range lower < upper (finite),
        and whether it wraps with period upper - lower (an angle)."""
        lower, upper = _finite("state.lower", lower), _finite("state.upper", upper)
        if not lower < upper:
            raise ValueError(f"state {name!r}: lower must be < upper, got {lower} and {upper}")
        self._proto.state.add(name=name, lower=lower, upper=upper, periodic=periodic)
        return self

    def actions(self, *actions: Union[Number, Sequence[Number]]) -> "SessionOptions":
        """Appends discrete actions, each the input vector applied (a number is a one-value
        action): ``.actions(-3, 0, 3)`` or ``.actions([1, 0], [0, 1])``."""
        if not actions:
            raise ValueError("actions: give at least one action")
        for index, action in enumerate(actions):
            values = [action] if isinstance(action, numbers.Real) else list(action)
            if not values:
                raise ValueError(f"actions[{index}] must hold at least one value")
            self._proto.actions.add(values=[_finite(f"actions[{index}]", v) for v in values])
        return self

    def goal(self, lower: Sequence[Number], upper: Sequence[Number]) -> "SessionOptions":
        """The goal region, the open box lower < x < upper (one entry per state dimension):
        predicted states in it end a model trial."""
        if len(lower) != len(upper):
            raise ValueError(f"goal: lower has {len(lower)} entries, upper {len(upper)}")
        self._proto.goal.Clear()
        self._proto.goal.lower.extend(float(v) for v in lower)
        self._proto.goal.upper.extend(float(v) for v in upper)
        return self

    def add_goal(self, lower: Sequence[Number], upper: Sequence[Number]) -> "SessionOptions":
        """Appends a goal box, closed (lower <= x <= upper, one entry per state dimension); a
        bound may be -math.inf or math.inf, so ``add_goal([0.5, -math.inf], [math.inf,
        math.inf])`` is position >= 0.5. A state in any goal box ends a model trial."""
        self._proto.goals.append(_box("goals", len(self._proto.goals), lower, upper))
        return self

    def safe(self, lower: Sequence[Number], upper: Sequence[Number]) -> "SessionOptions":
        """The safe box, closed, half-open allowed as for add_goal: leaving it is a failure,
        which ends a model trial."""
        self._proto.safe.CopyFrom(_box("safe", None, lower, upper))
        return self

    def constant_reward(self, step: Number, *, goal: Optional[Number] = None,
                        failure: Optional[Number] = None) -> "SessionOptions":
        """Declares the reward instead of learning it: `step` per transition, `goal` for a
        transition into a goal box and `failure` for one out of the safe box (unset: `step`)."""
        self._proto.reward.Clear()
        self._proto.reward.constant.step = _finite("reward.constant.step", step)
        self._declared_ends(goal, failure)
        return self

    def quadratic_cost(self, state_weights: Sequence[Number], action_weights: Sequence[Number], *,
                       goal: Optional[Number] = None,
                       failure: Optional[Number] = None) -> "SessionOptions":
        """Declares the reward -(sum_i q_i s'_i^2 + sum_j r_j u_j^2) (the LQR form) with q =
        `state_weights` (one per state dimension) and r = `action_weights` (one per action
        value), each finite and >= 0; `goal` and `failure` as for constant_reward."""
        self._proto.reward.Clear()
        quadratic = self._proto.reward.quadratic
        for field, weights in (("state_weights", state_weights), ("action_weights", action_weights)):
            for i, w in enumerate(weights):
                value = _finite(f"reward.quadratic.{field}[{i}]", w)
                if value < 0:
                    raise ValueError(f"reward.quadratic.{field}[{i}] must be >= 0, got {value}")
                getattr(quadratic, field).append(value)
        self._declared_ends(goal, failure)
        return self

    def _declared_ends(self, goal: Optional[Number], failure: Optional[Number]) -> None:
        if goal is not None:
            self._proto.reward.goal_reward = _finite("reward.goal_reward", goal)
        if failure is not None:
            self._proto.reward.failure_reward = _finite("reward.failure_reward", failure)

    def model(self, **fields: Any) -> "SessionOptions":
        """Sets ModelOptions fields: k, norm, state_scales, action_scales, confidence,
        interval_limit, reward_interval_limit, reject_outliers, outlier_threshold, capacity (0: the
        daemon's default), unbounded_capacity."""
        _set_fields(self._proto.model, fields, "model")
        return self

    def agent(self, algorithm: Union[str, int], **fields: Any) -> "SessionOptions":
        """Chooses the algorithm ("none", "sarsa", "q_learning", "dyna", "ps", "ladyna") and sets
        AgentOptions fields: rule, alpha, gamma, seed, and the messages exploration,
        tile_coding, planning, prioritized_sweeping as dicts of their fields."""
        if isinstance(algorithm, str):
            algorithm = _ALGORITHM_ALIASES.get(algorithm.lower(), algorithm)
        _set_fields(self._proto.agent, dict(fields, algorithm=algorithm), "agent")
        return self

    def proto(self) -> pb.SessionOptions:
        """A copy of the options as the API's message."""
        copy = pb.SessionOptions()
        copy.CopyFrom(self._proto)
        return copy

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SessionOptions) and self._proto == other._proto

    def __repr__(self) -> str:
        return f"dynamem.SessionOptions({self._proto})"


def _box(field: str, index: Optional[int], lower: Sequence[Number], upper: Sequence[Number]) -> pb.Box:
    """A closed Box; its bounds may be infinite, never NaN, and lower <= upper."""
    where = field if index is None else f"{field}[{index}]"
    if len(lower) != len(upper):
        raise ValueError(f"{where}: lower has {len(lower)} entries, upper {len(upper)}")
    box = pb.Box()
    for i, (lo, hi) in enumerate(zip(lower, upper)):
        try:
            lo, hi = float(lo), float(hi)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: bounds must be numbers, got {lower[i]!r} and {upper[i]!r}") from None
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ValueError(f"{where}.lower[{i}] must be <= upper[{i}] (not NaN), got {lo} and {hi}")
        box.lower.append(lo)
        box.upper.append(hi)
    return box


def _finite(field: str, value: Number) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{field} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{field} must be finite, got {number}")
    return number


def _set_fields(target: _message.Message, fields: Mapping[str, Any], path: str) -> None:
    """Sets `fields` on `target` by their proto names; ValueError naming the field otherwise."""
    descriptor = target.DESCRIPTOR
    for name, value in fields.items():
        field = descriptor.fields_by_name.get(name)
        where = f"{path}.{name}"
        if field is None:
            raise ValueError(
                f"{path} has no field {name!r}; its fields: {', '.join(sorted(descriptor.fields_by_name))}"
            )
        if value is None:
            target.ClearField(name)
        elif field.message_type is not None:
            if not isinstance(value, Mapping):
                raise ValueError(f"{where} must be a dict of its fields, got {value!r}")
            _set_fields(getattr(target, name), value, where)
        elif field.label == _descriptor.FieldDescriptor.LABEL_REPEATED:
            if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
                raise ValueError(f"{where} must be a sequence, got {value!r}")
            repeated = getattr(target, name)
            del repeated[:]
            repeated.extend(_scalar(field, v, f"{where}[{i}]") for i, v in enumerate(value))
        else:
            setattr(target, name, _scalar(field, value, where))


def _scalar(field: _descriptor.FieldDescriptor, value: Any, where: str) -> Any:
    kind = field.cpp_type
    if field.enum_type is not None:
        return _enum(field.enum_type, value, where)
    if kind == field.CPPTYPE_BOOL:
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be a bool, got {value!r}")
        return value
    if kind in (field.CPPTYPE_DOUBLE, field.CPPTYPE_FLOAT):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"{where} must be a number, got {value!r}")
        return float(value)
    if kind in (field.CPPTYPE_INT32, field.CPPTYPE_INT64, field.CPPTYPE_UINT32, field.CPPTYPE_UINT64):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ValueError(f"{where} must be an integer, got {value!r}")
        value = int(value)
        if value < 0 and kind in (field.CPPTYPE_UINT32, field.CPPTYPE_UINT64):
            raise ValueError(f"{where} must be >= 0, got {value}")
        return value
    if kind == field.CPPTYPE_STRING:
        if not isinstance(value, str):
            raise ValueError(f"{where} must be a str, got {value!r}")
        return value
    raise ValueError(f"{where}: unsupported field type")


def _enum(enum: _descriptor.EnumDescriptor, value: Any, where: str) -> int:
    """An enum value by number, full name (NORM_L2) or short name ("l2")."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        value = int(value)
        if value not in enum.values_by_number:
            raise ValueError(f"{where}: {value} is not a {enum.name}")
        return value
    # The common prefix of the values: "NORM_" for Norm, "TD_RULE_" for TdRule.
    prefix = enum.values[0].name[: -len("UNSPECIFIED")]
    names = [v.name[len(prefix):].lower() for v in enum.values if not v.name.endswith("UNSPECIFIED")]
    if isinstance(value, str):
        upper = value.upper()
        for candidate in (upper, prefix + upper):
            if candidate in enum.values_by_name and not candidate.endswith("UNSPECIFIED"):
                return enum.values_by_name[candidate].number
    raise ValueError(f"{where} must be one of {', '.join(names)}; got {value!r}")
