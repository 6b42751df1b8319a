from setuptools import find_packages, setup

PACKAGE = "rswa_tools"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["experiments/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    # The rswa packages this one imports; rclpy and rswa_msgs come from ROS (package.xml).
    install_requires=["setuptools", "rswa_core", "rswa_ros", "rswa_recorder", "rswa_learner", "rswa_actor", "rswa_sim"],
    zip_safe=False,
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "rswa = rswa_tools.cli:main",
        ],
    },
)
