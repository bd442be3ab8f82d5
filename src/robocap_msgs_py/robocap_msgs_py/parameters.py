"""Declaring a component's config dataclass as ROS parameters with descriptors, and reading it back."""

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

ConfigT = TypeVar("ConfigT")

_PARAMETER_TYPES: dict[Any, int] = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}


def _parameter_type(annotation: Any) -> int | None:
    if annotation in _PARAMETER_TYPES:
        return _PARAMETER_TYPES[annotation]
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is tuple and args and all(a in (float, int) or a is Ellipsis for a in args):
        return ParameterType.PARAMETER_DOUBLE_ARRAY
    if origin is tuple and args and all(a is str or a is Ellipsis for a in args):
        return ParameterType.PARAMETER_STRING_ARRAY
    return None


def declare_config(
    node: Node, config: ConfigT, descriptions: Mapping[str, str], prefix: str = ""
) -> ConfigT:
    """Declare every field of the dataclass `config` named in `descriptions` as a parameter (its value as
    default), then return a new config built from the parameter values; the config validates them."""
    hints = typing.get_type_hints(type(config))
    overrides: dict[str, Any] = {}
    for field in dataclasses.fields(config):  # type: ignore[arg-type]
        if field.name not in descriptions:
            continue
        ptype = _parameter_type(hints[field.name])
        if ptype is None:
            raise TypeError(f"{type(config).__name__}.{field.name}: type {hints[field.name]} has no ROS type")
        default = getattr(config, field.name)
        if ptype == ParameterType.PARAMETER_DOUBLE_ARRAY:
            default = [float(v) for v in default]
        elif ptype == ParameterType.PARAMETER_STRING_ARRAY:
            # rclpy types an empty list as a byte array: declare an empty default by its type alone.
            default = [str(v) for v in default] or Parameter.Type.STRING_ARRAY
        elif ptype == ParameterType.PARAMETER_DOUBLE:
            default = float(default)
        descriptor = ParameterDescriptor(description=descriptions[field.name], type=ptype)
        value = node.declare_parameter(prefix + field.name, default, descriptor).value
        if ptype in (ParameterType.PARAMETER_DOUBLE_ARRAY, ParameterType.PARAMETER_STRING_ARRAY):
            value = tuple(value or ())
        overrides[field.name] = value
    return dataclasses.replace(config, **overrides)  # type: ignore[type-var]
