"""Generic parameter tables (bottom layer, reusable by every package of the project).

A package describes each parameter once as a :class:`Param` (name, type, default, unit, range,
description). The same table is used by

* the pure core / in-process harness: ``validate_params(table, values)`` -> complete, checked dict;
* the ROS node: ``declare_on_node(node, table)`` declares every parameter with a descriptor
  (FloatingPointRange / IntegerRange, read-only) and returns the checked dict;
* parameter files: ``load_yaml_params(path, node_name)`` reads the ROS layout
  ``node_name: {ros__parameters: {...}}`` (also ``/node_name`` and the ``/**`` wildcard).

Errors are :class:`clamp_io.errors.ParamError` (a ValueError) unless the caller passes its own
exception class as ``error=`` (so each package can raise its own error type). rclpy is imported
only inside :func:`declare_on_node`.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from clamp_io.errors import ParamError, ParamFileError

_TYPES = (float, int, bool, str)


@dataclass(frozen=True)
class Param:
    """One parameter: ``low``/``high`` are an inclusive range (numbers), ``choices`` for strings."""

    name: str
    type: type
    default: Any
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.type not in _TYPES:
            raise ParamError(f'parameter {self.name!r}: type must be one of float, int, bool, str')
        if (self.low is not None or self.high is not None) and self.type not in (float, int):
            raise ParamError(f'parameter {self.name!r}: a range needs a float or int parameter')
        if self.choices is not None and self.type is not str:
            raise ParamError(f'parameter {self.name!r}: choices need a str parameter')
        check_value(self, self.default)  # the default itself must be valid

    @property
    def range_text(self) -> str:
        if self.choices is not None:
            return '{' + ', '.join(self.choices) + '}'
        lo = '-inf' if self.low is None else repr(self.low)
        hi = 'inf' if self.high is None else repr(self.high)
        return f'[{lo}, {hi}]'


def check_value(param: Param, value: Any, error: type[Exception] = ParamError) -> Any:
    """Return ``value`` converted to the parameter's type, or raise ``error`` naming the key."""
    name = param.name
    if param.type is bool:
        if not isinstance(value, bool):
            raise error(f'parameter {name!r} must be a bool, got {value!r}')
        return value
    if param.type is str:
        if not isinstance(value, str):
            raise error(f'parameter {name!r} must be a string, got {value!r}')
        if param.choices is not None and value not in param.choices:
            raise error(f'parameter {name!r} must be one of {param.range_text}, got {value!r}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise error(f'parameter {name!r} must be a {param.type.__name__}, got {value!r}')
    if param.type is int:
        if isinstance(value, float):
            if not value.is_integer():
                raise error(f'parameter {name!r} must be an integer, got {value!r}')
            value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise error(f'parameter {name!r} must be finite, got {value!r}')
    if (param.low is not None and value < param.low) or (param.high is not None and value > param.high):
        raise error(f'parameter {name!r} = {value!r} [{param.unit}] is outside the range {param.range_text}')
    return value


def table_by_name(table: Iterable[Param]) -> dict[str, Param]:
    """The table as a name -> Param dict (refuses duplicate names)."""
    out: dict[str, Param] = {}
    for p in table:
        if p.name in out:
            raise ParamError(f'parameter {p.name!r} is defined twice in the table')
        out[p.name] = p
    return out


def unknown_key_message(key: str, known: Iterable[str]) -> str:
    """'unknown parameter 'x' (did you mean 'y'?)' with a difflib close-match suggestion."""
    known = sorted(known)
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else f" (known: {', '.join(known)})"
    return f'unknown parameter {key!r}{hint}'


def validate_params(table: Iterable[Param], values: Mapping[str, Any] | None = None,
                    error: type[Exception] = ParamError) -> dict[str, Any]:
    """Complete ``values`` with the table's defaults and check them.

    Unknown keys are refused (naming the key and the closest known name), wrong types and
    out-of-range values are refused naming the key and its range. Returns a new dict holding
    every parameter of the table.
    """
    by_name = table_by_name(table)
    values = dict(values or {})
    for key in values:
        if key not in by_name:
            raise error(unknown_key_message(key, by_name))
    return {name: check_value(p, values.get(name, p.default), error) for name, p in by_name.items()}


def declare_on_node(node, table: Iterable[Param], read_only: bool = True,
                    error: type[Exception] = ParamError) -> dict[str, Any]:
    """Declare every parameter of ``table`` on an rclpy node (descriptor with unit, range, choices).

    Values given on the command line / in a parameter file are taken by rclpy at declaration;
    the returned dict has been through :func:`validate_params`.
    """
    from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                    ParameterType)
    ptype = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
             bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING}
    values = {}
    for p in table_by_name(table).values():
        descriptor = ParameterDescriptor(
            name=p.name, type=ptype[p.type], read_only=read_only,
            description=f'{p.description} [{p.unit}]')
        if p.choices is not None:
            descriptor.additional_constraints = f'one of {p.range_text}'
        if p.type is float and (p.low is not None or p.high is not None):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(-1e308 if p.low is None else p.low),
                to_value=float(1e308 if p.high is None else p.high), step=0.0)]
        if p.type is int and (p.low is not None or p.high is not None):
            descriptor.integer_range = [IntegerRange(
                from_value=int(-2**63 if p.low is None else p.low),
                to_value=int(2**63 - 1 if p.high is None else p.high), step=0)]
        node.declare_parameter(p.name, p.default, descriptor)
        values[p.name] = node.get_parameter(p.name).value
    return validate_params(table, values, error)


def _flatten(prefix: str, mapping: Mapping, out: dict, path: Path):
    for key, value in mapping.items():
        if not isinstance(key, str):
            raise ParamFileError(f'{path}: parameter name {key!r} is not a string')
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            _flatten(name + '.', value, out, path)
        else:
            out[name] = value


def load_yaml_params(path: str | Path, node_name: str) -> dict[str, Any]:
    """Read the parameters of ``node_name`` from a ROS 2 parameter YAML file.

    Layout: ``node_name: {ros__parameters: {key: value, nested: {key: value}}}``; sections
    ``/**`` (all nodes), ``node_name`` and ``/node_name`` are merged in that order. Nested
    mappings become dotted names. Returns ``{}`` when the file has no section for the node.
    Raises ParamFileError naming the file for a missing file, bad YAML or a wrong layout.
    """
    import yaml
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParamFileError(f'{path}: cannot read parameter file ({exc.strerror})') from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise ParamFileError(f'{path}: malformed YAML{where}: {getattr(exc, "problem", exc)}') from exc
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise ParamFileError(f'{path}: top level must be a mapping of node names, got {type(doc).__name__}')
    out: dict[str, Any] = {}
    for section in ('/**', node_name.lstrip('/'), '/' + node_name.lstrip('/')):
        if section not in doc:
            continue
        body = doc[section]
        if not isinstance(body, Mapping) or 'ros__parameters' not in body:
            raise ParamFileError(f"{path}: section {section!r} must be a mapping with a 'ros__parameters' key")
        params = body['ros__parameters']
        if params is None:
            continue
        if not isinstance(params, Mapping):
            raise ParamFileError(f"{path}: {section}.ros__parameters must be a mapping, got {type(params).__name__}")
        _flatten('', params, out, path)
    return out
