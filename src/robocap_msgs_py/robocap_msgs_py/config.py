"""Typed config dataclasses, each field declared once: default, help, unit, range, choices and mutability.

A component's config is a frozen dataclass whose fields are `setting(...)`s, or `group(...)`s for a nested
config. From that one declaration this module derives validation (`validate`, called in `__post_init__`),
dict/JSON (`to_dict`, `from_dict` with `Migration`s for old layouts), path updates (`replace_path`) and
command-line options (`add_options` -> `OptionTable`); robocap_msgs_py.parameters derives ROS parameters,
their descriptors, live updates and the params YAML / README tables from the same metadata. Pure Python.

    @dataclass(frozen=True)
    class BoundaryConfig:
        hold_time_s: float = setting(3.0, "Still this long after the last motion: the action ended",
                                     unit="s", range=(0.1, 60.0), live=True)
        max_action_s: float = setting(180.0, "An action open this long is closed anyway", unit="s",
                                      range=(0.0, None), open=(True, False))

        def __post_init__(self) -> None:
            validate(self)  # first: types, ranges, choices; converts int -> float and list -> tuple
            if self.max_action_s <= self.hold_time_s:  # cross-field rules by hand, as ConfigError
                raise ConfigError("max_action_s", f"must exceed hold_time_s ({self.hold_time_s}), got ...")

Paths are dotted attribute paths ("encoder.cae.epochs"). A field's *name* is its path without the groups
declared with `flatten=True`; ROS parameter names and option names are made from it (`cae.epochs`,
`--cae-epochs`). Every ConfigError names the path (or, once reported by the CLI or ROS layer, the option or
parameter) and the problem.
"""

import argparse
import copy
import dataclasses
import math
import numbers
import re
import textwrap
import types
import typing
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

T = TypeVar("T")
Number = int | float
Migration = Callable[[dict[str, Any]], dict[str, Any]]
"""Turns a dict of an older layout into the current one (from_dict applies them in order, to a copy)."""
REQUIRED: Any = dataclasses.MISSING
"""`setting(REQUIRED, ...)`: the field has no default (for derived sizes that code always supplies)."""

_META = "robocap_msgs_py.config"
_SCALARS: tuple[type, ...] = (bool, int, float, str)


