from setuptools import find_packages, setup

PACKAGE = "rswa_analysis"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    # The rswa package this one imports, and its pip libraries at the versions in constraints.txt.
    install_requires=[
        "setuptools", "rswa_core",
        "matplotlib==3.11.2", "numpy==2.4.6", "pandas==2.3.3", "PyYAML==6.0.4", "rliable==1.2.0",
    ],
    zip_safe=False,
    python_requires=">=3.10",
)
