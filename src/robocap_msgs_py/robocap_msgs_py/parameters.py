"""A config dataclass (robocap_msgs_py.config) as ROS parameters: descriptors, start-up overrides, live changes,
and the params YAML / README table generated from the same declarations.

- `declare_config(node, Config())` declares every `ros=True` field (its name: the field name, dotted for
  groups that are not flattened) with a descriptor made from its setting: description, type, range, and
  `read_only` unless `live=True`. It returns the config built from the parameter values (`-p` overrides); any
  bad value is a ConfigError (a ValueError) naming the parameter, which `run_node` prints as one line, exit 2.
- A float parameter accepts an integer (`-p speed_factor:=2`, `ros2 param set ... speed_factor 2`): it is
  stored as the double 2.0. (rclpy refuses an INTEGER for a DOUBLE parameter; dynamic typing would skip the
  type and range checks altogether.)
- `LiveParameters(node, config, apply)` validates every proposed change by building the new config (field
  checks and cross-field rules of `__post_init__`); a refusal returns its ConfigError text as the reason; an
  accepted change calls `apply(new_config)`. Start-up-only fields are read-only, so rclpy refuses them first:
  "Trying to set a read-only parameter: model."

    python -m robocap_msgs_py.parameters yaml robocap_segmenter.node:SegmenterNodeConfig@robocap_segmenter \\
        [--check src/robocap_captioner/config/robocap_params.yaml | --write FILE]
    python -m robocap_msgs_py.parameters markdown robocap_captioner.node:CaptionerNodeConfig \\
        [--check README.md --block captioner-parameters]

(`make params` regenerates the shipped params files and the README tables.)
"""

import dataclasses
import difflib
import importlib
import json
import math
import re
import sys
import typing
import weakref
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Generic, TypeVar

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException, ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.validate_parameter_name import validate_parameter_name

from robocap_msgs_py.config import (
    ConfigError,
    FieldInfo,
    check_value,
    fields_of,
    fmt,
    get_path,
    groups_of,
    locate,
    replace_path,
    wrap,
)
from robocap_msgs_py.files import atomic_write_text

ConfigT = TypeVar("ConfigT")

_SCALAR_TYPES: dict[type, int] = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}
_ARRAY_TYPES: dict[type, int] = {
    bool: ParameterType.PARAMETER_BOOL_ARRAY,
    int: ParameterType.PARAMETER_INTEGER_ARRAY,
    float: ParameterType.PARAMETER_DOUBLE_ARRAY,
    str: ParameterType.PARAMETER_STRING_ARRAY,
}
_INT64 = (-(2**63), 2**63 - 1)


def parameter_type(info: FieldInfo) -> int:
    """The ParameterType of a field; TypeError for an Optional field (ROS parameters cannot be None)."""
    kind = info.kind
    if kind.optional:
        raise TypeError(f"{info.owner.__name__}.{info.attr}: an Optional field has no ROS parameter type; "
                        "declare it with ros=False")
    return (_ARRAY_TYPES if kind.many else _SCALAR_TYPES)[kind.base]


def ros_parameters(cls: type, *, prefix: str = "") -> dict[str, FieldInfo]:
    """Parameter name -> field, for the fields of `cls` declared with ros=True (derived ones excluded);
    TypeError when two fields get one name (a flattened group clashing with a field) or a name is invalid."""
    out: dict[str, FieldInfo] = {}
    for info in fields_of(cls):
        if not info.spec.exposed_ros:
            continue
        name = prefix + info.name
        if name in out:
            raise TypeError(f"{cls.__name__}: {out[name].path} and {info.path} are both the ROS parameter {name!r}; "
                            "declare one with ros=False or do not flatten its group")
        validate_parameter_name(name)
        parameter_type(info)
        out[name] = info
    return out


def _integer_bounds(info: FieldInfo) -> tuple[int, int] | None:
    spec = info.spec
    if spec.low is None or spec.high is None:
        return None
    lo = math.floor(spec.low) + 1 if spec.low_open else math.ceil(spec.low)
    hi = math.ceil(spec.high) - 1 if spec.high_open else math.floor(spec.high)
    if lo > hi or lo < _INT64[0] or hi > _INT64[1]:
        return None
    return lo, hi