class ConfigError(ValueError):
    """A config value is wrong: str is `"<path>: <problem>"`; `.path` names the field, `.problem` says why."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}" if path else problem)

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        return ConfigError, (self.path, self.problem)

    def under(self, prefix: str) -> "ConfigError":
        """The same error for a config nested at `prefix` ("encoder." or "encoder")."""
        prefix = prefix.rstrip(".")
        if not prefix:
            return self
        return ConfigError(f"{prefix}.{self.path}" if self.path else prefix, self.problem)


@dataclass(frozen=True)
class Spec:
    """What `setting()` declares about one field."""

    help: str
    unit: str = ""
    low: Number | None = None
    high: Number | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[Any, ...] = ()
    none_means: str = ""
    """For an Optional field: what None means, one word used on the command line too (k=None: 'elbow')."""
    cli: bool = True
    ros: bool = True
    live: bool = False
    """May change while a node runs (a writable ROS parameter); False: start-up only (read-only)."""
    key: str = ""
    """Another name accepted for this field by from_dict (an older file's name); to_dict writes the field name."""
    derived: bool = False
    """Set by code (vocabulary sizes, per-fold seeds), never by the user: no option and no ROS parameter."""

    @property
    def exposed_cli(self) -> bool:
        return self.cli and not self.derived

    @property
    def exposed_ros(self) -> bool:
        return self.ros and not self.derived

    def range_text(self) -> str:
        """'in [0.1, 60]', 'in (0, 1)', '>= 1', '> 0', '<= 5' or ''."""
        lo, hi = self.low, self.high
        if lo is not None and hi is not None:
            return f"in {'(' if self.low_open else '['}{fmt(lo)}, {fmt(hi)}{')' if self.high_open else ']'}"
        if lo is not None:
            return f"{'>' if self.low_open else '>='} {fmt(lo)}"
        if hi is not None:
            return f"{'<' if self.high_open else '<='} {fmt(hi)}"
        return ""

    def choices_text(self) -> str:
        """"one of 'a', 'b'" or ''."""
        return "one of " + ", ".join(_literal(c) for c in self.choices) if self.choices else ""

    def constraints(self) -> str:
        """Range and choices as one phrase ('in [1, 20]', "one of 'a', 'b'"), '' when unconstrained."""
        return "; ".join(t for t in (self.range_text(), self.choices_text()) if t)

    def describe(self) -> str:
        """help, unit and constraints in one line: 'Hold time [s]; in [0.1, 60]'."""
        text = self.help.strip()
        if self.unit:
            text += f" [{self.unit}]"
        if self.constraints():
            text += f"; {self.constraints()}"
        if self.none_means:
            text += f"; or {self.none_means!r}"
        return text


@dataclass(frozen=True)
class GroupSpec:
    """What `group()` declares about a nested config field."""

    help: str
    flatten: bool = False
    """Its fields' names (ROS parameters, options) take no prefix: `hold_time_s`, not `boundary.hold_time_s`."""


def setting(
    default: T,
    help: str,
    *,
    unit: str = "",
    range: tuple[Number | None, Number | None] | None = None,
    open: tuple[bool, bool] = (False, False),
    choices: Iterable[Any] = (),
    none_means: str = "",
    cli: bool = True,
    ros: bool = True,
    live: bool = False,
    key: str = "",
    derived: bool = False,
) -> T:
    """A dataclass field with its default and everything the mappings need: `range=(lo, hi)` (None: open end)
    is closed unless `open=(True, ...)`, it applies to each item of a tuple; `live=True` lets a running node
    change it; `derived=True` is for values set by code. `default` may be REQUIRED."""
    if not help.strip():
        raise TypeError("setting(): help must say what the field means")
    lo, hi = range if range is not None else (None, None)
    for bound in (lo, hi):
        if bound is not None and (isinstance(bound, bool) or not isinstance(bound, int | float)
                                  or not math.isfinite(bound)):
            raise TypeError(f"setting(): range bounds must be finite numbers or None, got {range!r}")
    if lo is not None and hi is not None and lo > hi:
        raise TypeError(f"setting(): range {range!r} is empty")
    spec = Spec(help=help, unit=unit, low=lo, high=hi, low_open=bool(open[0]), high_open=bool(open[1]),
                choices=tuple(choices), none_means=none_means, cli=cli, ros=ros, live=live, key=key,
                derived=derived)
    field: Any = dataclasses.field(default=default, metadata={_META: spec})
    return typing.cast(T, field)


@dataclass(frozen=True)
class AttachedSpec:
    """What `attached()` declares about a field that is not a setting."""

    help: str


def attached(default: Any = dataclasses.MISSING, help: str = "", *, factory: Callable[[], Any] | None = None) -> Any:
    """A field that is not a setting but an object the code hands along with a config (a path, a mapping of extra
    ROS parameters): no validation, no dict key, no option, no ROS parameter; replace_path and OptionTable.build
    keep its value. Give `default` or `factory`."""
    if not help.strip():
        raise TypeError("attached(): help must say what the field holds")
    if (default is dataclasses.MISSING) == (factory is None):
        raise TypeError("attached(): give a default or a factory")
    metadata = {_META: AttachedSpec(help=help)}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def group(factory: Callable[[], T], help: str, *, flatten: bool = False) -> T:
    """A nested config field built by `factory` (the nested class, or a lambda giving other defaults)."""
    field: Any = dataclasses.field(default_factory=factory, metadata={_META: GroupSpec(help=help, flatten=flatten)})
    return typing.cast(T, field)


# Types ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Kind:
    base: type
    """bool, int, float or str (of the items, for a tuple)."""
    optional: bool = False
    many: bool = False
    length: int | None = None
    """Fixed-length tuples: the length."""

    @property
    def text(self) -> str:
        words = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
        if not self.many:
            return words[self.base]
        plural = {bool: "booleans", int: "integers", float: "numbers", str: "strings"}[self.base]
        return f"a list of {self.length} {plural}" if self.length is not None else f"a list of {plural}"


def _kind(annotation: Any, where: str) -> _Kind:
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    optional = False
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            optional = True
            annotation = rest[0]
            origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation in _SCALARS:
        return _Kind(annotation, optional)
    if origin is tuple and args:
        if len(args) == 2 and args[1] is Ellipsis and args[0] in _SCALARS:
            return _Kind(args[0], optional, many=True)
        if Ellipsis not in args and len(set(args)) == 1 and args[0] in _SCALARS:
            return _Kind(args[0], optional, many=True, length=len(args))
    raise TypeError(f"{where}: type {annotation!r} is not supported: use bool, int, float, str, a tuple of one "
                    "of them, `X | None`, or a nested config dataclass with group()")


@dataclass(frozen=True)
class _Entry:
    """One direct field of a config class."""

    name: str
    spec: Spec | GroupSpec
    kind: _Kind | None
    group: type | None
    annotation: Any
    field: "dataclasses.Field[Any]"


_ENTRIES: dict[type, tuple[_Entry, ...]] = {}


def _entries(cls: type) -> tuple[_Entry, ...]:
    cached = _ENTRIES.get(cls)
    if cached is None:
        cached = _ENTRIES[cls] = _read_entries(cls)
    return cached


def _read_entries(cls: type) -> tuple[_Entry, ...]:
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"{cls!r} is not a config dataclass")
    hints = typing.get_type_hints(cls)
    entries = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        where = f"{cls.__name__}.{f.name}"
        spec = f.metadata.get(_META)
        if isinstance(spec, AttachedSpec):
            continue
        if isinstance(spec, GroupSpec):
            nested = hints[f.name]
            if not (isinstance(nested, type) and dataclasses.is_dataclass(nested)):
                raise TypeError(f"{where}: group() needs a config dataclass type, got {nested!r}")
            entries.append(_Entry(f.name, spec, None, nested, nested, f))
        elif isinstance(spec, Spec):
            kind = _kind(hints[f.name], where)
            if spec.none_means and not kind.optional:
                raise TypeError(f"{where}: none_means needs an Optional type (`X | None`)")
            entries.append(_Entry(f.name, spec, kind, None, hints[f.name], f))
        else:
            raise TypeError(f"{where}: declare it with setting() or group() (help, range...), or attached() for an "
                            "object that is not a setting, not a bare default")
    return tuple(entries)


