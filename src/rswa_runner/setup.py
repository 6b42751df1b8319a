from setuptools import find_packages, setup

PACKAGE = "rswa_runner"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["experiments/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    # The rswa packages this one imports or starts, and its pip libraries at the versions in
    # constraints.txt; rclpy and the interfaces come from ROS (package.xml).
    install_requires=[
        "setuptools", "rswa_core", "rswa_ros", "rswa_analysis", "rswa_bringup", "rswa_recorder", "rswa_learner",
        "rswa_actor",
        "PyYAML==6.0.4", "ray==2.58.0",
    ],
    zip_safe=False,
    python_requires=">=3.10",
)