def descriptor(info: FieldInfo, *, prefix: str = "") -> ParameterDescriptor:
    """The ParameterDescriptor of a field: description (help, unit, range), type, read_only unless live, and
    integer_range / floating_point_range (step 0) when the range is closed and finite (integer bounds: open
    ends made closed); what the descriptor cannot express is in additional_constraints and checked by the
    config."""
    spec, kind = info.spec, info.kind
    d = ParameterDescriptor(name=prefix + info.name, type=parameter_type(info), description=spec.describe(),
                            read_only=not spec.live)
    enforced = False
    if not kind.many and kind.base is int:
        bounds = _integer_bounds(info)
        if bounds is not None:
            d.integer_range = [IntegerRange(from_value=bounds[0], to_value=bounds[1], step=0)]
            enforced = True
    elif (not kind.many and kind.base is float and spec.low is not None and spec.high is not None
          and not spec.low_open and not spec.high_open):
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high),
                                                     step=0.0)]
        enforced = True
    constraints = spec.constraints()
    if constraints and (kind.many or spec.choices or not enforced):
        d.additional_constraints = ("each item " if kind.many else "") + constraints
    return d


def _to_ros(info: FieldInfo, value: Any) -> Any:
    """A config value as a parameter value (an empty tuple: its type alone, since rclpy types [] as bytes)."""
    kind = info.kind
    if kind.many:
        if not value:
            return Parameter.Type(parameter_type(info))
        return [float(v) for v in value] if kind.base is float else list(value)
    return float(value) if kind.base is float else value


def _from_ros(info: FieldInfo, value: Any) -> Any:
    """A parameter value (arrays come as array.array or list; an unset array as None) as a config value."""
    if info.kind.many:
        return () if value is None else tuple(value)
    return value


def _as_float(info: FieldInfo, value: Any) -> Any:
    """`value` as the double (array) of a float field when it is an integer (array); None otherwise."""
    kind = info.kind
    if kind.base is not float:
        return None
    if not kind.many:
        return float(value) if isinstance(value, int) and not isinstance(value, bool) else None
    items = list(value) if value is not None and not isinstance(value, str | bytes) else None
    if items and all(isinstance(v, int) and not isinstance(v, bool) for v in items):
        return [float(v) for v in items]
    return None


def _reason(exc: ParameterException) -> str:
    text = str(exc)
    m = re.search(r"Reason: (.*): [^:]*$", text)
    return m.group(1) if m else text


def _given_value(node: Node, name: str) -> Any:
    """The override the node was started with for `name` (which must not be declared): declared once with
    dynamic typing to read it, then undeclared again."""
    value = node.declare_parameter(name, None, ParameterDescriptor(dynamic_typing=True)).value
    node.undeclare_parameter(name)
    return value


def _declare_one(node: Node, name: str, info: FieldInfo, value: Any, prefix: str) -> Any:
    try:
        return _from_ros(info, node.declare_parameter(name, _to_ros(info, value), descriptor(info, prefix=prefix))
                         .value)
    except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
        refused: ParameterException = exc
    given = _given_value(node, name)
    if given is None:  # no override: the default itself was refused (a config built without validation)
        raise ConfigError(name, _reason(refused)) from refused
    as_float = _as_float(info, given)
    if as_float is not None:  # -p speed_factor:=2 is an INTEGER override
        try:
            parameter = node.declare_parameter(name, as_float, descriptor(info, prefix=prefix), ignore_override=True)
            return _from_ros(info, parameter.value)
        except InvalidParameterValueException as exc:
            refused, given = exc, as_float
    try:  # say what is wrong as the config does
        check_value(name, _from_ros(info, given), info.type, info.spec)
    except ConfigError as err:
        raise err from refused
    raise ConfigError(name, _reason(refused)) from refused


_COERCING: "weakref.WeakSet[Node]" = weakref.WeakSet()


def _coerce_integers(node: Node) -> None:
    """Install (once per node) a pre-set callback that turns an INTEGER (array) proposed for a DOUBLE (array)
    parameter into a DOUBLE (array), so `ros2 param set n speed_factor 2` works like `2.0`. (rclpy concatenates
    the lists returned by several pre-set callbacks: a node should not add another one.)"""
    if node in _COERCING:
        return

    def coerce(parameters: list[Parameter]) -> list[Parameter]:
        out = []
        for p in parameters:
            if p.type_ in (Parameter.Type.INTEGER, Parameter.Type.INTEGER_ARRAY) and node.has_parameter(p.name):
                wanted = node.describe_parameter(p.name).type
                if p.type_ == Parameter.Type.INTEGER and wanted == ParameterType.PARAMETER_DOUBLE:
                    p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
                elif p.type_ == Parameter.Type.INTEGER_ARRAY and wanted == ParameterType.PARAMETER_DOUBLE_ARRAY:
                    p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
            out.append(p)
        return out

    node.add_pre_set_parameters_callback(coerce)
    _COERCING.add(node)


