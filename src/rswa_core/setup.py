from setuptools import find_packages, setup

PACKAGE = "rswa_core"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["configs/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    # The rswa packages this one imports, and its pip libraries at the versions in constraints.txt;
    # rclpy and the interfaces come from ROS (package.xml).
    install_requires=[
        "setuptools",
        "dm_control==1.0.52", "gymnasium==1.4.0", "mujoco==4.0.1", "numpy==2.4.6", "PyYAML==6.0.4",
        "safetensors==0.8.0", "tensorboard==2.22.0", "torch==2.13.0",
    ],
    zip_safe=False,
    python_requires=">=3.10",
)
