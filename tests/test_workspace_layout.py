"""The package layout: data flows one way (simulator or robot -> data -> segmenter -> captioner), package.xml says
so, and colcon.meta agrees. Reads the sources; starts nothing."""

import ast
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGES = ("robocap_msgs_py", "robocap_data", "robocap_sim", "robocap_segmenter", "robocap_captioner")
ALLOWED: dict[str, set[str]] = {
    "robocap_msgs_py": set(),
    "robocap_data": {"robocap_msgs_py"},
    "robocap_sim": {"robocap_msgs_py", "robocap_data"},
    "robocap_segmenter": {"robocap_msgs_py", "robocap_data"},
    "robocap_captioner": {"robocap_msgs_py", "robocap_data", "robocap_segmenter"},
}
"""Which robocap packages each package's modules may import."""
SIMULATING = {"robocap_captioner/simulated_data.py"}
"""The only captioner module that imports the simulator, lazily: to generate episodes (train/evaluate --generate)."""


def _robocap_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return {n for n in names if n.startswith("robocap_") and n in PACKAGES}


@pytest.mark.parametrize("package", PACKAGES)
def test_modules_import_only_packages_upstream_of_them(package: str) -> None:
    wrong = []
    for path in sorted((SRC / package / package).rglob("*.py")):
        rel = str(path.relative_to(SRC / package))
        allowed = ALLOWED[package] | {package} | ({"robocap_sim"} if rel in SIMULATING else set())
        for name in sorted(_robocap_imports(path) - allowed):
            wrong.append(f"{rel} imports {name}")
    assert not wrong, wrong


def _exec_depends(package: str) -> set[str]:
    root = ET.parse(SRC / package / "package.xml").getroot()
    assert root.findtext("name") == package
    assert root.findtext("export/build_type") == "ament_python"
    return {e.text or "" for e in root.findall("exec_depend")}


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_exactly_the_robocap_packages_imported(package: str) -> None:
    declared = {d for d in _exec_depends(package) if d in PACKAGES}
    imported: set[str] = set()
    for path in (SRC / package / package).rglob("*.py"):
        if str(path.relative_to(SRC / package)) not in SIMULATING:
            imported |= _robocap_imports(path)
    assert declared == imported - {package}


def test_colcon_meta_agrees_with_package_xml() -> None:
    meta = json.loads((SRC.parent / "colcon.meta").read_text())["names"]
    for package in PACKAGES:
        declared = sorted(d for d in _exec_depends(package) if d in PACKAGES)
        assert sorted(meta.get(package, {}).get("dependencies", [])) == declared, package