def _renamed(exc: ConfigError, names: Mapping[str, str]) -> ConfigError:
    where = locate(exc.path, names)
    return exc if where is None else ConfigError(where, exc.problem)


def declare_config(node: Node, config: ConfigT, *, prefix: str = "") -> ConfigT:
    """Declare every ros=True field of `config` as a parameter (`prefix` + its name; its value in `config` as
    default, descriptor from its setting) and return the config built from the parameters' values. Bad values
    and rclpy's refusals raise ConfigError naming the parameter."""
    _coerce_integers(node)
    parameters = ros_parameters(type(config), prefix=prefix)
    changes: dict[str, Any] = {}
    for name, info in parameters.items():
        try:
            changes[info.path] = _declare_one(node, name, info, get_path(config, info.path), prefix)
        except ParameterException as exc:
            raise ConfigError(name, str(exc)) from exc
    try:
        return replace_path(config, changes)
    except ConfigError as exc:
        raise _renamed(exc, {info.path: name for name, info in parameters.items()}) from exc


class LiveParameters(Generic[ConfigT]):
    """The live parameters of a declared config, per ROS conventions: a change (`ros2 param set`, the
    SetParameters services, `node.set_parameters`) is checked by building the new config with the same
    validation as at start-up; a refusal is returned with the ConfigError text as reason; an accepted change
    becomes `.config` and is passed to `apply` at once (after rclpy stored it, in the executor thread that
    serves the request; `apply` should only hand the config to the node's parts, a failure there is a bug).
    Start-up-only fields are read-only and refused by rclpy before this is asked. Parameters of other configs
    on the node are left to their owners."""

    def __init__(self, node: Node, config: ConfigT, apply: Callable[[ConfigT], None], *, prefix: str = "") -> None:
        self._config = config
        self._apply = apply
        self._fields = ros_parameters(type(config), prefix=prefix)
        self._names = {info.path: name for name, info in self._fields.items()}
        _coerce_integers(node)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._on_post_set)

    @classmethod
    def declare(cls, node: Node, config: ConfigT, apply: Callable[[ConfigT], None], *,
                prefix: str = "") -> "LiveParameters[ConfigT]":
        """declare_config, then watch the live parameters: `LiveParameters.declare(self, Config(), apply)`."""
        return cls(node, declare_config(node, config, prefix=prefix), apply, prefix=prefix)

    @property
    def config(self) -> ConfigT:
        """The config in force: the start-up one with every accepted change."""
        return self._config

    def propose(self, parameters: Sequence[Parameter]) -> ConfigT | None:
        """The config that these parameter values would give (None: none of them is ours); ConfigError naming
        the parameter when it is refused."""
        changes = {self._fields[p.name].path: _from_ros(self._fields[p.name], p.value)
                   for p in parameters if p.name in self._fields}
        if not changes:
            return None
        try:
            return replace_path(self._config, changes)
        except ConfigError as exc:
            raise _renamed(exc, self._names) from exc

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        try:
            self.propose(parameters)
        except ValueError as exc:  # ConfigError; any other ValueError of a __post_init__ is a refusal too
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_post_set(self, parameters: list[Parameter]) -> None:
        new = self.propose(parameters)
        if new is not None:
            self._config = new
            self._apply(new)


# Generated files -----------------------------------------------------------------------------------------


def _configs(value: object) -> list[object]:
    return list(value) if isinstance(value, list | tuple) else [value]


def _yaml_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        mantissa, e, exponent = text.partition("e")
        if e and "." not in mantissa:  # 1e-06 is a string to YAML 1.1 readers (PyYAML, launch)
            text = f"{mantissa}.0e{exponent}"
        return text
    if isinstance(value, int):
        return str(value)
    return json.dumps(value, ensure_ascii=False)


def _yaml_value(value: Any) -> str:
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_yaml_scalar(v) for v in value) + "]"
    return _yaml_scalar(value)


def _comment(info: FieldInfo) -> str:
    return info.spec.describe() + ("; live" if info.spec.live else "; start-up only")


def flatten_parameters(section: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A params file's `ros__parameters` mapping with nested groups as dotted names (`robot_like: {seed: 5}` ->
    `robot_like.seed`), as rcl's YAML parser reads it."""
    out: dict[str, Any] = {}
    for key, value in section.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_parameters(value, f"{name}."))
        else:
            out[name] = value
    return out


EMPTY_LIST_NOTE = "(empty by default: ROS cannot type an empty list)"
"""What `parameters_yaml` writes after a parameter whose default, an empty list, it leaves commented out."""