# Introspection -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FieldInfo:
    """One leaf field of a config class, nested groups walked."""

    path: str
    """Dotted attribute path: 'encoder.cae.epochs'."""
    name: str
    """The path without flattened groups: the ROS parameter name and (with '-') the option name."""
    type: Any
    default: Any
    """The default, from the enclosing groups' factories (dataclasses.MISSING when REQUIRED)."""
    spec: Spec
    owner: type
    """The dataclass that declares the field."""

    @property
    def attr(self) -> str:
        """The attribute name: the last part of the path."""
        return self.path.rpartition(".")[2]

    @property
    def kind(self) -> _Kind:
        return _kind(self.type, f"{self.owner.__name__}.{self.attr}")


@dataclass(frozen=True)
class GroupInfo:
    """One nested group of a config class."""

    path: str
    name: str
    """Its fields' name prefix (the path without flattened groups); '' when only flattened groups lead to it."""
    spec: GroupSpec
    type: type


_FROM_CLASS: Any = object()


def _walk(cls: type, default: Any, path: str, name: str) -> Iterable[FieldInfo | GroupInfo]:
    for e in _entries(cls):
        p = f"{path}{e.name}"
        if default is _FROM_CLASS:
            value = e.field.default_factory() if e.field.default_factory is not dataclasses.MISSING \
                else e.field.default
        else:
            value = getattr(default, e.name)
        if isinstance(e.spec, GroupSpec):
            assert e.group is not None
            n = name if e.spec.flatten else f"{name}{e.name}."
            yield GroupInfo(p, n.rstrip("."), e.spec, e.group)
            yield from _walk(e.group, value, p + ".", n)
        else:
            yield FieldInfo(p, f"{name}{e.name}", e.annotation, value, e.spec, cls)


