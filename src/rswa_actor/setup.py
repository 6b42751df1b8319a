from setuptools import find_packages, setup

PACKAGE = "rswa_actor"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            # `ros2 run rswa_actor actor` in a colcon workspace; `rswa-actor` from pip.
            "actor = rswa_actor.actor_node:main",
            "rswa-actor = rswa_actor.actor_node:main",
        ],
    },
)