def generated_parameters(text: str, node_name: str) -> dict[str, Any]:
    """Node `node_name`'s parameters (dotted names) in a params file that `parameters_yaml` wrote: its values, and
    [] for each empty list it left commented out. KeyError if the file has no `/**/node_name` section."""
    section = f"/**/{node_name}"
    values = flatten_parameters((yaml.safe_load(text) or {})[section]["ros__parameters"])
    keys: list[tuple[int, str]] = []  # (indentation, key) of the blocks open at this line
    for line in text.splitlines():
        if block := re.fullmatch(r"( *)([^\s#][^:]*):", line.rstrip()):
            keys = [(i, k) for i, k in keys if i < len(block[1])] + [(len(block[1]), block[2])]
        elif empty := re.fullmatch(rf"( *)# ([A-Za-z_]\w*): \[\]  {re.escape(EMPTY_LIST_NOTE)}", line.rstrip()):
            path = [k for i, k in keys if i < len(empty[1])]
            if path[:2] == [section, "ros__parameters"]:
                values[".".join([*path[2:], empty[2]])] = []
    return values


def parameters_yaml(nodes: Mapping[str, object], *, header: str = "", width: int = 116) -> str:
    """A ROS params file (`/**/node: ros__parameters: ...`) of each node's config (or list of configs), every
    parameter under a comment with its help, unit, range and whether it is live; empty lists are commented
    out (ROS cannot type them)."""
    lines = [f"# {text}" for text in header.splitlines()]
    for node_name, value in nodes.items():
        # a bare name matches only a node in the root namespace: `/**/name` matches it in any namespace
        # (`ros2 run ... -r __ns:=/robot2`, a launch file's namespace)
        key = f"/**/{node_name}" if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", node_name) else json.dumps(node_name)
        lines += [f"{key}:", "  ros__parameters:"]
        opened: list[str] = []
        for config in _configs(value):
            group_help = {g.name: g.spec.help for g in groups_of(type(config)) if g.name}
            for name, info in ros_parameters(type(config)).items():
                *parents, leaf = name.split(".")
                common = 0
                while common < min(len(opened), len(parents)) and opened[common] == parents[common]:
                    common += 1
                opened = opened[:common]
                for part in parents[common:]:
                    indent = "    " + "  " * len(opened)
                    lines += wrap(group_help.get(".".join([*opened, part]), ""), width, indent + "# ")
                    lines.append(f"{indent}{part}:")
                    opened.append(part)
                indent = "    " + "  " * len(opened)
                lines += wrap(_comment(info), width, indent + "# ")
                current = get_path(config, info.path)
                if info.kind.many and not current:
                    lines.append(f"{indent}# {leaf}: []  {EMPTY_LIST_NOTE}")
                else:
                    lines.append(f"{indent}{leaf}: {_yaml_value(current)}")
    return "\n".join(line.rstrip() for line in lines) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def parameters_markdown(config: object, *, prefix: str = "") -> str:
    """A Markdown table of the config's (or list of configs') ROS parameters: parameter, default, range,
    live?, meaning; for README files, checked by a test against the declarations."""
    rows = ["| parameter | default | range | live | meaning |", "|---|---|---|---|---|"]
    for c in _configs(config):
        for name, info in ros_parameters(type(c), prefix=prefix).items():
            spec = info.spec
            default = f"`{_yaml_value(get_path(c, info.path))}`" + (f" {spec.unit}" if spec.unit else "")
            meaning = spec.help.strip() + (f" ({spec.none_means!r} = None)" if spec.none_means else "")
            rows.append(f"| `{name}` | {_cell(default)} | {_cell(spec.constraints())} | "
                        f"{'yes' if spec.live else 'start-up'} | {_cell(meaning)} |")
    return "\n".join(rows) + "\n"


def parameters_text(config: object, *, prefix: str = "", width: int = 100) -> str:
    """The parameters as `--help` text: each name, then its description, default and live/start-up."""
    lines = []
    for c in _configs(config):
        for name, info in ros_parameters(type(c), prefix=prefix).items():
            lines.append(f"  {name}")
            lines += wrap(f"{_comment(info)}; default {fmt(get_path(c, info.path))}", width, " " * 6)
    return "\n".join(lines) + "\n"


# Command line --------------------------------------------------------------------------------------------


