from setuptools import find_packages, setup

package_name = "robocap_segmenter"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="robocap developers",
    maintainer_email="robocap@example.com",
    description="Turns the robot stream into tokens: convolutional autoencoder, K-means quantiser and BPE chunking.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={"console_scripts": ["node = robocap_segmenter.console_entries:node"]},
)