_INFOS: dict[type, tuple[FieldInfo | GroupInfo, ...]] = {}


def _infos(cls: type) -> tuple[FieldInfo | GroupInfo, ...]:
    cached = _INFOS.get(cls)
    if cached is None:
        cached = _INFOS[cls] = tuple(_walk(cls, _FROM_CLASS, "", ""))
    return cached


def fields_of(cls: type) -> list[FieldInfo]:
    """Every leaf field of the config class `cls`, nested groups walked depth-first, in declaration order."""
    return [i for i in _infos(cls) if isinstance(i, FieldInfo)]


def groups_of(cls: type) -> list[GroupInfo]:
    """Every nested group of the config class `cls`, depth-first."""
    return [i for i in _infos(cls) if isinstance(i, GroupInfo)]


def get_path(config: object, path: str) -> Any:
    """The value at dotted `path` ('encoder.cae.seed')."""
    value = config
    for part in path.split("."):
        value = getattr(value, part)
    return value


def locate(path: str, names: Mapping[str, str]) -> str | None:
    """`path` of an error ('a.b', 'a.b[2]') translated by `names` (field path -> option or parameter name),
    using the longest field path that contains it; None when no field does."""
    best = None
    for field_path in names:
        inside = path == field_path or path.startswith((field_path + "[", field_path + "."))
        if inside and (best is None or len(field_path) > len(best)):
            best = field_path
    return None if best is None else names[best] + path[len(best):]


# Validation ----------------------------------------------------------------------------------------------


def fmt(value: Any) -> str:
    """A number or value as written in messages and tables: 60.0 -> '60', 1e-06 -> '1e-06'."""
    if isinstance(value, float):
        text = repr(value)
        return text[:-2] if text.endswith(".0") else text
    if isinstance(value, tuple | list):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return repr(value) if isinstance(value, str) else str(value)


def _literal(value: Any) -> str:
    return repr(value) if isinstance(value, str) else fmt(value)


def _expected(kind: _Kind, spec: Spec) -> str:
    if spec.choices and not kind.many:
        text = spec.choices_text()
    else:
        text = kind.text
        if kind.many and (spec.range_text() or spec.choices):
            text += f", each {spec.constraints()}"
        elif spec.range_text():
            text += f" {spec.range_text()}"
    if kind.optional:
        text += f", or None ({spec.none_means!r})" if spec.none_means else ", or None"
    return text


def _scalar(path: str, value: Any, base: type, kind: _Kind, spec: Spec) -> Any:
    def bad() -> ConfigError:
        return ConfigError(path, f"must be {_expected(kind, spec)}, got {value!r}")

    out = value
    if base is bool:
        if not isinstance(value, bool):
            raise bad()
    elif base is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise bad()
        out = value if type(value) is int else int(value)
    elif base is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise bad()
        try:
            out = value if type(value) is float else float(value)
        except (OverflowError, ValueError):
            raise bad() from None
        if not math.isfinite(out):
            raise bad()
    elif not isinstance(value, str):
        raise bad()
    if base in (int, float):
        lo, hi = spec.low, spec.high
        if (lo is not None and (out <= lo if spec.low_open else out < lo)) or \
                (hi is not None and (out >= hi if spec.high_open else out > hi)):
            raise bad()
    if spec.choices and out not in spec.choices:
        raise bad()
    return out


