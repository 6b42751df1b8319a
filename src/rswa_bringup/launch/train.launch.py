"""A distributed run: the recorder, the learner and N actors, as `rswa train` starts them.

    ros2 launch rswa_bringup train.launch.py config:=default actors:=2 out:=runs/demo
    ros2 launch rswa_bringup train.launch.py config:=sac-rswa overrides:=env=ros:robot.yaml robots:=robot0

Which nodes, their names and parameters come from rswa_bringup.nodes (its arguments: --show-args);
this file only turns them into launch_ros Nodes.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from rswa_bringup.nodes import TRAIN_ARGUMENTS, train_from_arguments


def nodes(context):
    arguments = {name: LaunchConfiguration(name).perform(context) for name in TRAIN_ARGUMENTS}
    return [Node(package=n.package, executable=n.executable, name=n.name, namespace=n.namespace,
                 parameters=[*map(str, n.params_files), n.parameters], output="screen")
            for n in train_from_arguments(arguments)]


def generate_launch_description():
    return LaunchDescription([*(DeclareLaunchArgument(name, default_value=value, description=text)
                                for name, (value, text) in TRAIN_ARGUMENTS.items()),
                              OpaqueFunction(function=nodes)])
