"""The defaults exist once, in the config dataclasses: the shipped params files and the README/BAGS.md parameter
tables are generated from them (`make params`) and must be up to date; the installed params files are the sources'
and are what the nodes read."""

import runpy
import subprocess
import sys
from pathlib import Path

import yaml
from ament_index_python.packages import get_package_share_directory

from robocap_captioner.node import CaptionerNodeConfig
from robocap_msgs_py.config import get_path
from robocap_msgs_py.parameters import flatten_parameters, ros_parameters
from robocap_segmenter.node import SegmenterNodeConfig
from robocap_sim.node import SimNodeConfig

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "generate_params"


def test_every_generated_file_and_block_is_up_to_date() -> None:
    done = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr + "\nrun `make params` and commit the result"


def test_the_script_knows_every_node_config_and_every_shipped_params_file() -> None:
    generated = runpy.run_path(str(SCRIPT))["GENERATED"]
    targets = {path for path, _ in generated}
    assert {"src/robocap_captioner/config/robocap_params.yaml", "src/robocap_sim/config/sim_params.yaml",
            "README.md", "src/robocap_data/BAGS.md"} <= targets
    shipped = {str(p.relative_to(ROOT)) for p in ROOT.glob("src/*/config/*.yaml")}
    assert shipped <= targets


def test_the_installed_params_files_are_the_generated_ones_and_hold_every_parameter() -> None:
    for package, name, nodes in (
        ("robocap_captioner", "robocap_params.yaml",
         {"robocap_segmenter": SegmenterNodeConfig(), "robocap_captioner": CaptionerNodeConfig()}),
        ("robocap_sim", "sim_params.yaml", {"robocap_sim": SimNodeConfig()}),
    ):
        installed = Path(get_package_share_directory(package)) / "config" / name
        source = ROOT / "src" / package / "config" / name
        assert installed.read_text() == source.read_text(), f"{installed}: stale; run `make build`"
        data = yaml.safe_load(installed.read_text())
        assert set(data) == {f"/**/{node}" for node in nodes}  # any namespace (launch, -r __ns:=/robot2)
        for node, config in nodes.items():
            values = flatten_parameters(data[f"/**/{node}"]["ros__parameters"])
            declared = ros_parameters(type(config))
            # an empty list has no ROS type: the file shows it commented out
            empty = {n for n, info in declared.items() if get_path(config, info.path) == ()}
            assert set(values) == set(declared) - empty, node
            assert all(f"# {n}: []" in installed.read_text() for n in empty), empty
            for parameter, info in declared.items():
                if parameter in empty:
                    continue
                value = values[parameter]
                expected = get_path(config, info.path)
                assert (tuple(value) if isinstance(value, list) else value) == expected, parameter