def check_value(path: str, value: Any, annotation: Any, spec: Spec) -> Any:
    """`value` checked against the field's type and spec and normalised (int -> float for float fields, a list
    -> tuple for tuple fields); ConfigError naming `path` otherwise."""
    kind = _kind(annotation, path)
    if value is None:
        if kind.optional:
            return None
        raise ConfigError(path, f"must be {_expected(kind, spec)}, got None")
    if not kind.many:
        return _scalar(path, value, kind.base, kind, spec)
    if not isinstance(value, list | tuple):
        raise ConfigError(path, f"must be {_expected(kind, spec)}, got {value!r}")
    if kind.length is not None and len(value) != kind.length:
        raise ConfigError(path, f"must be {_expected(kind, spec)}, got {len(value)} items: {fmt(value)}")
    item = _Kind(kind.base)
    items = tuple(_scalar(f"{path}[{i}]", v, kind.base, item, spec) for i, v in enumerate(value))
    same = type(value) is tuple and all(a is b for a, b in zip(items, value, strict=True))
    return value if same else items


def validate(config: object) -> None:
    """Check every field of the config dataclass `config` against its setting() and normalise it in place
    (frozen too: int -> float, list -> tuple). Call it first in `__post_init__`, then the cross-field rules."""
    for e in _entries(type(config)):
        value = getattr(config, e.name)
        if e.group is not None:
            if not isinstance(value, e.group):
                raise ConfigError(e.name, f"must be an instance of {e.group.__name__}, got {type(value).__name__}")
            continue
        assert isinstance(e.spec, Spec)
        checked = check_value(e.name, value, e.annotation, e.spec)
        if checked is not value:
            object.__setattr__(config, e.name, checked)


# Dicts ---------------------------------------------------------------------------------------------------


def to_dict(config: object) -> dict[str, Any]:
    """JSON-able dict of `config`: nested groups as nested dicts, tuples as lists (see from_dict)."""
    out: dict[str, Any] = {}
    for e in _entries(type(config)):
        value = getattr(config, e.name)
        if e.group is not None:
            out[e.name] = to_dict(value)
        else:
            out[e.name] = list(value) if isinstance(value, tuple) else value
    return out


def _construct(cls: type[T], kwargs: dict[str, Any], prefix: str) -> T:
    """cls(**kwargs), validated even if its __post_init__ forgot to, errors under `prefix`."""
    try:
        config = cls(**kwargs)
        validate(config)
        return config
    except ConfigError as exc:
        raise exc.under(prefix) from exc
    except ValueError as exc:  # a nested config that still raises plain ValueError
        if prefix:
            raise ConfigError(prefix.rstrip("."), str(exc)) from exc
        raise


def _from_dict(cls: type[T], data: Any, prefix: str, base: Any) -> T:
    """`base`: the enclosing config's default for this group (its factory's), whose values fill missing keys."""
    if not isinstance(data, Mapping):
        raise ConfigError(prefix.rstrip("."), f"must be an object of {cls.__name__} fields, got {data!r:.60}")
    entries = _entries(cls)
    by_key = {e.name: e for e in entries}
    by_key.update({e.spec.key: e for e in entries if isinstance(e.spec, Spec) and e.spec.key})
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        e = by_key.get(key)
        if e is None:
            known = ", ".join(x.name for x in entries)
            raise ConfigError(f"{prefix}{key}", f"unknown field of {cls.__name__} (known: {known})")
        if e.name in kwargs:
            raise ConfigError(f"{prefix}{e.name}", f"given twice (also as {key!r})")
        if e.group is not None and not isinstance(value, e.group):
            factory = typing.cast(Callable[[], Any], e.field.default_factory)
            nested = getattr(base, e.name) if base is not None else factory()
            value = _from_dict(e.group, value, f"{prefix}{e.name}.", nested)
        kwargs[e.name] = value
    if base is not None:
        kwargs = {**_init_values(base), **kwargs}
    for e in entries:
        if e.name not in kwargs and e.field.default is dataclasses.MISSING \
                and e.field.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{prefix}{e.name}", "missing (it has no default)")
    return _construct(cls, kwargs, prefix)


def from_dict(cls: type[T], data: Mapping[str, Any], *, migrations: Sequence[Migration] = ()) -> T:
    """Inverse of to_dict: `migrations` first turn an older layout into this one; missing keys take their
    defaults (in a group: those of the group's factory, as fields_of reports them), a field's `key` is accepted
    for its name, unknown keys and bad values raise ConfigError."""
    if migrations:
        migrated: dict[str, Any] = copy.deepcopy(dict(data))
        for migration in migrations:
            migrated = migration(migrated)
        data = migrated
    return _from_dict(cls, data, "", None)


