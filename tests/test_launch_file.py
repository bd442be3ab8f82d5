"""The launch file, checked without `launch` (not on PyPI): it is loaded with a small stand-in for the few launch and
launch_ros classes it uses, which records what it builds. What is checked is real: every argument reaches a
parameter that the node declares, with that parameter's type, and a default that the node's config accepts and that
equals the code's default; the executables and params files it names are installed; the params files apply to the
nodes in the launch file's namespace."""

from __future__ import annotations

import importlib.util
import sys
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml
from ament_index_python.packages import get_package_prefix, get_package_share_directory

from robocap_captioner.node import CaptionerNodeConfig
from robocap_msgs_py import topics
from robocap_msgs_py.config import ConfigError, check_value, get_path
from robocap_msgs_py.parameters import flatten_parameters, ros_parameters
from robocap_segmenter.node import SegmenterNodeConfig
from robocap_sim.node import SimNodeConfig

CONFIGS: dict[str, type] = {"robocap_sim": SimNodeConfig, "robocap_segmenter": SegmenterNodeConfig,
                            "robocap_captioner": CaptionerNodeConfig}
PARSE: dict[type, Callable[[str], Any]] = {int: int, float: float, str: str,
                                           bool: lambda text: {"true": True, "false": False}[text.lower()]}


@dataclass
class Recorded:
    """What one stand-in class was built with."""

    kind: str
    args: tuple[Any, ...]
    kwargs: dict[str, Any] = field(default_factory=dict)


def _recorder(kind: str) -> type:
    class Stand(Recorded):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(kind, args, kwargs)

    Stand.__name__ = kind
    return Stand


