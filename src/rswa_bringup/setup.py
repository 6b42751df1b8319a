from glob import glob

from setuptools import find_packages, setup

PACKAGE = "rswa_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["config/*.yaml"]},  # the parameter files, beside the module that names them
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob(f"{PACKAGE}/config/*.yaml")),
    ],
    # The rswa packages this one imports; the nodes it starts are named in package.xml.
    install_requires=["setuptools", "rswa_core", "PyYAML==6.0.4"],
    zip_safe=False,
    python_requires=">=3.10",
)