def moved(mapping: Mapping[str, str | Sequence[str]]) -> Migration:
    """A Migration moving keys of an older (e.g. flat) dict to dotted paths of the new layout; one old key may
    fill several paths (`{"embedding_dim": ["captioner.word_embedding_dim", "captioner.token_embedding_dim"]}`).
    A key that is absent is skipped; a destination that is already set is a ConfigError."""

    def migrate(data: dict[str, Any]) -> dict[str, Any]:
        out = dict(data)
        for old, new in mapping.items():
            if old not in out:
                continue
            value = out.pop(old)
            for path in [new] if isinstance(new, str) else new:
                *parents, leaf = path.split(".")
                node = out
                for part in parents:
                    child = node.setdefault(part, {})
                    if not isinstance(child, dict):
                        raise ConfigError(part, f"must be an object (moving {old!r} to {path!r})")
                    node = child
                if leaf in node:
                    raise ConfigError(path, f"set twice: by {old!r} of the old layout and by {path!r}")
                node[leaf] = copy.deepcopy(value)
        return out

    return migrate


def replace_path(config: T, changes: Mapping[str, Any]) -> T:
    """A copy of `config` with the values at dotted paths replaced (`{"encoder.cae.seed": 3}`), every nested
    config rebuilt and validated; ConfigError naming the full path otherwise."""
    return _replace(config, changes, "")


def _replace(config: T, changes: Mapping[str, Any], prefix: str) -> T:
    entries = {e.name: e for e in _entries(type(config))}
    direct: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for path, value in changes.items():
        head, dot, rest = path.partition(".")
        e = entries.get(head)
        if e is None:
            raise ConfigError(f"{prefix}{head}", f"unknown field of {type(config).__name__} "
                                                 f"(known: {', '.join(entries)})")
        if dot:
            if e.group is None:
                raise ConfigError(f"{prefix}{head}", f"is not a nested config (cannot set {path!r})")
            nested.setdefault(head, {})[rest] = value
        else:
            direct[head] = value
    for head, sub in nested.items():
        if head in direct:
            raise ConfigError(f"{prefix}{head}", "set both as a whole and by its fields")
        direct[head] = _replace(getattr(config, head), sub, f"{prefix}{head}.")
    if not direct:
        return config
    kwargs = _init_values(config)
    kwargs.update(direct)
    return _construct(type(config), kwargs, prefix)


def _init_values(config: object) -> dict[str, Any]:
    """Every constructor argument of `config` (settings, groups and attached fields) as it is."""
    return {f.name: getattr(config, f.name) for f in dataclasses.fields(config)  # type: ignore[arg-type]
            if f.init}


# Command line --------------------------------------------------------------------------------------------


def _option_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _none_word(spec: Spec) -> str:
    return spec.none_means or "none"


def _parser(kind: _Kind, spec: Spec) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        if kind.optional and text == _none_word(spec):
            return None
        try:
            if kind.base is int:
                return int(text)
            if kind.base is float:
                return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {_expected(kind, spec)}, got {text!r}") from None
        if kind.base is bool:
            if text.lower() in ("true", "1", "yes", "on"):
                return True
            if text.lower() in ("false", "0", "no", "off"):
                return False
            raise argparse.ArgumentTypeError(f"must be {_expected(kind, spec)}, got {text!r}")
        return text

    parse.__name__ = kind.text
    return parse


@dataclass(frozen=True)
class Option:
    """One command-line option and the fields it sets."""

    flag: str
    paths: tuple[str, ...]
    dest: str
    info: FieldInfo
    """The first field's description (type, help, default)."""


