from setuptools import find_packages, setup

PACKAGE = "rswa_learner"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["configs/*.yaml", "configs/experiments/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            # `ros2 run rswa_learner learner` in a colcon workspace; `rswa-learner` from pip.
            "learner = rswa_learner.ros.learner_node:main",
            "rswa-learner = rswa_learner.ros.learner_node:main",
            "recorder = rswa_learner.ros.recorder_node:main",
            "rswa-recorder = rswa_learner.ros.recorder_node:main",
            "rswa = rswa_learner.cli:main",
        ],
    },
)
