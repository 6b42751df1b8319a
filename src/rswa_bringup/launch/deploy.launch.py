"""A deployment: the policy node on a robot's topics, and optionally a MuJoCo robot node to drive.

    ros2 launch rswa_bringup deploy.launch.py policy_file:=policy.safetensors env_config:=robot.yaml \
        robot_namespace:=robot0
    ros2 launch rswa_bringup deploy.launch.py policy_file:=policy.safetensors robot_model:=InvertedPendulum \
        env_config:=inverted_pendulum.yaml robot_namespace:=robot0

Which nodes, their names and parameters come from rswa_bringup.nodes (its arguments: --show-args);
this file only turns them into launch_ros Nodes.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from rswa_bringup.nodes import DEPLOY_ARGUMENTS, deploy_from_arguments


def nodes(context):
    arguments = {name: LaunchConfiguration(name).perform(context) for name in DEPLOY_ARGUMENTS}
    return [Node(package=n.package, executable=n.executable, name=n.name, namespace=n.namespace,
                 parameters=[*map(str, n.params_files), n.parameters], output="screen")
            for n in deploy_from_arguments(arguments)]


def generate_launch_description():
    return LaunchDescription([*(DeclareLaunchArgument(name, default_value=value, description=text)
                                for name, (value, text) in DEPLOY_ARGUMENTS.items()),
                              OpaqueFunction(function=nodes)])
