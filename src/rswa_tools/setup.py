from setuptools import find_packages, setup

PACKAGE = "rswa_tools"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    # The rswa packages this one imports, and its pip libraries at the versions in constraints.txt;
    # rclpy and the interfaces come from ROS (package.xml).
    install_requires=[
        "setuptools", "rswa_core", "rswa_ros", "rswa_recorder", "rswa_actor", "rswa_sim", "rswa_analysis",
        "rswa_runner", "rswa_bench",
        "foxglove-sdk==0.30.3", "numpy==2.4.6", "PyYAML==6.0.4", "rich==15.0.0", "torch==2.13.0",
    ],
    zip_safe=False,
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "rswa = rswa_tools.cli:main",
        ],
    },
)
