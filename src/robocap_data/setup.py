from setuptools import find_packages, setup

package_name = "robocap_data"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["language/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "DATASET.md", "BAGS.md"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="robocap developers",
    maintainer_email="robocap@example.com",
    description="robocap's data without the simulator: ground truth, caption language, datasets, bags, streams.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "record = robocap_data.console_entries:record",
            "replay = robocap_data.console_entries:replay",
            "bag_to_dataset = robocap_data.console_entries:bag_to_dataset",
        ],
    },
)