def _load(spec: str, need_node: bool) -> tuple[str, object]:
    from robocap_msgs_py.cli import fail

    target, _, node_name = spec.partition("@")
    module_name, _, class_name = target.partition(":")
    if not module_name or not class_name or (need_node and not node_name):
        fail(f"{spec}: expected MODULE:CLASS{'@NODE' if need_node else '[@NODE]'}, "
             "e.g. robocap_segmenter.node:SegmenterNodeConfig@robocap_segmenter")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        fail(f"{spec}: cannot import {module_name}: {exc}")
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        fail(f"{spec}: {module_name} has no config dataclass {class_name}")
    try:
        return node_name, typing.cast(Callable[[], object], cls)()
    except (TypeError, ValueError) as exc:
        fail(f"{spec}: {class_name}() needs arguments or is invalid: {exc}")


BLOCK_BEGIN = "<!-- BEGIN generated {name}: make params -->"
BLOCK_END = "<!-- END generated {name} -->"
"""The markers around a generated block in a Markdown file (`--block NAME`); the lines between them are replaced."""


def replace_block(document: str, name: str, text: str) -> str:
    """`document` with the lines between the markers of block `name` replaced by `text`; ValueError when the
    markers are missing or out of order."""
    begin, end = BLOCK_BEGIN.format(name=name), BLOCK_END.format(name=name)
    lines = document.splitlines(True)
    starts = [i for i, line in enumerate(lines) if line.strip() == begin]
    ends = [i for i, line in enumerate(lines) if line.strip() == end]
    if len(starts) != 1 or len(ends) != 1 or ends[0] < starts[0]:
        raise ValueError(f"needs one line {begin!r} and, after it, one line {end!r}")
    return "".join([*lines[: starts[0] + 1], text, *lines[ends[0]:]])


def render(fmt: str, specs: Sequence[str]) -> str:
    """The text of `python -m robocap_msgs_py.parameters FMT SPEC...` (yaml, markdown or text)."""
    loaded = [_load(spec, fmt == "yaml") for spec in specs]
    if fmt == "yaml":
        nodes: dict[str, list[object]] = {}
        for node_name, config in loaded:
            nodes.setdefault(node_name, []).append(config)
        command = " ".join(["python -m robocap_msgs_py.parameters yaml", *specs])
        return parameters_yaml(nodes, header=f"Generated from the config classes by: {command}\n"
                                             "Edit the settings in the code, not this file (then: make params).")
    if fmt == "markdown":
        return parameters_markdown([config for _, config in loaded])
    return parameters_text([config for _, config in loaded])


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m robocap_msgs_py.parameters yaml|markdown|text MODULE:CLASS[@node] ... [--check FILE | --write
    FILE] [--block NAME]`."""
    from robocap_msgs_py.cli import OneLineParser, fail

    parser = OneLineParser(prog="python -m robocap_msgs_py.parameters",
                           description="Print, --check or --write the params YAML or README table of config classes.")
    parser.add_argument("format", choices=("yaml", "markdown", "text"))
    parser.add_argument("configs", nargs="+", metavar="MODULE:CLASS[@NODE]",
                        help="config dataclasses; yaml needs the node name of each (configs of one node are merged)")
    target = parser.add_mutually_exclusive_group()
    target.add_argument("--check", metavar="FILE", type=Path, default=None,
                        help="compare with FILE instead of printing: exit 1 with a diff when it is out of date")
    target.add_argument("--write", metavar="FILE", type=Path, default=None, help="write FILE instead of printing")
    parser.add_argument("--block", metavar="NAME", default=None,
                        help=f"with --check/--write: only the lines of FILE between {BLOCK_BEGIN!r} and "
                             f"{BLOCK_END!r}")
    args = parser.parse_args(argv)
    text = render(args.format, args.configs)
    path: Path | None = args.check or args.write
    if path is None:
        if args.block:
            fail("--block: needs --check FILE or --write FILE")
        sys.stdout.write(text)
        return 0
    try:
        current = path.read_text(encoding="utf-8") if path.exists() or args.check or args.block else ""
    except OSError as exc:
        fail(f"{path}: cannot read it: {exc.strerror}")
    wanted = text
    if args.block:
        try:
            wanted = replace_block(current, args.block, text)
        except ValueError as exc:
            fail(f"{path}: block {args.block}: {exc}")
    if args.write is not None:
        if wanted != current:
            try:
                atomic_write_text(path, wanted)
            except OSError as exc:
                fail(f"{path}: cannot write it: {exc.strerror}")
        return 0
    if current == wanted:
        return 0
    sys.stderr.writelines(difflib.unified_diff(current.splitlines(True), wanted.splitlines(True),
                                               str(path), "generated"))
    print(f"error: {path}: out of date; regenerate it with `make params` (or this command with --write instead of "
          "--check)", file=sys.stderr)
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