@pytest.fixture
def description(monkeypatch: pytest.MonkeyPatch) -> list[Recorded]:
    """The launch file's generate_launch_description(), built with the stand-in classes."""
    names = {
        "launch": ["LaunchDescription"], "launch.actions": ["DeclareLaunchArgument"],
        "launch.conditions": ["IfCondition"], "launch.substitutions": ["LaunchConfiguration"],
        "launch_ros": [], "launch_ros.actions": ["Node"], "launch_ros.parameter_descriptions": ["ParameterValue"],
    }
    for module_name, classes in names.items():
        module = types.ModuleType(module_name)
        for cls in classes:
            setattr(module, cls, _recorder(cls))
        monkeypatch.setitem(sys.modules, module_name, module)
    path = Path(get_package_share_directory("robocap_captioner")) / "launch" / "robocap.launch.py"
    spec = importlib.util.spec_from_file_location("robocap_launch_under_test", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    built = module.generate_launch_description()
    assert built.kind == "LaunchDescription"
    return list(built.args[0])


def _configuration(value: Any) -> str | None:
    """The launch argument a value refers to (LaunchConfiguration or a ParameterValue of one), else None."""
    if isinstance(value, Recorded) and value.kind == "ParameterValue":
        value = value.args[0]
    if isinstance(value, Recorded) and value.kind == "LaunchConfiguration":
        return str(value.args[0])
    return None


def test_every_argument_reaches_a_declared_parameter_of_its_type_with_the_codes_default(
        description: list[Recorded]) -> None:
    arguments = {a.args[0]: a.kwargs for a in description if a.kind == "DeclareLaunchArgument"}
    assert {"namespace", "sim", "seed", "num_actions", "speed_factor", "model", "use_boundary_topic",
            "beam_size"} <= set(arguments)
    assert all(kwargs.get("description") for kwargs in arguments.values())
    nodes = [a for a in description if a.kind == "Node"]
    assert sorted(n.kwargs["name"] for n in nodes) == sorted(CONFIGS)
    used: set[str] = set()
    for node in nodes:
        name = node.kwargs["name"]
        declared = ros_parameters(CONFIGS[name])
        default_config = CONFIGS[name]()
        assert _configuration(node.kwargs["namespace"]) == "namespace", name
        used.add("namespace")
        if "condition" in node.kwargs:
            used.add(str(_configuration(node.kwargs["condition"].args[0])))
        for entry in node.kwargs["parameters"]:
            if isinstance(entry, str):
                continue  # a params file: checked below
            for parameter, value in entry.items():
                assert parameter in declared, f"{name} declares no parameter {parameter!r}"
                info = declared[parameter]
                argument = _configuration(value)
                if argument is None:  # a fixed value the launch file sets
                    check_value(info.path, value, info.type, info.spec)
                    continue
                used.add(argument)
                kind = value.kwargs["value_type"]
                assert kind is info.kind.base, f"{name}.{parameter}: launch types it {kind}, the node {info.kind.base}"
                default = PARSE[kind](arguments[argument]["default_value"])
                try:
                    check_value(info.path, default, info.type, info.spec)
                except ConfigError as exc:
                    pytest.fail(f"launch default of {argument} is refused by {name}: {exc}")
                assert default == get_path(default_config, info.path), \
                    f"launch default {argument}:={default!r} differs from {name}'s own default"
    assert used == set(arguments), f"arguments reaching no node: {set(arguments) - used}"


def test_the_executables_and_params_files_it_names_are_installed(description: list[Recorded]) -> None:
    for node in (a for a in description if a.kind == "Node"):
        package, executable = node.kwargs["package"], node.kwargs["executable"]
        assert (Path(get_package_prefix(package)) / "lib" / package / executable).is_file(), (package, executable)
        files = [entry for entry in node.kwargs["parameters"] if isinstance(entry, str)]
        assert files, f"{node.kwargs['name']} reads no params file"
        for path in files:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
            # a bare node name would apply only in the root namespace, never in the launch file's /robot
            key = f"/**/{node.kwargs['name']}"
            assert key in data, f"{path} has no {key} section (keys: {sorted(data)})"
            assert set(flatten_parameters(data[key]["ros__parameters"])) <= set(
                ros_parameters(CONFIGS[node.kwargs["name"]]))


def test_the_simulator_waits_for_the_graph(description: list[Recorded]) -> None:
    sim = next(a for a in description if a.kind == "Node" and a.kwargs["name"] == "robocap_sim")
    fixed = {k: v for entry in sim.kwargs["parameters"] if isinstance(entry, dict) for k, v in entry.items()}
    assert fixed["wait_for_subscribers"] >= 1 and fixed["wait_for_captioner"] is True


def _effective(node: Recorded, name: str, config: type) -> Any:
    """The value a launched node gets for parameter `name`: its fixed overrides, else its params files, else the
    code's default."""
    value = getattr(config(), name, None)
    for entry in node.kwargs["parameters"]:
        if isinstance(entry, str):
            section = yaml.safe_load(Path(entry).read_text(encoding="utf-8")).get(f"/**/{node.kwargs['name']}", {})
            value = flatten_parameters(section.get("ros__parameters", {})).get(name, value)
        elif name in entry and _configuration(entry[name]) is None:
            value = entry[name]
    return value


def test_the_simulator_holds_still_longer_than_the_segmenters_hold_time(description: list[Recorded]) -> None:
    """Even a segmenter without an end-pose model, which needs a hold time of stillness to know no action is open,
    captions the first action."""
    nodes = {a.kwargs["name"]: a for a in description if a.kind == "Node"}
    start_still = _effective(nodes["robocap_sim"], "start_still_s", SimNodeConfig)
    hold = get_path(SegmenterNodeConfig(), "boundary.hold_time_s")
    for entry in nodes["robocap_segmenter"].kwargs["parameters"]:
        if isinstance(entry, str):
            section = yaml.safe_load(Path(entry).read_text(encoding="utf-8"))["/**/robocap_segmenter"]
            hold = section["ros__parameters"].get("hold_time_s", hold)
    assert isinstance(start_still, float) and start_still > hold
    assert _effective(nodes["robocap_sim"], "publish_boundaries", SimNodeConfig) is True


def test_the_namespace_argument_defaults_to_the_nodes_own_namespace(description: list[Recorded]) -> None:
    """`ros2 run` (no namespace given) and the launch file's default put the graph in the same namespace, and the
    nodes' topics are relative, so the argument moves the whole graph (namespace:=/robot2 for a second robot)."""
    arguments = {a.args[0]: a.kwargs for a in description if a.kind == "DeclareLaunchArgument"}
    assert arguments["namespace"]["default_value"] == topics.DEFAULT_NAMESPACE == "/robot"
    topics.check_namespace(arguments["namespace"]["default_value"])
    names = [getattr(topics, n) for n in dir(topics) if n.isupper() and n != "DEFAULT_NAMESPACE"]
    assert [n for n in names if n.startswith("/")] == [topics.DIAGNOSTICS]
    assert topics.resolve(topics.CAPTION) == "/robot/caption"
    assert topics.resolve(topics.CAPTION, "/robot2") == "/robot2/caption"