@dataclass(frozen=True)
class OptionTable:
    """The options that add_options generated for a config class, and their inverse."""

    cls: type
    options: tuple[Option, ...]

    @property
    def option_of(self) -> dict[str, str]:
        """Field path -> the option that sets it."""
        return {path: o.flag for o in self.options for path in o.paths}

    def changes(self, args: argparse.Namespace) -> dict[str, Any]:
        """Field path -> value, for the options given on the command line."""
        given = vars(args)
        return {path: given[o.dest] for o in self.options if o.dest in given for path in o.paths}

    def error_line(self, exc: ConfigError) -> str:
        """`exc` reported under its option: '--cae-epochs: must be ...' (its dotted path if it has none)."""
        where = locate(exc.path, self.option_of)
        return f"{where}: {exc.problem}" if where is not None else str(exc)

    def build(self, cls: type[T], args: argparse.Namespace, base: T | None = None) -> T:
        """`base` (default: `cls()`) with the options given in `args`; a ConfigError exits through
        robocap_msgs_py.cli.fail as one line under its option: `error: --cae-epochs: must be ...`."""
        from robocap_msgs_py.cli import fail

        if not (isinstance(cls, type) and issubclass(cls, self.cls)):
            raise TypeError(f"these options were made for {self.cls.__name__}, not {cls!r}")
        try:
            return replace_path(base if base is not None else cls(), self.changes(args))
        except ConfigError as exc:
            fail(self.error_line(exc))

    def argv(self, config: object, *, changed_only: bool = False) -> list[str]:
        """The options that rebuild `config` with build() (all of them, or only those that differ from the
        defaults); ConfigError when an option's fields differ, which the command line cannot express."""
        if not isinstance(config, self.cls):
            raise TypeError(f"these options were made for {self.cls.__name__}, got {type(config).__name__}")
        out: list[str] = []
        for o in self.options:
            value = get_path(config, o.paths[0])
            for path in o.paths[1:]:
                other = get_path(config, path)
                if other != value:
                    raise ConfigError(path, f"is {fmt(other)} but {o.paths[0]} is {fmt(value)}: {o.flag} sets both, "
                                            "so no command line gives this config")
            if changed_only and value == o.info.default:
                continue
            kind = o.info.kind
            if value is None:
                out.append(f"{o.flag}={_none_word(o.info.spec)}")
            elif kind.many:
                if any(isinstance(v, str) and v.startswith("-") for v in value):
                    raise ConfigError(o.paths[0], f"items starting with '-' cannot follow {o.flag}: {value!r}")
                out += [o.flag, *(_option_text(v) for v in value)]
            elif kind.base is bool and not kind.optional:
                out.append(o.flag if value else "--no-" + o.flag[2:])
            else:
                out.append(f"{o.flag}={_option_text(value)}")
        return out


def option_name(name: str, prefix: str = "") -> str:
    """'--cae-epochs' for the field name 'cae.epochs'."""
    return "--" + (prefix + name).replace(".", "-").replace("_", "-").strip("-")


def _help(info: FieldInfo) -> str:
    text = info.spec.describe()
    if info.default is not dataclasses.MISSING:
        default = info.default
        if default is None:
            shown = _none_word(info.spec)
        elif isinstance(default, tuple):
            shown = " ".join(_option_text(v) for v in default) or "(none)"
        else:
            shown = _option_text(default)
        text += f"; default {shown}"
    return text.replace("%", "%%")


