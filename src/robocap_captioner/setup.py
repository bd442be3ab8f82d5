from pathlib import Path

from setuptools import find_packages, setup

package_name = "robocap_captioner"
here = Path(__file__).resolve().parent
# The shipped default model bundle, registered in the ament index (robocap_data.bundle.default_bundle_path finds it).
default_bundle = sorted(
    str(p.relative_to(here)) for p in (here / "models" / "default").glob("*") if p.is_file()
)

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/ament_index/resource_index/robocap_bundles", ["resource/robocap_bundles/default"]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", ["config/robocap_params.yaml"]),
        ("share/" + package_name + "/launch", ["launch/robocap.launch.py"]),
        ("share/" + package_name + "/models/default", default_bundle),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="robocap developers",
    maintainer_email="robocap@example.com",
    description="LSTM encoder-decoder captioner (with and without attention) publishing robot behaviour captions.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "node = robocap_captioner.console_entries:node",
            "demo = robocap_captioner.console_entries:demo",
            "soak = robocap_captioner.console_entries:soak",
            "train = robocap_captioner.console_entries:train",
            "evaluate = robocap_captioner.console_entries:evaluate",
            "check_bundle = robocap_captioner.console_entries:check_bundle",
            "verify_bundle = robocap_captioner.console_entries:verify_bundle",
            "bench_live = robocap_captioner.console_entries:bench_live",
            "bench_end_live = robocap_captioner.console_entries:bench_end_live",
        ],
    },
)
