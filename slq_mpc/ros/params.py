"""ROS parameters generated from the settings dataclasses (``slq_mpc.settings``).

Every field of a node's settings class becomes one parameter with its description, unit,
range and read-only flag in the ``ParameterDescriptor``. Values from the command line or a
params file are checked by the same code as everywhere else (:func:`slq_mpc.settings.
from_flat`): a bad value is a :class:`slq_mpc.errors.ConfigError` naming the parameter,
the value and the allowed range, which :func:`slq_mpc.ros.node_main.run_node` turns into
one line and exit status 2. Live changes go through the same check before they are
accepted.
"""
from __future__ import annotations

from typing import Any, Callable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from slq_mpc.errors import ConfigError
from slq_mpc.models.robot import MobileManipulator, load_robot
from slq_mpc.settings import Spec, from_flat, specs

_TYPES = {'bool': ParameterType.PARAMETER_BOOL, 'int': ParameterType.PARAMETER_INTEGER,
          'float': ParameterType.PARAMETER_DOUBLE, 'str': ParameterType.PARAMETER_STRING,
          'floats': ParameterType.PARAMETER_DOUBLE_ARRAY,
          'ints': ParameterType.PARAMETER_INTEGER_ARRAY,
          'strs': ParameterType.PARAMETER_STRING_ARRAY}


def descriptor(spec: Spec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: description with unit, range, read-only.

    Typing is dynamic (an integer is accepted where a number is expected, as in the YAML
    files); the value is checked against the spec instead.
    """
    unit = f' [{spec.unit}]' if spec.unit else ''
    d = ParameterDescriptor(name=spec.name, type=_TYPES[spec.kind],
                            description=spec.doc + unit, read_only=spec.read_only,
                            dynamic_typing=True, additional_constraints=spec.range_text())
    if spec.lo is not None and spec.hi is not None and not spec.lo_open:
        if spec.kind == 'float':
            d.floating_point_range = [FloatingPointRange(
                from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)]
        elif spec.kind == 'int':
            d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi),
                                            step=0)]
    return d


def _ros_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def _plain(value: Any) -> Any:
    return list(value) if hasattr(value, '__len__') and not isinstance(value, str) else value


ROBOT_PARAMETER = 'robot'   #: the node parameter naming the robot (robot_setting)


def declare_robot(node, cls: type) -> MobileManipulator:
    """Declare the ``robot`` parameter of ``cls`` on ``node`` and load that robot
    (ConfigError naming the file and the element for a bad robot description)."""
    spec = next(s for s in specs(cls) if s.name == ROBOT_PARAMETER)
    return load_robot(_declare(node, spec, spec.default).value)


def _declare(node, spec: Spec, value: Any) -> Parameter:
    """The parameter ``spec`` of ``node`` (declared with default ``value`` unless it already
    is); ConfigError naming the parameter when rclpy refuses the given value."""
    if node.has_parameter(spec.name):
        return node.get_parameter(spec.name)
    try:
        return node.declare_parameter(spec.name, value, descriptor(spec))
    except (InvalidParameterValueException, InvalidParameterTypeException):
        raise ConfigError(_override_reason(node, spec)) from None


def declare_settings(node, cls: type, defaults: dict | None = None) -> Any:
    """Declare every parameter of ``cls`` on ``node`` (``defaults`` replaces some default
    values, e.g. the robot's weights) and return the settings built from their values.

    ConfigError (naming the parameter, the value and what is allowed) for a bad value.
    """
    defaults = defaults or {}
    flat = {}
    for spec in specs(cls):
        value = _ros_value(defaults.get(spec.name, spec.default))
        p = _declare(node, spec, value)
        # an empty list in a params file has no type in ROS: it reads as not set
        flat[spec.name] = _plain(p.value) if p.value is not None else value
    return from_flat(cls, flat, base=_base(cls, defaults))


def _base(cls: type, defaults: dict) -> Any:
    return from_flat(cls, defaults) if defaults else cls()


def _override_reason(node, spec: Spec) -> str:
    """Why the command-line / params-file value of ``spec`` was refused by rclpy."""
    given = node._parameter_overrides.get(spec.name)   # rclpy keeps them here
    value = _plain(given.value) if given is not None else None
    try:
        why = spec.check(spec.coerce(value))
    except ConfigError as exc:
        return str(exc)
    return why or f'{spec.name}={value!r} is not {spec.range_text()}'


def settings_validator(cls: type, current: Callable[[], dict],
                       check: Callable[[Any], None] = lambda settings: None
                       ) -> Callable[[list[Parameter]], SetParametersResult]:
    """An ``add_on_set_parameters_callback`` that accepts a change only if the settings
    built from the current values plus the change are valid (any rule, ranges included,
    and ``check(settings)``, which raises ConfigError, e.g. for the robot's sizes)."""
    names = {s.name for s in specs(cls)}

    def _cb(params: list[Parameter]) -> SetParametersResult:
        flat = dict(current())
        flat.update({p.name: _plain(p.value) for p in params if p.name in names})
        try:
            check(from_flat(cls, flat))
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    return _cb


def current_values(node, cls: type) -> dict:
    """``{name: value}`` of every parameter of ``cls`` as declared on ``node`` now."""
    out = {}
    for s in specs(cls):
        v = node.get_parameter(s.name).value
        out[s.name] = _plain(v) if v is not None else _ros_value(s.default)
    return out


def help_text(prog: str, summary: str, cls: type, defaults: dict | None = None) -> str:
    """A ``--help`` text listing every parameter with default, unit, range and meaning."""
    defaults = defaults or {}
    lines = [f'usage: {prog} [--ros-args [-p name:=value] [--params-file FILE] '
             '[-r __ns:=/NAME] ...]', '', summary, '', 'parameters:']
    for s in specs(cls):
        default = _ros_value(defaults.get(s.name, s.default))
        unit = f' [{s.unit}]' if s.unit else ''
        allowed = f'; {s.range_text()}' if s.range_text() else ''
        ro = ' (start-up only)' if s.read_only else ''
        lines.append(f'  {s.name} = {default!r}{unit}{allowed}{ro}\n      {s.doc}')
    return '\n'.join(lines)