def add_options(
    parser: argparse.ArgumentParser,
    cls: type,
    *,
    prefix: str = "",
    aliases: Mapping[str, Sequence[str]] | None = None,
    only: Collection[str] | None = None,
    title: str | None = None,
    defaults: object | None = None,
) -> OptionTable:
    """Add an option per field of `cls` (`--hold-time-s`, nested `--cae-epochs`; `prefix` is put before the
    name) with help from its setting; `aliases` maps an option to the fields it sets (several: one option sets
    them all, e.g. `{"--hidden-size": ["captioner.hidden_size", "captioner.word_embedding_dim"]}`); `only`
    keeps the fields under these paths. Options not given leave the base config's values (OptionTable.build);
    `defaults`, an instance of `cls`, is the base the program builds on, whose values the help shows (default:
    the class defaults)."""
    infos = {i.path: i for i in fields_of(cls)}
    if defaults is not None:
        if not isinstance(defaults, cls):
            raise TypeError(f"defaults: expected a {cls.__name__}, got {type(defaults).__name__}")
        infos = {p: dataclasses.replace(i, default=get_path(defaults, p)) for p, i in infos.items()}
    aliases = dict(aliases or {})
    aliased: set[str] = set()
    for flag, paths in aliases.items():
        if not flag.startswith("--") or not paths or isinstance(paths, str):
            raise TypeError(f"aliases: {flag!r} must be an option '--name' mapped to a list of field paths")
        for path in paths:
            if path not in infos:
                raise TypeError(f"aliases: {flag}: {path!r} is not a field of {cls.__name__}")
            if not infos[path].spec.exposed_cli:
                raise TypeError(f"aliases: {flag}: {path} is declared with cli=False or derived=True")
            if infos[path].kind != infos[paths[0]].kind:
                raise TypeError(f"aliases: {flag}: {path} and {paths[0]} have different types")
        aliased.update(paths)

    def wanted(path: str) -> bool:
        return only is None or any(path == o or path.startswith(o + ".") for o in only)

    options = [Option(option_name(i.name, prefix), (i.path,), "", i) for i in infos.values()
               if i.spec.exposed_cli and i.path not in aliased and wanted(i.path)]
    options += [Option(flag, tuple(paths), "", infos[paths[0]]) for flag, paths in aliases.items()]
    order = {path: n for n, path in enumerate(infos)}
    options.sort(key=lambda o: order[o.paths[0]])  # declaration order, aliases where their first field is
    target: Any = parser.add_argument_group(title) if title else parser
    table = []
    for o in options:
        dest = o.flag[2:].replace("-", "_")
        o = dataclasses.replace(o, dest=dest)
        kind, spec = o.info.kind, o.info.spec
        kwargs: dict[str, Any] = {"dest": dest, "default": argparse.SUPPRESS, "help": _help(o.info)}
        if kind.base is bool and not kind.many and not kind.optional:
            kwargs["action"] = argparse.BooleanOptionalAction
        else:
            kwargs["type"] = _parser(kind, spec)
            metavar = {int: "N", float: "X", str: "TEXT", bool: "BOOL"}[kind.base]
            if spec.choices:
                metavar = "{" + ",".join(str(c) for c in spec.choices) + "}"
            if kind.optional:
                metavar += "|" + _none_word(spec)
            kwargs["metavar"] = metavar
            if kind.many:
                kwargs["nargs"] = kind.length if kind.length is not None else "*"
        target.add_argument(o.flag, **kwargs)
        table.append(o)
    return OptionTable(cls, tuple(table))


def wrap(text: str, width: int, indent: str) -> list[str]:
    """`text` as lines of at most `width` characters starting with `indent` (for comments in generated files);
    a bracketed range such as '(0, 60]' is never split."""
    glued = re.sub(r"[\[(][^\[\]()]*[\])]", lambda m: m.group(0).replace(" ", "\0"), text)
    lines = textwrap.wrap(glued, width=width, initial_indent=indent, subsequent_indent=indent,
                          break_on_hyphens=False)
    return [line.replace("\0", " ") for line in lines] or [indent.rstrip()]


def parse_mapping(entries: Sequence[str], what: str, example: str = "FROM:=TO") -> dict[str, str]:
    """A ROS remap-style list ``["FROM:=TO", ...]`` as a dict (topic maps, joint maps). ValueError naming `what`,
    the entry and the form expected (`example`)."""
    out: dict[str, str] = {}
    for i, entry in enumerate(entries):
        source, sep, target = str(entry).partition(":=")
        source, target = source.strip(), target.strip()
        if not sep or not source or not target or ":=" in target:
            raise ValueError(f"{what}[{i}]: {entry!r} is not FROM:=TO (e.g. \"{example}\")")
        if source in out:
            raise ValueError(f"{what}[{i}]: {source!r} is mapped twice")
        out[source] = target
    return out

