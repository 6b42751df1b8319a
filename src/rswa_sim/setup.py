from setuptools import find_packages, setup

PACKAGE = "rswa_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", ["config/inverted_pendulum.yaml"]),
    ],
    # The rswa packages this one imports, and its pip libraries at the versions in constraints.txt;
    # rclpy and the interfaces come from ROS (package.xml).
    install_requires=[
        "setuptools", "rswa_ros",
        "gymnasium==1.4.0", "mujoco==4.0.1", "numpy==2.4.6",
    ],
    zip_safe=False,
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "mujoco_robot = rswa_sim.robot_node:main",
            "rswa-mujoco-robot = rswa_sim.robot_node:main",
            "scripted_controller = rswa_sim.scripted_controller:main",
        ],
    },
)
