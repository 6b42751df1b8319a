"""A distributed run: the recorder, the learner and N actors, as `rswa train` starts them.

    ros2 launch rswa_bringup train.launch.py config:=default actors:=2 out:=runs/demo
    ros2 launch rswa_bringup train.launch.py config:=sac-rswa overrides:=env=ros:robot.yaml robots:=robot0

Which nodes, their names and parameters come from rswa_bringup.nodes (its arguments: --show-args);
this file only turns them into launch_ros Nodes.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from rswa_bringup.nodes import TRAIN_ARGUMENTS, train_from_arguments


def nodes(context):
    arguments = {name: LaunchConfiguration(name).perform(context) for name in TRAIN_ARGUMENTS}
    actions = []
    for n in train_from_arguments(arguments):
        node = Node(package=n.package, executable=n.executable, name=n.name, namespace=n.namespace,
                    parameters=[*map(str, n.params_files), n.parameters], output="screen")
        actions.append(node)
        if n.ends_run:  # the learner done: the run is, and the other nodes stop
            stop = OnProcessExit(target_action=node, on_exit=[EmitEvent(event=Shutdown(reason="the learner is done"))])
            actions.append(RegisterEventHandler(stop))
    return actions


def generate_launch_description():
    return LaunchDescription([*(DeclareLaunchArgument(name, default_value=value, description=text)
                                for name, (value, text) in TRAIN_ARGUMENTS.items()),
                              OpaqueFunction(function=nodes)])
