from setuptools import find_packages, setup

package_name = "robocap_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["urdf/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", ["config/sim_params.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="robocap developers",
    maintainer_email="robocap@example.com",
    description="pybullet HSR-like home robot simulator and training-data generator.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "node = robocap_sim.console_entries:node",
            "generate_dataset = robocap_sim.console_entries:generate_dataset",
            "bench_generator = robocap_sim.console_entries:bench_generator",
            "bench_end = robocap_sim.console_entries:bench_end",
            "captions_csv = robocap_sim.console_entries:captions_csv",
            # The bag tools belong to robocap_data (no simulator needed); kept here too under their old names.
            "record = robocap_data.console_entries:record",
            "replay = robocap_data.console_entries:replay",
            "bag_to_dataset = robocap_data.console_entries:bag_to_dataset",
        ],
    },
)
