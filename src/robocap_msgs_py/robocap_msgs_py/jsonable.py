"""Plain-JSON copies of configs, results and records: the one cleaner every writer of JSON uses."""

import dataclasses
import enum
import json
import math
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any, Literal

import numpy as np

NanPolicy = Literal["null", "error"]


def to_jsonable(value: Any, *, nan: NanPolicy = "null", where: str = "value") -> Any:
    """A copy of `value` made of dicts, lists, str, int, float, bool and None.

    Dataclasses become dicts of their fields, enums their values, paths strings, tuples and numpy arrays lists,
    numpy scalars Python numbers. Non-finite floats become None (`nan="null"`, e.g. metrics) or raise ValueError
    (`nan="error"`, e.g. dataset files, which must round-trip exactly). Keys must be strings; anything else that is not
    JSON raises TypeError naming `where`.
    """
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, enum.Enum):
        return to_jsonable(value.value, nan=nan, where=where)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        if nan == "null":
            return None
        raise ValueError(f"{where}: cannot store the non-finite float {value!r} in JSON")
    if isinstance(value, PurePath):
        return str(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name), nan=nan, where=f"{where}.{f.name}")
                for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: key {k!r} is not a string")
            out[k] = to_jsonable(v, nan=nan, where=f"{where}.{k}")
        return out
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, list | tuple):
        return [to_jsonable(v, nan=nan, where=f"{where}[{i}]") for i, v in enumerate(value)]
    raise TypeError(f"{where}: {type(value).__name__} cannot be stored in JSON")


def json_text(data: Any, *, indent: int | None = 2, nan: NanPolicy = "null", ensure_ascii: bool = True) -> str:
    """Key-sorted JSON of `to_jsonable(data)` ending in a newline (the layout of every robocap JSON file)."""
    return json.dumps(to_jsonable(data, nan=nan), indent=indent, sort_keys=True, ensure_ascii=ensure_ascii,
                      allow_nan=False) + "\n"
